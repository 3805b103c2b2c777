"""Table VIII / Fig. 10 analogue: stage-1 test loss against training-set size for each augmentation strategy.

Rows (the paper's Table VIII, plus the reversal approximation of docs/design.md §4):

| row | augmentation | how the views are used |
|---|---|---|
| none | - | - |
| reversal, hmirror, vmirror, rotation | that one | "separate": one optimizer step per view (the paper's rows without the analogous loss) |
| analogy | reversal + hmirror + rotation | separate |
| analogy_loss | reversal + hmirror + rotation | the analogous loss, Eq. 24 (one step on the joint loss) |
| reversal_paper | the paper's reversal (-I_6 motion, -F flow) instead of the exact one | separate |

Every run trains the same number of optimizer steps (`steps`) from the same config, so a smaller data size
means more epochs over fewer pairs, as in the paper's subsets. The test loss is the loss on held-out pairs
(other generator seeds); the ATE is on held-out rendered sequences (exact flow, ground-truth step scale).
"""

from __future__ import annotations

from pathlib import Path

from cuvo.experiments.grid import GridRun, size_grid

CONFIG = "configs/experiments/stage1_small.yaml"
"""The reduced stage-1 setting (relative to the repository root)."""

ROWS: dict[str, tuple[str, ...]] = {
    "none": ("augment.strategy=none",),
    "reversal": ("augment.strategy=reversal", "augment.loss_mode=separate"),
    "hmirror": ("augment.strategy=hmirror", "augment.loss_mode=separate"),
    "vmirror": ("augment.strategy=vmirror", "augment.loss_mode=separate"),
    "rotation": ("augment.strategy=rotation", "augment.loss_mode=separate"),
    "analogy": ("augment.strategy=full", "augment.loss_mode=separate"),
    "analogy_loss": ("augment.strategy=full", "augment.loss_mode=analogous"),
    "reversal_paper": ("augment.strategy=reversal", "augment.loss_mode=separate", "augment.reversal_mode=paper"),
}
"""Row name -> the config overrides that make it."""

TABLE8_ROWS = ("none", "reversal", "hmirror", "vmirror", "rotation", "analogy", "analogy_loss")
"""The rows of the paper's Table VIII, in its order (the `configs/table8` presets are generated from these rows
of `ROWS` by `python -m cuvo.experiments.table_presets`)."""

PAPER_LABELS = {
    "none": "No augmentation", "reversal": "Temporal reversal", "hmirror": "Horizontal mirroring",
    "vmirror": "Vertical mirroring", "rotation": "Random rotation", "analogy": "Analogy augmentation",
    "analogy_loss": "Analogy augmentation + analogous loss", "reversal_paper": "Temporal reversal (paper's -I_6)",
}


def build_runs(sizes, rows, seeds, steps: int | None = None, config: str | Path = CONFIG,
               extra: tuple[str, ...] = ()) -> list[GridRun]:
    """The grid: one run per (row, training pairs, seed), named `<row>_<pairs>_s<seed>`."""
    return size_grid(sizes, rows, seeds, ROWS, config, steps=steps, extra=extra)
