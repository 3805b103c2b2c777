# Stage 2 of the paper (§IV-A, Fig. 8): CUVO (frozen SEA-RAFT-S + the full pose network) on TartanAir images,
# initialised from the stage-1 pose network, with the image-level analogy augmentation and the analogous
# loss. AdamW (0.9, 0.999), lr 1e-5, batch 32, 100 epochs, MultiStepLR x0.2 at epochs 30 and 50.
# Flow network input 448x640, pose network 112x160. The paper's definitions come from ../stage1.yaml (reversal -I_6,
# AdamW without weight decay or clipping); configs/exact/stage2.yaml is ours.
# Usage: cuvo train --config configs/stage2.yaml model.flow_weights=Tartan-C-T-TSKH-spring540x960-S.pth
#        (init.checkpoint: the stage-1 run folder, or TartanVO's tartanvo_1914.pkl)
description: "paper stage 2: CUVO on TartanAir images from the stage-1 weights, full augmentation + analogous loss"
extends: stage1.yaml
name: stage2
stage: 2
data:
  train:
    source: tartanair
    pairs: 270000
  val:
    source: tartanair
    pairs: 500
  num_workers: 8
model:
  cuvo:
    variant: full
    flow_variant: S
    flow_iters: 4
    uncertainty_mode: paper
    context_source: hidden
  flow_weights: null            # REQUIRED for a real run: SEA-RAFT-S weights (.pth or model.safetensors)
  network_size: [448, 640]
init:
  checkpoint: runs/stage1       # the stage-1 run folder (its newest checkpoint) or tartanvo_1914.pkl
  source: auto
optim:
  lr: 1.0e-5
  milestones: [30, 50]
trainer:
  epochs: 100
  batch_size: 32
  val_every: 2000
  ckpt_every: 1000
validation:
  batch_size: 32
