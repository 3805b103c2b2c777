"""Re-runnable experiments at the scale a CPU allows (docs/experiments.md), one module per experiment:

- `stage1_augmentation`: Table VIII / Fig. 10 analogue (augmentation strategies x data sizes x seeds), with
  the exact-vs-paper temporal reversal rows;
- `baselines`: CUVO next to constant velocity and a classical ORB + essential-matrix VO, under the same
  protocols, on the real KITTI clip or on held-out rendered sequences.

`grid` runs a list of training runs resumably; `summary` turns run records into mean ± std tables and plots.
Each is driven by `cuvo experiment NAME` (cuvo.cli.experiment_cmd).
"""
