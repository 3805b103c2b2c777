# Table VIII / Fig. 10, row "No Augmentation", 27k training pairs: stage 1 (pose network on TartanAir
# ground-truth flow) with the paper's stage-1 hyperparameters (see ../stage1.yaml).
description: "Table VIII: No Augmentation, 27k pairs (stage 1)"
extends: ../stage1.yaml
name: table8_none_27k
data:
  train:
    pairs: 27000
augment:
  strategy: none
  loss_mode: analogous
  weights: {}
