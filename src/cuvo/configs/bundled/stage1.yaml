# Stage 1 of the bundled CPU model (cuvo_synthetic): the pose network (baseline variant, TartanVO widths x 0.5)
# on synthetic ground-truth flow at 112x160, the bundled model's flow-network input size (network_size), so
# the pose input is the flow itself (downscale 1). KITTI-like forward/yaw motion (the demo's `driving` style),
# horizontal-mirror analogy augmentation with the analogous loss (the cheapest analogy: 2.3x the cost of no
# augmentation on this CPU, against 5.3x for the full reversal + mirror + rotation set).
# Trained by `cuvo train --config configs/bundled/stage1.yaml` (see the model card, src/cuvo/weights/bundled/cuvo_synthetic/README.md).
description: "bundled model stage 1: half-width baseline pose net on synthetic flow at 112x160"
schema_version: 1
name: bundled_stage1
stage: 1
seed: 0
output_dir: runs
data:
  train: {source: synthetic_flow, pairs: 20000, size: [112, 160], seed: 0, motion: kitti}
  val: {source: synthetic_flow, pairs: 256, size: [112, 160], seed: 1000003, motion: kitti}
  val_sequences: {source: synthetic_sequences, size: [112, 160], seed: 77, sequence_length: 16, motion: driving}
  val_sequence_count: 2
  num_workers: 1
  prefetch_factor: 4
model:
  pose:
    use_context: false
    use_uncertainty: false
    firstconv_channels: 16
    stage_channels: [32, 64, 64, 128, 128]
    decoder_channels: [128, 128, 64, 32, 16]
  network_size: [112, 160]
loss:
  # Euclidean distance of the translation directions instead of Eq. 20's L1: every training motion points
  # forward, and L1 on the unit sphere traps a randomly initialised network at the antipode (cuvo.losses).
  trans_distance: l2
augment:
  strategy: hmirror
  loss_mode: analogous
  weights: {}
optim:
  lr: 1.0e-3
  milestones: [900, 1300]
  milestone_unit: step
  gamma: 0.2
  grad_clip: 10.0
trainer:
  epochs: 3
  max_steps: 1500
  batch_size: 32
  log_every: 50
  val_every: 500
  ckpt_every: 250
  progress: auto
validation:
  batch_size: 64
  ate: true
