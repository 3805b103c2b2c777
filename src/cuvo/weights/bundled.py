"""The bundled CUVO weights: a registry by name, each file sha256-checked before it is read.

    from cuvo.weights.checkpoint import load_cuvo
    model = load_cuvo("cuvo_synthetic")                   # bundled: file + sha256 check + model card

The bundled models live in `cuvo/weights/bundled/<name>/` (package data), each a Hugging Face-layout folder
(`model.safetensors`, `config.json`, the `README.md` model card; `cuvo.weights.pretrained`, built by
`cuvo.weights.build_bundled`). The sha256 of each `model.safetensors` is written here in code, so a replaced or
corrupt file is refused before it is read.
`CUVO_BUNDLED_DIR` points the registry at another folder (for tests, or a checkout without the files).
The checkpoint format and the loader are `cuvo.weights.checkpoint`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from cuvo.errors import UserError, WeightsError
from cuvo.weights.safe_load import sha256_file

@dataclass(frozen=True)
class BundledWeights:
    """One entry of the registry."""

    name: str
    filename: str
    """The weights file relative to `bundled_dir()`: `<name>/model.safetensors`, a Hugging Face-layout folder
    (`cuvo.weights.pretrained`) with `config.json` and the `README.md` model card beside it."""
    sha256: str | None
    """Hex sha256 of the file; None until the lead has trained and registered it (loading is refused)."""
    card: str | None = None
    """The model card relative to `bundled_dir()` (default: `README.md` beside the weights file)."""
    description: str = ""


REGISTRY: dict[str, BundledWeights] = {
    "cuvo_synthetic": BundledWeights(
        name="cuvo_synthetic",
        filename="cuvo_synthetic/model.safetensors",
        card="cuvo_synthetic/README.md",
        sha256="1e565c5e191c1ebad0dfe7eb8401f3d89964ad0818937dd73768a75f47ec59ec",  # sha256sum of the shipped file
        description="CUVO (full variant, SEA-RAFT-S, 112x160) trained through both stages on the synthetic generator on a CPU; "
                    "for the demo and for trying the pipeline, not for benchmarks",
    ),
}
DEFAULT_BUNDLED = "cuvo_synthetic"


def bundled_dir() -> Path:
    """The folder holding the bundled files (`CUVO_BUNDLED_DIR` or the package's `weights/bundled/`)."""
    override = os.environ.get("CUVO_BUNDLED_DIR")
    return Path(override) if override else Path(__file__).resolve().parent / "bundled"


def bundled_path(name: str = DEFAULT_BUNDLED) -> Path:
    """Path of a bundled weights file (it may not exist)."""
    return bundled_dir() / _entry(name).filename


def model_card_path(name: str = DEFAULT_BUNDLED) -> Path:
    """Path of a bundled model's card."""
    entry = _entry(name)
    return bundled_dir() / (entry.card or str(Path(entry.filename).parent / "README.md"))


def is_bundled_available(name: str = DEFAULT_BUNDLED) -> bool:
    """True when the file is present and a sha256 is registered for it (the hash itself is checked at load)."""
    entry = _entry(name)
    return entry.sha256 is not None and bundled_path(name).is_file()


def _entry(name: str) -> BundledWeights:
    if name not in REGISTRY:
        raise UserError(f"unknown bundled weights {name!r}; available: {', '.join(sorted(REGISTRY))}")
    return REGISTRY[name]


def verify_file(path: str | Path, expected_sha256: str) -> None:
    """Raise `WeightsError` unless the file's sha256 equals `expected_sha256` (hex, case-insensitive)."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: weights file not found")
    actual = sha256_file(path)
    if actual.lower() != expected_sha256.strip().lower():
        raise WeightsError(
            f"{path}: sha256 mismatch (expected {expected_sha256.strip().lower()[:16]}..., file has {actual[:16]}...): "
            "the file is corrupt or not the expected weights"
        )


def resolve_bundled(name: str = DEFAULT_BUNDLED) -> Path:
    """Path of a bundled file after checking that it exists and matches its registered sha256."""
    entry = _entry(name)
    path = bundled_path(name)
    if not path.is_file():
        raise WeightsError(
            f"bundled weights {name!r} are not installed (no {path}); pass --weights PATH to a CUVO checkpoint"
        )
    if entry.sha256 is None:
        raise WeightsError(f"bundled weights {name!r}: no sha256 registered in cuvo/weights/bundled.py; refusing to load {path}")
    verify_file(path, entry.sha256)
    return path
