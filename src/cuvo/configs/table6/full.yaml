# Table VI, row "Ours (full CUVO)": stage 2 on 270k TartanAir pairs, initialised from stage 1, no augmentation
# (Table VI's "Ours" equals Table IX's "No Augmentation, 270k" and Table VII's two-stage row).
description: "Table VI: Ours (full CUVO)"
extends: ../stage2.yaml
name: table6_full
model:
  cuvo:
    variant: full
augment:
  strategy: none
  weights: {}
