# Stage 1 of the bundled CPU model (cuvo_synthetic), full CUVO variant: context attention and the U-Net local
# pose with uncertainty selection, at half the paper's widths, on synthetic ground-truth flow at 112x160 (the
# model's flow-network input size, so the pose input is the flow itself). Half width because the encoder and
# global heads start from the previous bundled model's stage 1 (configs/bundled/stage1.yaml, half width), the
# cheapest start this CPU allows; the local-pose decoder is new. Context attention is skipped in stage 1
# (ground-truth flow has no context features C) and learned in stage 2 (configs/bundled/stage2_full.yaml).
# Trained by `cuvo train --config configs/bundled/stage1_full.yaml init.checkpoint=<bundled model.safetensors>`.
description: "bundled model stage 1: half-width full CUVO pose net on synthetic flow at 112x160"
schema_version: 1
name: bundled_stage1_full
stage: 1
seed: 1
output_dir: runs
data:
  train: {source: synthetic_flow, pairs: 40000, size: [112, 160], seed: 5, motion: kitti}
  val: {source: synthetic_flow, pairs: 256, size: [112, 160], seed: 1000003, motion: kitti}
  val_sequences: {source: synthetic_sequences, size: [112, 160], seed: 77, sequence_length: 16, motion: driving}
  val_sequence_count: 2
  num_workers: 1
  prefetch_factor: 4
model:
  pose:
    use_context: true
    use_uncertainty: true
    firstconv_channels: 16
    stage_channels: [32, 64, 64, 128, 128]
    decoder_channels: [144, 144, 64, 32, 16]
  network_size: [112, 160]
init:
  checkpoint: null
loss:
  trans_distance: l2
augment:
  strategy: hmirror
  loss_mode: analogous
  weights: {}
optim:
  lr: 5.0e-4
  milestones: [450, 580]
  milestone_unit: step
  gamma: 0.2
  grad_clip: 10.0
trainer:
  epochs: 3
  max_steps: 650
  batch_size: 32
  threads: 1
  log_every: 25
  val_every: 400
  ckpt_every: 100
  progress: auto
validation:
  batch_size: 64
  ate: true
