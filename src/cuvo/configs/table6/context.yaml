# Table VI, row "+C (context attention)": stage 2 on 270k TartanAir pairs, initialised from stage 1, no augmentation
# (Table VI's "Ours" equals Table IX's "No Augmentation, 270k" and Table VII's two-stage row).
description: "Table VI: +C (context attention)"
extends: ../stage2.yaml
name: table6_context
model:
  cuvo:
    variant: context
augment:
  strategy: none
  weights: {}
