# Stage 1 of the paper (§IV-A, Fig. 8): TartanVO's pose network on TartanAir ground-truth flow, with the
# flow-level analogy augmentation (reversal + horizontal mirror + rotation) and the analogous loss.
# AdamW (0.9, 0.999), lr 1e-4, batch 200, 200 epochs, MultiStepLR x0.2 at epochs 60 and 100.
# Flow is centre-cropped to the 448x640 network input; the pose network sees 112x160.
# This preset follows the paper's own definitions; configs/exact/stage1.yaml is ours (exact reversal, weight
# decay, gradient clipping, augmentation at the pose resolution). docs/training.md tabulates the differences.
# Usage: cuvo train --config stage1 data.train.root=/data/tartanair   (or set CUVO_DATA_ROOT)
description: "paper stage 1: pose network on TartanAir GT flow, full analogy augmentation + analogous loss"
schema_version: 1
name: stage1
stage: 1
seed: 0
output_dir: runs
data:
  train:
    source: tartanair
    root: null                 # CUVO_DATA_ROOT
    # The paper trains on "TartanAir training scenes 1-32" (its Appendix F, not in the text we have); we
    # use every trajectory except the held-out P001 ones below.
    exclude: ["*/Easy/P001", "*/Hard/P001"]
    pairs: 270000              # the paper's largest subset (Fig. 10 / Table VIII)
    size: [448, 640]
  val:
    source: tartanair
    root: null
    sequences: ["*/Easy/P001", "*/Hard/P001"]
    pairs: 2000
    size: [448, 640]
  val_sequences:
    source: tartanair
    root: null
    sequences: ["*/Easy/P001"]
    size: [448, 640]
  val_sequence_count: 2
  num_workers: 8
  prefetch_factor: 4
model:
  pose: {use_context: false, use_uncertainty: false}   # the baseline = TartanVO's VOFlowRes
  network_size: [448, 640]
augment:
  strategy: full
  loss_mode: analogous
  weights: {original: 1.0, reversal: 1.0, hmirror: 1.0, rotation: 1.0}   # λ0 and λn of Eq. 24
  reversal_mode: paper            # Eqs. 11-12: the motion times -I_6, the flow times -I_2 (as printed, T and M swap dimensions)
  rotation_angles: []             # uniform in [0°, 360°) as in the paper
  resolution: full                # Eqs. 9-18 act on the H x W flow (448x640 here); the pose input is resized after
loss: {eps: 1.0e-6, trans_weight: 1.0, rot_weight: 1.0}
optim:
  lr: 1.0e-4
  betas: [0.9, 0.999]
  # The paper names AdamW with its betas and nothing else: no weight decay (open choice; PyTorch's AdamW
  # default would be 0.01) and no gradient clipping.
  weight_decay: 0.0
  milestones: [60, 100]
  gamma: 0.2
  milestone_unit: epoch
  grad_clip: null
trainer:
  epochs: 200
  # Open choice: "batch size of 200" is taken as 200 original pairs; with the full strategy each step then
  # sees 800 samples (original + 3 views). The paper does not say whether its 200 counts the views.
  batch_size: 200
  device: auto
  amp: auto
  log_every: 50
  val_every: 2000
  ckpt_every: 2000
  keep_checkpoints: 2
validation:
  batch_size: 200
  ate: true
