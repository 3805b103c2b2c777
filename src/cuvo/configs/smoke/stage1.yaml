# Smoke run of stage 1 (about a minute on a 2-core CPU): the pose network on the synthetic flow-only sampler,
# with the analogous loss over the original and its horizontal mirror. The flow is generated directly at the
# 112x160 pose-network size (declared as a 448x640 camera downscaled by 4: flow vectors and intrinsics are
# rescaled to network pixels, see docs/training.md), so no 448x640 field is ever built.
# The sampler's KITTI-like motion (forward driving with yaw) and a higher learning rate than the paper's (1e-3)
# make the loss fall visibly within a few dozen steps (the TartanAir-like profile, translations in any
# direction, needs far more steps: data.train.motion=tartanair).
description: "smoke: stage 1 on synthetic flow at 112x160, hmirror + analogous loss, ~1 min on CPU"
schema_version: 1
name: smoke_stage1
stage: 1
seed: 0
output_dir: runs
data:
  train: {source: synthetic_flow, pairs: 512, size: [112, 160], seed: 0, motion: kitti}
  val: {source: synthetic_flow, pairs: 64, size: [112, 160], seed: 1000003, motion: kitti}
  val_sequences: {source: synthetic_sequences, size: [112, 160], seed: 77, sequence_length: 8, motion: driving}
  val_sequence_count: 1
  num_workers: 1
  prefetch_factor: 4
model:
  pose: {use_context: false, use_uncertainty: false}
  network_size: [448, 640]
augment:
  strategy: hmirror
  loss_mode: analogous
  weights: {}                # λ = 1 for every view
optim:
  lr: 1.0e-3
  milestones: [24]
  milestone_unit: step
  gamma: 0.5
  grad_clip: 10.0
trainer:
  epochs: 1
  batch_size: 16
  threads: 1           # 1 torch thread (+ the loader worker on the other core): 2 threads on a busy
                       # 2-core CPU spin-wait and run 3-5x slower
  log_every: 4
  val_every: 16
  ckpt_every: 16
  progress: auto
validation:
  batch_size: 64
  ate: true
