# Smoke run of stage 2 (about a minute on a 2-core CPU): the full CUVO (random SEA-RAFT-S, 1 refinement
# iteration, frozen) fitting one pair of a rendered synthetic sequence for 6 steps, with the analogous
# loss over the original pair and its horizontal mirror (image level). Frames are rendered at 224x320, the
# flow-network size of this run (model.cuvo.image_size; d = 2, so the pose input is still 112x160).
# Without released SEA-RAFT weights the flow is meaningless: this checks the machinery (and that the pose
# network fits its few training pairs), not accuracy. A real run sets model.flow_weights.
description: "smoke: stage 2 (full CUVO, random frozen SEA-RAFT, iters 1) fitting 1 synthetic pair, ~1 min on CPU"
schema_version: 1
name: smoke_stage2
stage: 2
seed: 0
output_dir: runs
data:
  train: {source: synthetic_sequences, size: [224, 320], seed: 5, sequence_length: 2, motion: handheld}
  val: {source: synthetic_sequences, size: [224, 320], seed: 900, sequence_length: 2, motion: handheld}
  val_sequences: {source: synthetic_sequences, size: [224, 320], seed: 901, sequence_length: 3, motion: handheld}
  val_sequence_count: 1
  num_workers: 0
model:
  cuvo: {variant: full, flow_variant: S, flow_iters: 1, image_size: [224, 320]}
  flow_weights: null
  network_size: [448, 640]
init:
  checkpoint: null
augment:
  strategy: hmirror
  loss_mode: analogous
  weights: {}                # λ = 1 for every view
optim:
  lr: 1.0e-4
  milestones: [100]
  grad_clip: 10.0
trainer:
  epochs: 6
  batch_size: 1
  threads: 1           # 2 torch threads on a busy 2-core CPU spin-wait and run 3-5x slower
  log_every: 1
  val_every: 1000      # validate at the start and the end only
  ckpt_every: 3
  ckpt_epochs: 0
validation:
  batch_size: 2
  ate: true
