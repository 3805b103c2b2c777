"""Re-runnable experiments at the scale a CPU allows (docs/experiments.md), one module per experiment:

- `stage1_augmentation`: Table VIII / Fig. 10 analogue (augmentation strategies x data sizes x seeds), with
  the exact-vs-paper temporal reversal rows;
- `kitti_baselines`: CUVO next to constant velocity and a classical ORB + essential-matrix VO on the real
  KITTI clip, under the same protocols.

`grid` runs a list of training runs resumably; `summary` turns run records into mean ± std tables and plots.
Each is driven by `cuvo experiment NAME` (cuvo.cli.experiment_cmd).
"""
