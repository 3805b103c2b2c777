# Table VI, row "+U (uncertainty selection)": stage 2 on 270k TartanAir pairs, initialised from stage 1, no augmentation
# (Table VI's "Ours" equals Table IX's "No Augmentation, 270k" and Table VII's two-stage row).
description: "Table VI: +U (uncertainty selection)"
extends: ../stage2.yaml
name: table6_uncertainty
model:
  cuvo:
    variant: uncertainty
augment:
  strategy: none
  weights: {}
