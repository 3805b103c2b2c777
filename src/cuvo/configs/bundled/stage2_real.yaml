# Stage 2 of a candidate bundled model for real footage: the full CUVO end to end on rendered sequences that
# alternate driving and hand-held motion (`motion: mixed`), each with its own focal length fx / (W/2)
# log-uniform in [0.7, 3.0] (the real cameras after the paper's crop: KITTI 2.67, TUM 1.62), and real-camera
# photometric effects. Starts from a `bundled/stage1_real` checkpoint.
# Trained by `cuvo train --config bundled/stage2_real init.checkpoint=<stage-1 run> model.flow_weights=cuvo_synthetic`.
extends: stage2_full.yaml
description: "candidate stage 2: half-width full CUVO on rendered driving + hand-held sequences, varied focal lengths"
name: bundled_stage2_real
seed: 12
data:
  train: {source: synthetic_sequences, pairs: 2400, size: [112, 160], seed: 62000, sequence_length: 40,
          motion: mixed, camera_effects: true, options: {moving_objects: 1, focal_range: [0.7, 3.0]}}
  val: {source: synthetic_sequences, pairs: 96, size: [112, 160], seed: 72000, sequence_length: 25,
        motion: mixed, options: {moving_objects: 1, focal_range: [0.7, 3.0]}}
optim:
  lr: 1.0e-4
  milestones: [160, 210]
trainer:
  amp: auto
