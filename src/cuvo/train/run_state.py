"""The mutable state of one training run, kept apart from the loop that advances it.

- `TrainPosition`: where the run is (step, epoch, batch inside the epoch) and its bad-step/-sample counters;
  what a checkpoint stores to resume at the same place.
- `ThroughputWindow`: samples/s, data-wait fraction and mean loss since the last logged step.
- `StopSignal`: SIGINT/SIGTERM become a flag the loop checks at step boundaries.
"""

from __future__ import annotations

import math
import signal
import threading
from dataclasses import dataclass, field


@dataclass
class TrainPosition:
    """Where a run is. `batch_in_epoch` counts the batches of the current epoch already trained."""

    step: int = 0
    """Optimizer steps (iterations) done."""
    epoch: int = 0
    """Epochs completed."""
    batch_in_epoch: int = 0
    """Batches of the current epoch done (the resume point inside the epoch)."""
    counters: dict = field(default_factory=lambda: {"bad_steps": 0, "bad_samples": 0, "samples_seen": 0,
                                                      "consecutive_bad": 0})
    """Skipped steps, skipped samples, samples seen and the current run of consecutive skipped steps."""

    def count_step(self) -> None:
        """One optimizer step (or skipped step) done."""
        self.step += 1
        self.batch_in_epoch += 1

    def close_epoch(self, steps_per_epoch: int) -> bool:
        """After `count_step`: when the epoch's batches are all done, move to the next epoch and return True."""
        if self.batch_in_epoch < steps_per_epoch:
            return False
        self.epoch += 1
        self.batch_in_epoch = 0
        return True

    def state(self) -> dict:
        """The checkpoint entries of the position."""
        return {"epoch": self.epoch, "batch_in_epoch": self.batch_in_epoch, "counters": dict(self.counters)}

    @classmethod
    def from_state(cls, state: dict) -> "TrainPosition":
        """The position a checkpoint's training state (`state["step"]`, ...) was written at."""
        position = cls(step=int(state["step"]), epoch=int(state["epoch"]), batch_in_epoch=int(state["batch_in_epoch"]))
        position.counters.update(state.get("counters", {}))
        return position


@dataclass
class ThroughputWindow:
    """Training throughput and loss since the last log line."""

    samples: int = 0
    seconds: float = 0.0
    wait_seconds: float = 0.0
    loss_sum: float = 0.0
    losses: int = 0

    def add(self, samples: int, seconds: float, wait_seconds: float, loss: float) -> None:
        """One step: `samples` over all ranks, its wall time, the part spent waiting for data, its loss (a
        non-finite loss of a skipped step is left out of the mean)."""
        self.samples += samples
        self.seconds += seconds
        self.wait_seconds += wait_seconds
        if math.isfinite(loss):
            self.loss_sum += loss
            self.losses += 1

    def loss_state(self) -> dict:
        """The part a checkpoint keeps, so that the first logged loss after a resume averages the same steps as
        an uninterrupted run (the throughput restarts: it measures this process)."""
        return {"loss_sum": self.loss_sum, "losses": self.losses}

    @classmethod
    def from_loss_state(cls, state: dict | None) -> "ThroughputWindow":
        """A window holding a checkpoint's `loss_state` (empty for None: checkpoints written before it existed)."""
        if not state:
            return cls()
        return cls(loss_sum=float(state["loss_sum"]), losses=int(state["losses"]))

    @property
    def samples_per_s(self) -> float:
        return self.samples / max(self.seconds, 1e-9)

    @property
    def wait_fraction(self) -> float:
        """Share of the wall time spent waiting for the data loader."""
        return self.wait_seconds / max(self.seconds, 1e-9)

    @property
    def mean_loss(self) -> float:
        return self.loss_sum / max(self.losses, 1)


class StopSignal:
    """SIGINT/SIGTERM set a flag; the loop checkpoints and stops at the next step boundary."""

    def __init__(self):
        self.received: int | None = None
        self._old: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.received is not None:  # a second signal: stop now
            raise KeyboardInterrupt
        self.received = signum

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False
