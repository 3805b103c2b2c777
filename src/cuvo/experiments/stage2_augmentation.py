"""Table IX analogue: the analogy augmentation in stage 2 — each strategy trains the full CUVO model from the
same stage-1 initialisation on images through the frozen flow network, at several training-set sizes.

| row | augmentation | how the views are used |
|---|---|---|
| none | - | - |
| reversal, hmirror, rotation | that one | "separate": one optimizer step per view, as the stage-1 rows |
| full | reversal + hmirror + rotation (the paper's "Full": every method but vertical mirroring) | the analogous loss, Eq. 24 |
| analogy | reversal + hmirror + rotation | separate (the best stage-1 row) |

Each view is a new image pair, so the frozen flow network runs once per view: a row with k views costs about
k times the steps of "none". Every row trains the same optimizer steps; a smaller size means more epochs."""

from __future__ import annotations

from pathlib import Path

from cuvo.experiments import stage1_augmentation as stage1
from cuvo.experiments.grid import GridRun, size_grid

CONFIG = "configs/experiments/stage2_small.yaml"
ROWS: dict[str, tuple[str, ...]] = {**{row: stage1.ROWS[row] for row in ("none", "reversal", "hmirror", "rotation")},
                                    "full": stage1.ROWS["analogy_loss"], "analogy": stage1.ROWS["analogy"]}
"""Row name -> the config overrides that make it (the stage-1 experiment's rows of the same strategies)."""
TABLE9_ROWS = ("none", "reversal", "hmirror", "rotation", "full")
"""The rows of the paper's Table IX, in its order (the `configs/table9` presets are generated from these rows
of `ROWS`). Open choice: the single-strategy rows use "separate" as in Table VIII; the paper says only that
"Full" combines the three strategies with the analogous loss."""
PAPER_LABELS = {**{row: stage1.PAPER_LABELS[row] for row in ("none", "reversal", "hmirror", "rotation")},
                "full": "Full (analogous loss)", "analogy": "Full, separate gradients"}


def build_runs(sizes, rows, seeds, init: str | Path, steps: int | None = None, config: str | Path = CONFIG,
               extra: tuple[str, ...] = ()) -> list[GridRun]:
    """One run per (row, training pairs, seed), named `<row>_<pairs>_s<seed>`, all from the stage-1 run `init`."""
    return size_grid(sizes, rows, seeds, ROWS, config, common=("model.cuvo.variant=full", f"init.checkpoint={init}"),
                     steps=steps, extra=extra)
