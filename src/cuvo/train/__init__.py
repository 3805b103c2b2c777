"""Two-stage training of CUVO (paper §IV-A): configs, the training loop, checkpoints, DDP, logging.

    from cuvo.train import stage1, stage2, load_config
    result = stage1.train("configs/smoke/stage1.yaml", ["trainer.max_steps=100"])
    stage1.evaluate_pose_net(result.final_checkpoint, held_out)

Modules: `config` (dataclass schema, YAML, overrides), `trainer` (the loop, `RunResult`), `stage1`,
`stage2`, `checkpoint` (atomic, verified), `distributed` (torchrun/DDP), `logging` (TensorBoard, CSV/JSON,
progress bar), `validation` (held-out loss, direction/rotation errors, ATE), `data`/`datasets`/`sampling`
(keyed per-sample seeding, bad-sample handling), `inputs`, `views`. See docs/training.md.
"""

from cuvo.train.config import ConfigError, TrainConfig, load_config, save_config

_LAZY = {
    "Trainer": "cuvo.train.trainer",
    "RunResult": "cuvo.train.trainer",
    "TrainingError": "cuvo.train.trainer",
    "evaluate_pose_net": "cuvo.train.validation",
    "load_checkpoint": "cuvo.train.checkpoint",
    "CheckpointError": "cuvo.train.checkpoint",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'cuvo.train' has no attribute {name!r}")


__all__ = ["ConfigError", "TrainConfig", "load_config", "save_config", *_LAZY]
