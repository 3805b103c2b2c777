"""A `CUVOConfig` as JSON: in a checkpoint's metadata (`cuvo_config`) and in the `config.json` of a Hugging
Face-layout folder (`cuvo.weights.pretrained`)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

from cuvo import __version__
from cuvo.errors import UserError, WeightsError
from cuvo.models.cuvo import CUVOConfig

CHECKPOINT_FORMAT = "cuvo.model"
"""The `format` entry of a CUVO checkpoint's metadata and of `config.json`."""
WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
CARD_FILE = "README.md"
MODEL_TYPE = "cuvo"
FILES = (WEIGHTS_FILE, CONFIG_FILE, CARD_FILE)


def is_pretrained_folder(path: str | os.PathLike) -> bool:
    """True for a folder holding `model.safetensors` and `config.json`."""
    path = Path(path)
    return path.is_dir() and (path / WEIGHTS_FILE).is_file() and (path / CONFIG_FILE).is_file()


# -- config.json ---------------------------------------------------------------------------------------


def config_record(config, network_size=None, weights_sha256: str | None = None, extra: dict | None = None) -> dict:
    """The `config.json` content for a `CUVOConfig`."""
    record = {"model_type": MODEL_TYPE, "format": CHECKPOINT_FORMAT, "cuvo_version": __version__,
              "cuvo_config": config_to_dict(config),
              "network_size": list(network_size) if network_size else list(config.image_size)}
    if weights_sha256:
        record["weights_sha256"] = weights_sha256
    record.update(extra or {})
    return record


def read_config(folder: str | os.PathLike) -> tuple[object, tuple[int, int] | None, str | None]:
    """(CUVOConfig, network size, weights sha256 or None) from a folder's `config.json`."""
    path = Path(folder) / CONFIG_FILE
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise WeightsError(f"{path}: not found (a Hugging Face-layout folder needs config.json)") from None
    except json.JSONDecodeError as exc:
        raise WeightsError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(record, dict) or record.get("model_type") != MODEL_TYPE:
        raise WeightsError(f"{path}: model_type must be {MODEL_TYPE!r}, got "
                           f"{record.get('model_type') if isinstance(record, dict) else type(record).__name__!r}")
    if not isinstance(record.get("cuvo_config"), dict):
        raise WeightsError(f"{path}: no cuvo_config object")
    try:
        config = config_from_dict(record["cuvo_config"])
    except (UserError, TypeError, ValueError) as exc:
        raise WeightsError(f"{path}: cuvo_config: {exc}") from None
    size = record.get("network_size")
    try:
        size = None if size is None else (int(size[0]), int(size[1]))
    except (TypeError, ValueError, IndexError):
        raise WeightsError(f"{path}: network_size must be [H, W], got {size!r}") from None
    sha = record.get("weights_sha256")
    return config, size, (str(sha) if sha else None)



def config_to_dict(config: CUVOConfig) -> dict:
    """`CUVOConfig` -> JSON-able dict (the nested `PoseNetConfig` under "pose", every field stored)."""
    return config.to_dict()


def config_from_dict(data: Mapping) -> CUVOConfig:
    """dict (from `config_to_dict`) -> `CUVOConfig`; an unknown key or a wrong value is a `WeightsError`."""
    try:
        return CUVOConfig.from_dict(data)
    except UserError as exc:
        raise WeightsError(f"checkpoint configuration does not fit this version of cuvo ({exc})") from None
