"""Re-run the held-out validation of a finished run with the current metric code (no training): for metrics
added after the run was trained, or to check a run folder someone else produced."""

from __future__ import annotations

import json
from pathlib import Path

from cuvo.errors import UserError

CACHE_NAME = "revalidated.json"
"""File in the run folder holding the last re-validation: {"checkpoint": folder name, "val": metrics}."""


def revalidate_run(run_dir: str | Path, use_cache: bool = True) -> dict[str, float]:
    """Held-out metrics of the newest checkpoint of `run_dir`, from the run's own `config.yaml` (its held-out
    data, seeds and thread count). Cached in `<run_dir>/revalidated.json` per checkpoint."""
    from cuvo.train.checkpoint import atomic_write_text, resolve_checkpoint
    from cuvo.train.config import config_from_yaml_text
    from cuvo.train.distributed import DistInfo
    from cuvo.train.stage1 import Stage1Task
    from cuvo.train.stage2 import Stage2Task
    from cuvo.train.trainer import Trainer, torch_settings

    run_dir = Path(run_dir)
    config_path = run_dir / "config.yaml"
    if not config_path.is_file():
        raise UserError(f"{run_dir}: not a run folder (no config.yaml)")
    checkpoint = resolve_checkpoint(run_dir)
    cache = run_dir / CACHE_NAME
    if use_cache and cache.is_file():
        cached = json.loads(cache.read_text())
        if cached.get("checkpoint") == checkpoint.name:
            return cached["val"]
    cfg = config_from_yaml_text(config_path.read_text(encoding="utf-8"), where=str(config_path))
    task = Stage1Task(cfg) if cfg.stage == 1 else Stage2Task(cfg)
    with torch_settings(cfg):
        metrics = Trainer(cfg, task, run_dir=run_dir, dist_info=DistInfo()).validate_checkpoint(checkpoint)
    atomic_write_text(cache, json.dumps({"checkpoint": checkpoint.name, "val": metrics}, indent=2, default=str) + "\n")
    return metrics
