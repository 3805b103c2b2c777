# Table VIII / Fig. 10, row "No Augmentation", 270k training pairs: stage 1 (pose network on TartanAir
# ground-truth flow) with the paper's stage-1 hyperparameters (see ../stage1.yaml).
description: "Table VIII: No Augmentation, 270k pairs (stage 1)"
extends: ../stage1.yaml
name: table8_none_270k
data:
  train:
    pairs: 270000
augment:
  strategy: none
  loss_mode: analogous
  weights: {}
