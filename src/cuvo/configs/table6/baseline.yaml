# Table VI, row "Baseline (TartanVO pose network on frozen SEA-RAFT)": stage 2 on 270k TartanAir pairs, initialised from stage 1, no augmentation
# (Table VI's "Ours" equals Table IX's "No Augmentation, 270k" and Table VII's two-stage row).
description: "Table VI: Baseline (TartanVO pose network on frozen SEA-RAFT)"
extends: ../stage2.yaml
name: table6_baseline
model:
  cuvo:
    variant: baseline
augment:
  strategy: none
  weights: {}
