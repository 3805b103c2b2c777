# The reduced stage-2 setting of the module ablation (Table VI analogue; `cuvo experiment stage2-modules`):
# CUVO at 112x160 with the bundled model's frozen SEA-RAFT-S (trained on our renders, 4 iterations) and the
# quarter-width pose network of configs/experiments/stage1_small.yaml, initialised from one of its stage-1
# runs (encoder + global heads, as the paper), on rendered driving sequences with a moving object each.
description: "reduced stage 2 for the experiments: CUVO 112x160, bundled SEA-RAFT, quarter-width pose net"
schema_version: 1
name: exp_stage2
stage: 2
seed: 0
output_dir: runs/experiments
data:
  train: {source: synthetic_sequences, pairs: 600, size: [112, 160], seed: 20000, sequence_length: 13,
          motion: driving, options: {moving_objects: 1}}
  val: {source: synthetic_sequences, pairs: 96, size: [112, 160], seed: 30000, sequence_length: 13,
        motion: driving, options: {moving_objects: 1}}
  val_sequences: {source: synthetic_sequences, size: [112, 160], seed: 40000, sequence_length: 16,
                  motion: driving, options: {moving_objects: 1}}
  val_sequence_count: 3
  num_workers: 0
model:
  cuvo:
    variant: full
    flow_variant: S
    flow_iters: 4
    image_size: [112, 160]
    pose:
      firstconv_channels: 8
      stage_channels: [16, 32, 32, 64, 64]
      decoder_channels: [64, 64, 32, 16, 8]
  flow_weights: cuvo_synthetic
init:
  checkpoint: null   # set by the experiment: a stage-1 run of stage1_small.yaml
augment:
  strategy: none
loss:
  trans_distance: l2
optim:
  lr: 3.0e-4
  milestones: [70, 90]
  milestone_unit: step
  gamma: 0.2
  grad_clip: 10.0
trainer:
  epochs: 1000
  max_steps: 100
  batch_size: 8
  threads: 1
  log_every: 25
  val_every: 100000
  ckpt_every: 100000
  progress: off
validation:
  batch_size: 16
  ate: true
