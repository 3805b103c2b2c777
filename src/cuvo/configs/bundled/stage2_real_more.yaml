# Stage 2 of the candidate model for real footage, second cycle: a `bundled/stage2_real` checkpoint (the whole
# CUVO pose network) continued on 2,400 new rendered pairs of the same mix (seed 64000), the learning rate
# warm-restarted at 1e-4 and decayed again.
# Trained by `cuvo train --config bundled/stage2_real_more init.checkpoint=<stage2_real checkpoint> model.flow_weights=cuvo_synthetic`.
extends: stage2_real.yaml
description: "candidate stage 2, second cycle: half-width full CUVO on new rendered driving + hand-held sequences"
name: bundled_stage2_real_more
seed: 13
data:
  train: {source: synthetic_sequences, pairs: 2400, size: [112, 160], seed: 64000, sequence_length: 40,
          motion: mixed, camera_effects: true, options: {moving_objects: 1, focal_range: [0.7, 3.0]}}
