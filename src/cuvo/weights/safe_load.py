"""Safe reading of state dicts from files and mappings.

Shared by every weight loader (SEA-RAFT, TartanVO, our checkpoints):
- pickles are read with `torch.load(weights_only=True)`, so a file that carries code is refused;
- safetensors files are read with `safetensors.torch.load_file`.
Loading into a module is strict (`cuvo.models.state_dict.load_strict`).
"""

from __future__ import annotations

import hashlib
import pickle
from collections.abc import Iterable, Mapping
from pathlib import Path

import torch
from safetensors.torch import load_file

from cuvo.errors import WeightsError


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


_TORCH_MAGIC = (b"PK\x03\x04", b"\x80")
"""How a `torch.save` file starts: a zip archive (PyTorch >= 1.6) or a pickle (protocol 2+ opcode)."""


def read_tensor_file(path: str | Path) -> dict:
    """Read a `.safetensors`, `.pth`, `.pt`, `.pkl` or `.ckpt` file without executing any code in it.

    Returns the loaded object (for safetensors, a flat `{name: Tensor}` dict). Raises `WeightsError` for a
    missing file, a corrupt file, or a pickle that needs code to load.
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: weights file not found")
    if path.suffix == ".safetensors":
        try:
            return dict(load_file(str(path), device="cpu"))
        except Exception as exc:  # safetensors raises several types for bad headers
            raise WeightsError(f"{path}: not a readable safetensors file ({exc})") from None
    with open(path, "rb") as handle:
        head = handle.read(4)
    if not head.startswith(_TORCH_MAGIC):
        raise WeightsError(f"{path}: not a weights file (neither .safetensors nor a PyTorch zip archive or pickle; "
                           f"it starts with bytes {head.hex()})")
    try:
        return torch.load(str(path), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        first = next((ln for ln in lines if "GLOBAL" in ln or "global" in ln), None)
        if first is None:  # not a forbidden object: a pickle that is simply broken
            detail = lines[-2] if len(lines) >= 2 else (lines[0] if lines else "corrupt pickle")
            raise WeightsError(f"{path}: cannot read weights file (corrupt pickle: {detail})") from None
        raise WeightsError(
            f"{path}: refused to load: the pickle holds objects other than tensors and plain containers "
            f"(loading it would run code). {first}"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError) as exc:
        raise WeightsError(f"{path}: cannot read weights file ({exc.__class__.__name__}: {exc})") from None


def unwrap_state_dict(obj, keys: Iterable[str] = ("state_dict", "model", "model_state_dict", "weights")) -> dict:
    """Return the flat `{name: Tensor}` mapping inside `obj` (a checkpoint dict may nest it under a key)."""
    if isinstance(obj, Mapping):
        if obj and all(isinstance(v, torch.Tensor) for v in obj.values()):
            return dict(obj)
        for key in keys:
            inner = obj.get(key)
            if isinstance(inner, Mapping) and inner and all(isinstance(v, torch.Tensor) for v in inner.values()):
                return dict(inner)
    raise WeightsError("no state dict (a mapping of names to tensors) found in the weights")


def strip_prefix(state_dict: Mapping[str, torch.Tensor], prefix: str) -> dict:
    """Keys starting with `prefix`, with the prefix removed; other keys are dropped."""
    return {k[len(prefix):]: v for k, v in state_dict.items() if k.startswith(prefix)}
