# Table VII, "Two-Stage (Ours)": stage 2 (full CUVO, 270k pairs, no augmentation) initialised from the
# stage-1 pose network (run configs/stage1.yaml first; init.checkpoint points at its run folder).
description: "Table VII: two-stage training (stage 2 from the stage-1 weights)"
extends: ../table6/full.yaml
name: table7_two_stage
init:
  checkpoint: runs/stage1
