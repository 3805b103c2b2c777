# Table VIII / Fig. 10, row "Random Rotation", 90k training pairs: stage 1 (pose network on TartanAir
# ground-truth flow) with the paper's stage-1 hyperparameters (see ../stage1.yaml).
# Without the analogous loss: every view gets its own optimizer step (the paper's "separate
# gradients"); augment.loss_mode=random gives classic random augmentation instead.
description: "Table VIII: Random Rotation, 90k pairs (stage 1)"
extends: ../stage1.yaml
name: table8_rotation_90k
data:
  train:
    pairs: 90000
augment:
  strategy: rotation
  loss_mode: separate
  weights: {}                # λ = 1 for every view
