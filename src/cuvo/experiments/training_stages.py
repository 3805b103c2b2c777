"""Table VII analogue: single-stage vs two-stage training of the full CUVO model in stage 2.

- `two_stage`: the paper's procedure — the pose network starts from a stage-1 run (trained on ground-truth
  flow), then stage 2 trains it on images through the frozen flow network;
- `single_stage`: stage 2 alone, the pose network from its initialisation, the same steps;
- `single_stage_long`: stage 2 alone for `LONG_FACTOR` times the steps (learning-rate milestones scaled
  alike), so the single-stage model gets as many optimizer steps as the two stages together (200 + 100).
Every row sees the same images, seeds and held-out data (configs/experiments/stage2_small.yaml)."""

from __future__ import annotations

from pathlib import Path

from cuvo.experiments.grid import GridRun, check_rows

CONFIG = "configs/experiments/stage2_small.yaml"
ROWS = ("single_stage", "single_stage_long", "two_stage")
PAPER_LABELS = {"single_stage": "Single-stage", "single_stage_long": "Single-stage, 3x steps",
                "two_stage": "Two-stage (ours)"}
LONG_FACTOR = 3
"""The stage-1 run of the experiments (200 steps) plus the stage-2 run (100 steps) = 3 x 100 steps."""


def build_runs(rows, seeds, init: str | Path, steps: int | None = None, config: str | Path = CONFIG,
               extra: tuple[str, ...] = ()) -> list[GridRun]:
    """One run per (row, seed), named `<row>_s<seed>`; `init` is the stage-1 run of the two-stage rows."""
    from cuvo.train.config import load_config

    check_rows(rows, ROWS)
    base = load_config(config)
    base_steps = int(steps) if steps is not None else int(base.trainer.max_steps)
    runs = []
    for row in rows:
        for seed in seeds:
            overrides = ("model.cuvo.variant=full", f"seed={int(seed)}")
            if row == "two_stage":
                overrides += (f"init.checkpoint={init}",)
            if row == "single_stage_long":
                scale = LONG_FACTOR * base_steps / int(base.trainer.max_steps)
                milestones = ",".join(str(int(round(m * scale))) for m in base.optim.milestones)
                overrides += (f"trainer.max_steps={LONG_FACTOR * base_steps}", f"optim.milestones=[{milestones}]")
            elif steps is not None:
                overrides += (f"trainer.max_steps={base_steps}",)
            runs.append(GridRun(name=f"{row}_s{int(seed)}", config=str(config), overrides=overrides + tuple(extra),
                                labels={"row": row, "pairs": 0, "seed": int(seed)}))
    return runs
