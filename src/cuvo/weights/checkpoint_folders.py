"""Where the checkpoints of a training run are: `<run>/checkpoints/step-NNNNNNNN/` folders.

`cuvo.train.checkpoint` writes and verifies them (the files inside are described there); `cuvo.weights.checkpoint`
finds the newest one to load a run folder as a model. Only complete checkpoints carry the final name (a write
goes to a `.tmp-*` folder and is renamed into place), so listing needs no verification.
"""

from __future__ import annotations

import re
from pathlib import Path

from cuvo.errors import UserError

STEP_FOLDER = re.compile(r"^step-(\d{8,})$")
"""Name of one checkpoint folder: `step-` and the optimizer step, zero-padded to at least 8 digits."""


class CheckpointError(UserError):
    """A checkpoint is missing, incomplete, truncated or corrupt."""


def checkpoint_name(step: int) -> str:
    """The folder name of the checkpoint at optimizer step `step`."""
    return f"step-{int(step):08d}"


def step_of(path: Path) -> int | None:
    """The step of a checkpoint folder's name, None for any other name."""
    m = STEP_FOLDER.match(path.name)
    return int(m.group(1)) if m else None


def list_checkpoints(directory: str | Path) -> list[Path]:
    """Checkpoint folders (complete by construction: only renamed into place) under `directory`, oldest
    first. Temporary `.tmp-*` folders of interrupted writes are ignored."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = [p for p in directory.iterdir() if p.is_dir() and step_of(p) is not None]
    return sorted(found, key=step_of)


def checkpoints_dir(run_dir: str | Path) -> Path:
    """The folder holding a run's checkpoints."""
    return Path(run_dir) / "checkpoints"


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint folder from `path`: a checkpoint itself, a `checkpoints/` folder or a run folder (its
    newest checkpoint). Raises `CheckpointError` when none is found."""
    path = Path(path)
    if step_of(path) is not None and path.is_dir():
        return path
    for candidate_dir in (path, checkpoints_dir(path)):
        found = list_checkpoints(candidate_dir)
        if found:
            return found[-1]
    if not path.exists():
        raise CheckpointError(f"{path}: no such checkpoint or run folder")
    raise CheckpointError(f"{path}: no checkpoint found (expected step-NNNNNNNN folders here or in checkpoints/)")
