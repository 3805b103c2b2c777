"""Training checkpoints: safetensors weights + a state file, written atomically, verified on load.

Layout of one checkpoint (a folder under `<run>/checkpoints/`):

    step-00001234/
        model.safetensors   the model's state dict (the unwrapped module, never `module.`-prefixed)
        state.pt            optimizer, scheduler, step/epoch/batch counters, RNG states, extra counters
                            (plain containers and tensors only: read with `torch.load(weights_only=True)`)
        config.yaml         the resolved run config (plain YAML, schema version inside)
        meta.json           step, epoch, time, git revision, torch version, metrics at save time
        MANIFEST.json       {file: {bytes, sha256}} of the four files above, written last

Writing (`save_checkpoint`): every file goes into a temporary folder `.tmp-step-...-<pid>` and is fsynced,
the manifest is written and fsynced last, the folder is fsynced and then renamed to its final name (an
atomic step on POSIX file systems), and the parent folder is fsynced. A process killed at any moment (even
SIGKILL) leaves either the complete new checkpoint or only a `.tmp-*` folder that loading ignores and the next
save removes; the previous checkpoint is untouched. Older checkpoints are pruned only after the new one is in
place, keeping the `keep` newest (default 2: the new one and the previous good one).

Loading (`load_checkpoint`) checks that the manifest exists and that every file has the recorded size and
sha256; a truncated or corrupt checkpoint raises `CheckpointError` that names the bad file and the newest
checkpoint that is still good (to pass to `--resume`).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import random
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save

from cuvo.weights.checkpoint_folders import (  # the folder layout lives in weights, which loads checkpoints too
    CheckpointError,
    checkpoint_name,
    checkpoints_dir,
    list_checkpoints,
    resolve_checkpoint,
)
from cuvo.weights.safe_load import read_tensor_file, sha256_file, unwrap_state_dict

CHECKPOINT_FORMAT = 1
"""Version of the checkpoint layout above (recorded in meta.json)."""

FILES = ("model.safetensors", "state.pt", "config.yaml", "meta.json")
MANIFEST = "MANIFEST.json"


@dataclass
class Checkpoint:
    """A loaded checkpoint."""

    path: Path
    """The checkpoint folder."""
    model: dict[str, torch.Tensor]
    """The model state dict (CPU tensors)."""
    state: dict[str, Any]
    """optimizer, scheduler, step, epoch, batch_in_epoch, rng, counters, ... (see `save_checkpoint`)."""
    config_yaml: str
    """The resolved config of the run, as saved."""
    meta: dict[str, Any] = field(default_factory=dict)
    """meta.json: step, epoch, git revision, time, metrics."""

    @property
    def step(self) -> int:
        return int(self.state["step"])


# ----------------------------------------------------------------------------------------------- helpers


def git_revision(start: str | Path | None = None) -> str:
    """`<sha>` (with `-dirty` when the work tree has changes) of the git checkout holding this package, or
    "unknown" when there is none."""
    where = Path(start) if start else Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10)
        if sha.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                               capture_output=True, text=True, timeout=10)
        return sha.stdout.strip() + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def rng_state() -> dict[str, Any]:
    """The global RNG states (Python, NumPy, torch CPU and CUDA) as plain containers and tensors."""
    py = random.getstate()
    np_state = np.random.get_state()
    state = {
        "python": [py[0], list(py[1]), py[2]],
        "numpy": {"name": np_state[0], "keys": torch.from_numpy(np_state[1].astype(np.int64)),
                  "pos": int(np_state[2]), "has_gauss": int(np_state[3]), "cached_gaussian": float(np_state[4])},
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what `rng_state` returned."""
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    n = state["numpy"]
    np.random.set_state((n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["cached_gaussian"]))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_file(path: Path, data: bytes) -> None:
    """Write `data` to `path` and fsync it (one place, so tests can interrupt a write)."""
    with open(path, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Replace `path` with `data` atomically: temp file in the same folder, fsync, rename, fsync folder."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    _write_file(tmp, data)
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def atomic_write_text(path: str | Path, text: str) -> None:
    """`atomic_write_bytes` for UTF-8 text."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _safetensors_bytes(state_dict: dict[str, torch.Tensor]) -> bytes:
    tensors = {k: v.detach().to("cpu").contiguous().clone() for k, v in state_dict.items()}
    return save(tensors, metadata={"format": "pt"})


# ----------------------------------------------------------------------------------------------- save


def save_checkpoint(directory: str | Path, *, step: int, model_state: dict[str, torch.Tensor],
                    state: dict[str, Any], config_yaml: str, meta: dict[str, Any] | None = None,
                    keep: int = 2) -> Path:
    """Write `directory/step-<step>/` atomically (see the module docstring) and prune to `keep` checkpoints.

    `state` holds the training state (optimizer, scheduler, counters, ...); `step` and the RNG states are added
    here. Returns the checkpoint folder.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for stale in directory.glob(".tmp-*"):  # left by a process killed while writing
        shutil.rmtree(stale, ignore_errors=True)
    name = checkpoint_name(step)
    tmp = directory / f".tmp-{name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()

    full_state = dict(state)
    full_state["step"] = int(step)
    full_state.setdefault("rng", rng_state())
    buffer = io.BytesIO()
    torch.save(full_state, buffer)
    meta = dict(meta or {})
    meta.setdefault("format", CHECKPOINT_FORMAT)
    meta["step"] = int(step)
    meta.setdefault("time", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    meta.setdefault("git_revision", git_revision())
    meta.setdefault("torch", torch.__version__)
    blobs = {
        "model.safetensors": _safetensors_bytes(model_state),
        "state.pt": buffer.getvalue(),
        "config.yaml": config_yaml.encode("utf-8"),
        "meta.json": json.dumps(meta, indent=2, sort_keys=True, default=str).encode("utf-8"),
    }
    manifest = {"format": CHECKPOINT_FORMAT, "files": {}}
    for fname in FILES:
        _write_file(tmp / fname, blobs[fname])
        manifest["files"][fname] = {"bytes": len(blobs[fname]), "sha256": hashlib.sha256(blobs[fname]).hexdigest()}
    _write_file(tmp / MANIFEST, json.dumps(manifest, indent=2, sort_keys=True).encode("utf-8"))
    _fsync_dir(tmp)

    final = directory / name
    if final.exists():  # the same step saved again (e.g. after resuming from it): swap it out safely
        old = directory / f".tmp-replaced-{name}-{os.getpid()}"
        os.rename(final, old)
        os.rename(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, final)
    _fsync_dir(directory)
    prune_checkpoints(directory, keep=keep)
    return final


def prune_checkpoints(directory: str | Path, keep: int = 2) -> None:
    """Delete all but the `keep` newest checkpoints (keep ≤ 0 keeps all)."""
    if keep <= 0:
        return
    for old in list_checkpoints(directory)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)


# ----------------------------------------------------------------------------------------------- verify / load


def verify_checkpoint(path: str | Path) -> None:
    """Raise `CheckpointError` unless `path` is a complete checkpoint whose files match their manifest."""
    path = Path(path)
    if not path.is_dir():
        raise CheckpointError(f"{path}: checkpoint folder not found")
    manifest_path = path / MANIFEST
    if not manifest_path.is_file():
        raise CheckpointError(f"{path}: incomplete checkpoint (no {MANIFEST}; the write was interrupted)")
    try:
        manifest = json.loads(manifest_path.read_text())
        files = manifest["files"]
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{manifest_path}: corrupt manifest ({exc})") from None
    for fname in FILES:
        entry = files.get(fname)
        target = path / fname
        if entry is None:
            raise CheckpointError(f"{path}: manifest lists no {fname}")
        if not target.is_file():
            raise CheckpointError(f"{target}: missing from the checkpoint")
        size = target.stat().st_size
        if size != entry["bytes"]:
            raise CheckpointError(f"{target}: truncated or modified ({size} bytes, the manifest says "
                                  f"{entry['bytes']})")
        if sha256_file(target) != entry["sha256"]:
            raise CheckpointError(f"{target}: corrupt (sha256 differs from the manifest)")


def _good_alternatives(path: Path) -> str:
    others = [p for p in reversed(list_checkpoints(path.parent)) if p != path]
    for other in others:
        try:
            verify_checkpoint(other)
        except CheckpointError:
            continue
        return f"; the previous good checkpoint is {other} (resume from it with --resume {other})"
    return "; no other good checkpoint was found next to it"


def load_checkpoint(path: str | Path, verify: bool = True) -> Checkpoint:
    """Load and verify a checkpoint (`path` as in `resolve_checkpoint`). Raises `CheckpointError` naming the
    bad file and the newest good checkpoint beside it when the chosen one is truncated or corrupt."""
    ckpt = resolve_checkpoint(path)
    try:
        if verify:
            verify_checkpoint(ckpt)
        model = dict(load_file(str(ckpt / "model.safetensors"), device="cpu"))
        state = torch.load(str(ckpt / "state.pt"), map_location="cpu", weights_only=True)
        config_yaml = (ckpt / "config.yaml").read_text(encoding="utf-8")
        meta = json.loads((ckpt / "meta.json").read_text(encoding="utf-8"))
    except CheckpointError as exc:
        raise CheckpointError(f"{exc}{_good_alternatives(ckpt)}") from None
    except Exception as exc:  # unreadable despite a good manifest (only when verify=False)
        raise CheckpointError(f"{ckpt}: cannot read checkpoint ({exc.__class__.__name__}: {exc})"
                              f"{_good_alternatives(ckpt)}") from None
    return Checkpoint(path=ckpt, model=model, state=state, config_yaml=config_yaml, meta=meta)


def load_model_weights(path: str | Path) -> dict[str, torch.Tensor]:
    """Only the model state dict of a checkpoint (verified), for initialisation and evaluation. `path` may
    also be a bare `.safetensors` file."""
    path = Path(path)
    if path.is_file():
        return unwrap_state_dict(read_tensor_file(path))
    return load_checkpoint(path).model


__all__ = [
    "CHECKPOINT_FORMAT", "Checkpoint", "CheckpointError", "save_checkpoint", "load_checkpoint", "verify_checkpoint",
    "resolve_checkpoint", "list_checkpoints", "prune_checkpoints", "load_model_weights", "git_revision",
    "rng_state", "set_rng_state", "atomic_write_bytes", "atomic_write_text", "checkpoints_dir", "checkpoint_name",
]
