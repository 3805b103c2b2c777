# Table VIII / Fig. 10, row "Analogy Augmentation + Analogous Loss", 270k training pairs: stage 1 (pose network on TartanAir
# ground-truth flow) with the paper's stage-1 hyperparameters (see ../stage1.yaml).
description: "Table VIII: Analogy Augmentation + Analogous Loss, 270k pairs (stage 1)"
extends: ../stage1.yaml
name: table8_analogy_loss_270k
data:
  train:
    pairs: 270000
augment:
  strategy: full
  loss_mode: analogous
  weights: {}                # λ = 1 for every view
