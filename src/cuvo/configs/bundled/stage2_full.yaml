# Stage 2 of the bundled CPU model (cuvo_synthetic): the full CUVO at 112x160 end to end on rendered driving
# sequences, the flow network frozen, so the pose network learns on the flow it gets at run time. The pose
# network starts from configs/bundled/stage1_turns.yaml (all of it: encoder, global heads, local-pose decoder;
# the context attention is new). Sequences of 40 frames, because a driving sequence turns every 20-80 frames:
# in 13-frame sequences 2 % of the pairs turn by more than 2 deg, in 40-frame ones 27 %, and a stage 2 that
# almost never sees a turn unlearns the rotation stage 1 taught. Real-camera photometric effects on every training pair
# (`data.train.camera_effects`), so that flow comes from frames that look like a real camera's.
# Trained by `cuvo train --config configs/bundled/stage2_full.yaml init.checkpoint=<stage-1 run>
# model.flow_weights=<SEA-RAFT-S .safetensors>` (see the model card).
description: "bundled model stage 2: half-width full CUVO on rendered driving sequences at 112x160"
schema_version: 1
name: bundled_stage2_full
stage: 2
seed: 2
output_dir: runs
data:
  train: {source: synthetic_sequences, pairs: 2400, size: [112, 160], seed: 60000, sequence_length: 40,
          motion: driving, camera_effects: true, options: {moving_objects: 1}}
  val: {source: synthetic_sequences, pairs: 96, size: [112, 160], seed: 70000, sequence_length: 25,
        motion: driving, options: {moving_objects: 1}}
  val_sequences: {source: synthetic_sequences, size: [112, 160], seed: 77, sequence_length: 16, motion: driving}
  val_sequence_count: 2
  num_workers: 1
model:
  cuvo:
    variant: full
    flow_variant: S
    flow_iters: 4
    image_size: [112, 160]
    pose:
      firstconv_channels: 16
      stage_channels: [32, 64, 64, 128, 128]
      decoder_channels: [144, 144, 64, 32, 16]
  flow_weights: cuvo_synthetic
init:
  checkpoint: null
augment:
  strategy: none   # the mirror views of stage 1 double the flow-network work here; this CPU cannot afford it
loss:
  trans_distance: l2
optim:
  lr: 2.0e-4
  milestones: [160, 210]
  milestone_unit: step
  gamma: 0.2
  grad_clip: 10.0
trainer:
  epochs: 100
  max_steps: 240
  batch_size: 16
  threads: 1
  log_every: 10
  val_every: 120
  ckpt_every: 25
  progress: auto
validation:
  batch_size: 16
  ate: true
