# Table VII, "Single-Stage": the full CUVO trained end-to-end on images only (no stage-1 pre-training:
# the pose network starts from its random initialisation), otherwise as the two-stage row.
description: "Table VII: single-stage training (no stage-1 initialisation)"
extends: ../table6/full.yaml
name: table7_single_stage
init:
  checkpoint: null
