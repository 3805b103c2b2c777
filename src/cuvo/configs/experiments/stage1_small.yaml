# The reduced stage-1 setting of the experiment report (docs/experiments.md, `cuvo experiment
# stage1-augmentation`): the pose network (baseline, TartanVO widths x 0.25) on exact synthetic flow at 112x160
# with TartanAir-like motion (every direction), a fixed budget of optimisation steps whatever the data size,
# held-out pairs and sequences from other seeds. Everything else is the paper's stage 1 at a smaller scale.
description: "reduced stage 1 for the experiments: quarter-width baseline pose net, synthetic flow 112x160"
schema_version: 1
name: exp_stage1
stage: 1
seed: 0
output_dir: runs/experiments
data:
  train: {source: synthetic_flow, pairs: 2000, size: [112, 160], seed: 0, motion: tartanair}
  val: {source: synthetic_flow, pairs: 512, size: [112, 160], seed: 1000003, motion: tartanair}
  val_sequences: {source: synthetic_sequences, size: [112, 160], seed: 77, sequence_length: 16, motion: handheld}
  val_sequence_count: 3
  num_workers: 0
model:
  pose:
    use_context: false
    use_uncertainty: false
    firstconv_channels: 8
    stage_channels: [16, 32, 32, 64, 64]
    decoder_channels: [64, 64, 32, 16, 8]
  network_size: [112, 160]
augment:
  strategy: none
  loss_mode: analogous
  weights: {}
  reversal_mode: exact
loss:
  trans_distance: l2   # the same for every row; see cuvo.losses for why not Eq. 20's L1
optim:
  lr: 1.0e-3
  milestones: [130, 175]
  milestone_unit: step
  gamma: 0.2
  grad_clip: 10.0
trainer:
  epochs: 1000
  max_steps: 200
  batch_size: 16
  threads: 1   # the published runs' setting: bit-identical reruns (two threads round differently)
  log_every: 50
  val_every: 100000
  ckpt_every: 100000
  progress: off
validation:
  batch_size: 64
  ate: true
