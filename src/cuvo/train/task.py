"""What a training stage supplies to the `Trainer` (`Task`) and what a run returns (`RunResult`).

`cuvo.train.stage1.Stage1Task` and `cuvo.train.stage2.Stage2Task` implement `Task`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import nn
from torch.utils.data import Dataset

from cuvo.train.config import TrainConfig
from cuvo.train.validation import HeldOutSequence


@dataclass
class RunResult:
    """What a finished (or stopped) run returns."""

    run_dir: Path
    """The run folder (config.yaml, metrics.csv/jsonl, tensorboard/, checkpoints/)."""
    final_checkpoint: Path | None
    """The last checkpoint written (None if the run wrote none)."""
    step: int
    """Optimizer steps (iterations) done in total."""
    epoch: int
    """Epochs completed."""
    train_metrics: dict[str, float] = field(default_factory=dict)
    """The last logged training metrics."""
    val_metrics: dict[str, float] = field(default_factory=dict)
    """The last validation metrics."""
    val_history: list[dict[str, float]] = field(default_factory=list)
    """Every validation of this process, in order ({"step": ..., metrics...})."""
    losses: list[float] = field(default_factory=list)
    """The training loss of every step run by this process (NaN for skipped steps)."""
    bad_steps: int = 0
    """Steps skipped because of a non-finite loss or gradient."""
    bad_samples: int = 0
    """Samples skipped because they could not be loaded or were not finite."""
    stopped: str = "completed"
    """"completed", "max_steps" or "signal"."""


class Task:
    """What a stage supplies to the `Trainer` (see `Stage1Task`, `Stage2Task`)."""

    stage: int = 0

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg

    def build_model(self) -> nn.Module:
        raise NotImplementedError

    def init_weights(self, model: nn.Module) -> None:
        """Load initial weights (`cfg.init`) into a freshly built model."""

    def trainable_parameters(self, model: nn.Module):
        return [p for p in model.parameters() if p.requires_grad]

    def has_unused_parameters(self) -> bool:
        """True when some trainable parameters get no gradient in a step (DDP must then look for them)."""
        return False

    def prepare(self, sample) -> dict[str, torch.Tensor]:
        """An unbatched (possibly augmented) `PairSample` -> network inputs + "target" (runs in workers)."""
        raise NotImplementedError

    def predict(self, model: nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """A batch dict on the device -> (B,6) predicted encodings."""
        raise NotImplementedError

    def views_fn(self) -> Callable | None:
        """`(sample, generator) -> [views]` for `cfg.augment` (None for strategy "none")."""
        return None

    def train_dataset(self) -> Dataset:
        raise NotImplementedError

    def val_dataset(self) -> Dataset | None:
        return None

    def val_sequences(self) -> list[HeldOutSequence]:
        return []
