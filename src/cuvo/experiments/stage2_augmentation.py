"""Table IX analogue: the analogy augmentation in stage 2 — each strategy trains the full CUVO model from the
same stage-1 initialisation on images through the frozen flow network, at several training-set sizes.

| row | augmentation | how the views are used |
|---|---|---|
| none | - | - |
| reversal, hmirror, rotation | that one | "separate": one optimizer step per view, as the stage-1 rows |
| full | reversal + hmirror + rotation (the paper's "Full": every method but vertical mirroring) | the analogous loss, Eq. 24 |

Each view is a new image pair, so the frozen flow network runs once per view: a row with k views costs about
k times the steps of "none". Every row trains the same optimizer steps; a smaller size means more epochs."""

from __future__ import annotations

from pathlib import Path

from cuvo.experiments.grid import GridRun, check_rows

CONFIG = "configs/experiments/stage2_small.yaml"
ROWS: dict[str, tuple[str, ...]] = {
    "none": ("augment.strategy=none",),
    "reversal": ("augment.strategy=reversal", "augment.loss_mode=separate"),
    "hmirror": ("augment.strategy=hmirror", "augment.loss_mode=separate"),
    "rotation": ("augment.strategy=rotation", "augment.loss_mode=separate"),
    "full": ("augment.strategy=full", "augment.loss_mode=analogous"),
}
"""Row name -> the config overrides that make it."""
PAPER_LABELS = {"none": "No augmentation", "reversal": "Temporal reversal", "hmirror": "Horizontal mirroring",
                "rotation": "Random rotation", "full": "Full (analogous loss)"}


def build_runs(sizes, rows, seeds, init: str | Path, steps: int | None = None, config: str | Path = CONFIG,
               extra: tuple[str, ...] = ()) -> list[GridRun]:
    """One run per (row, training pairs, seed), named `<row>_<pairs>_s<seed>`, all from the stage-1 run `init`."""
    check_rows(rows, ROWS)
    runs = []
    for pairs in sizes:
        for row in rows:
            for seed in seeds:
                overrides = ("model.cuvo.variant=full", *ROWS[row], f"data.train.pairs={int(pairs)}",
                             f"init.checkpoint={init}", f"seed={int(seed)}")
                if steps is not None:
                    overrides += (f"trainer.max_steps={int(steps)}",)
                runs.append(GridRun(name=f"{row}_{int(pairs)}_s{int(seed)}", config=str(config),
                                    overrides=overrides + tuple(extra),
                                    labels={"row": row, "pairs": int(pairs), "seed": int(seed)}))
    return runs
