"""Table VI analogue: the module ablation in stage 2 — baseline, +C (context attention), +U (uncertainty-
selected local pose) and full — each trained for the same steps from the same stage-1 initialisation on
rendered sequences with moving objects, test loss on held-out pairs and ATE on held-out sequences."""

from __future__ import annotations

from pathlib import Path

from cuvo.experiments.grid import GridRun, check_rows
from cuvo.models.pose.config import VARIANTS

CONFIG = "configs/experiments/stage2_small.yaml"
ROWS = {variant: variant for variant in VARIANTS}
"""Row name -> `model.cuvo.variant`."""
PAPER_LABELS = {"baseline": "Baseline", "context": "+C", "uncertainty": "+U", "full": "+C +U (full)"}


def build_runs(rows, seeds, init: str | Path, steps: int | None = None, config: str | Path = CONFIG,
               extra: tuple[str, ...] = ()) -> list[GridRun]:
    """One run per (row, seed), named `<row>_s<seed>`; all start from the stage-1 run `init`."""
    check_rows(rows, ROWS)
    runs = []
    for row in rows:
        for seed in seeds:
            overrides = (f"model.cuvo.variant={ROWS[row]}", f"init.checkpoint={init}", f"seed={int(seed)}")
            if steps is not None:
                overrides += (f"trainer.max_steps={int(steps)}",)
            runs.append(GridRun(name=f"{row}_s{int(seed)}", config=str(config), overrides=overrides + tuple(extra),
                                labels={"row": row, "pairs": 0, "seed": int(seed)}))
    return runs
