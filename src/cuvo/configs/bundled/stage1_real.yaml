# Stage 1 of a candidate bundled model for real footage: the bundled model's pose network continued on the
# flow sampler's `mixed` motion (driving turns, highway speeds, rotation-dominant hand-held steps) with focal
# lengths fx / (W/2) log-uniform in [0.7, 3.0], because the paper's centre crop gives real cameras 2.67 (KITTI)
# and 1.62 (TUM RGB-D) where the earlier stages drew 0.7-1.5 (flow sampler) and 1.0 (renders).
# Trained by `cuvo train --config bundled/stage1_real init.checkpoint=<bundled model.safetensors>`.
extends: stage1_turns.yaml
description: "candidate stage 1: half-width full CUVO pose net on mixed real-camera-like synthetic flow at 112x160"
name: bundled_stage1_real
seed: 11
data:
  train: {source: synthetic_flow, pairs: 60000, size: [112, 160], seed: 17, motion: mixed,
          options: {focal_range: [0.7, 3.0]}}
  val: {source: synthetic_flow, pairs: 256, size: [112, 160], seed: 1000017, motion: mixed,
        options: {focal_range: [0.7, 3.0]}}
optim:
  lr: 2.0e-4
  milestones: [300]
trainer:
  max_steps: 400
  amp: auto
  val_every: 200
  ckpt_every: 25
