# Stage 1 of the bundled CPU model (cuvo_synthetic), second part: configs/bundled/stage1_full.yaml continued on
# the `driving` flow-sampler motion (`cuvo.synthetic.flow_sampler`: half of the pairs turn by up to 15 deg per
# frame, with a car's chord), because under `kitti` (yaw std 1.5 deg) the pose network never sees a turn of
# the rendered driving sequences (up to ~12 deg per frame) and under-turns there. The whole pose network
# starts from the first part's checkpoint.
# Trained by `cuvo train --config configs/bundled/stage1_turns.yaml init.checkpoint=<stage1_full run checkpoint>`.
description: "bundled model stage 1, part 2: half-width full CUVO pose net on turning synthetic flow at 112x160"
schema_version: 1
name: bundled_stage1_turns
stage: 1
seed: 3
output_dir: runs
data:
  train: {source: synthetic_flow, pairs: 40000, size: [112, 160], seed: 7, motion: driving}
  val: {source: synthetic_flow, pairs: 256, size: [112, 160], seed: 1000007, motion: driving}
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
  lr: 3.0e-4
  milestones: [110]
  milestone_unit: step
  gamma: 0.2
  grad_clip: 10.0
trainer:
  epochs: 3
  max_steps: 150
  batch_size: 32
  threads: 1
  log_every: 10
  val_every: 150
  ckpt_every: 25
  progress: auto
validation:
  batch_size: 64
  ate: true
