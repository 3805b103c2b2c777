# Table VIII / Fig. 10, row "Analogy Augmentation + Analogous Loss", 27k training pairs: stage 1 (pose network on TartanAir
# ground-truth flow) with the paper's stage-1 hyperparameters (see ../stage1.yaml).
description: "Table VIII: Analogy Augmentation + Analogous Loss, 27k pairs (stage 1)"
extends: ../stage1.yaml
name: table8_analogy_loss_27k
data:
  train:
    pairs: 27000
augment:
  strategy: full
  loss_mode: analogous
  weights: {}                # λ = 1 for every view
