# Table VIII / Fig. 10, row "Horizontal Mirroring", 270k training pairs: stage 1 (pose network on TartanAir
# ground-truth flow) with the paper's stage-1 hyperparameters (see ../stage1.yaml).
# Without the analogous loss: every view gets its own optimizer step (the paper's "separate
# gradients"); augment.loss_mode=random gives classic random augmentation instead.
description: "Table VIII: Horizontal Mirroring, 270k pairs (stage 1)"
extends: ../stage1.yaml
name: table8_hmirror_270k
data:
  train:
    pairs: 270000
augment:
  strategy: hmirror
  loss_mode: separate
  weights: {}                # λ = 1 for every view
