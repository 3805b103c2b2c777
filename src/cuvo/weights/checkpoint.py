"""CUVO checkpoints: the file format, writing one, and loading a model from any accepted source.

    from cuvo.weights.checkpoint import load_cuvo
    model = load_cuvo("cuvo_synthetic")                   # bundled: file + sha256 check (`cuvo.weights.bundled`)
    model = load_cuvo("runs/stage2/best.safetensors")     # one of our checkpoints
    model = load_cuvo("my_model/")                        # a Hugging Face-layout folder (config.json first)
    model = load_cuvo("random")                           # randomly initialised (tests, profiling)
    model = load_cuvo(path, flow_weights="Tartan-C-T-TSKH-spring540x960-S.pth")   # official SEA-RAFT

CUVO checkpoint (safetensors) = the `CUVO` state dict (`flow_net.*` SEA-RAFT, `pose_net.*` pose network;
a `model.`/`module.`/`_orig_mod.` prefix is removed) with the model configuration as JSON in the metadata
entry `cuvo_config` (`CUVOConfig` fields, `pose` nested) and optionally `network_size` ("[H, W]"). Also
accepted: a training run / checkpoint folder of `cuvo train` (its `model.safetensors`, configuration from the
`config.yaml` beside it), and a stage-1 pose-network state dict (no prefix). Without a stored configuration
the variant is inferred from the keys. A checkpoint without `flow_net.*` entries needs `flow_weights`.
Every loaded model carries a `cuvo.models.provenance.WeightsRecord` (`model.weights_record`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from pathlib import Path

import torch
import yaml
from safetensors import safe_open
from safetensors.torch import save_file

from cuvo.errors import WeightsError
from cuvo.models.cuvo import CUVO, CUVOConfig
from cuvo.models.pose.config import variant_of
from cuvo.models.provenance import FlowWeightsRecord, WeightsRecord
from cuvo.models.state_dict import load_strict
from cuvo.weights.bundled import DEFAULT_BUNDLED, REGISTRY, resolve_bundled, verify_file
from cuvo.weights.checkpoint_folders import resolve_checkpoint
from cuvo.weights.config_json import (CHECKPOINT_FORMAT, CONFIG_FILE, MODEL_TYPE, WEIGHTS_FILE, config_from_dict,
                                      config_to_dict, read_config)
from cuvo.weights.safe_load import read_tensor_file, sha256_file, unwrap_state_dict
from cuvo.weights.searaft import alias_pairs, fill_aliases, guess_variant, load_searaft

PREFIXES = ("module.", "_orig_mod.", "model.")
RANDOM = "random"
"""`--weights random`: a randomly initialised model (seeded), for tests and profiling only."""


def save_cuvo_checkpoint(model, path: str | Path, metadata: Mapping[str, str] | None = None,
                         include_flow: bool = True) -> Path:
    """Write a `CUVO` model as a safetensors checkpoint (config in the metadata), atomically. Returns the path.

    SEA-RAFT's shortcut BatchNorms have two names (`bn3.*` and `downsample.1.*`, one tensor); only `bn3.*` is
    stored (as in the official HF safetensors) and the alias is refilled at load."""
    path = Path(path)
    aliases = {f"flow_net.{alias}" for _, alias in alias_pairs(model.flow_net)}  # refilled from bn3.* at load
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()
             if (include_flow or not k.startswith("flow_net.")) and k not in aliases}
    meta = {"format": CHECKPOINT_FORMAT, "cuvo_config": json.dumps(config_to_dict(model.config))}
    size = model.weights_record.network_size if model.weights_record is not None else None
    if size:
        meta["network_size"] = json.dumps(list(size))
    meta.update({str(k): str(v) for k, v in (metadata or {}).items()})
    tmp = path.with_name(path.name + ".tmp")
    save_file(state, str(tmp), metadata=meta)
    os.replace(tmp, path)
    return path


def _read_checkpoint(path: Path) -> tuple[dict, dict]:
    """(state dict without wrapper prefixes, metadata) of a CUVO checkpoint file."""
    metadata: dict = {}
    if path.suffix == ".safetensors":
        state = read_tensor_file(path)
        try:
            with safe_open(str(path), framework="pt") as handle:
                metadata = dict(handle.metadata() or {})
        except Exception:  # already read above; a metadata problem only loses the config
            metadata = {}
    else:
        obj = read_tensor_file(path)
        if isinstance(obj, Mapping):
            for key in ("cuvo_config", "config"):
                if isinstance(obj.get(key), Mapping):
                    metadata["cuvo_config"] = json.dumps(obj[key])
                    break
        try:
            state = unwrap_state_dict(obj)
        except WeightsError as exc:
            raise WeightsError(f"{path}: {exc}") from None
    changed = True
    while changed:
        changed = False
        for prefix in PREFIXES:
            if state and all(k.startswith(prefix) for k in state):
                state = {k[len(prefix):]: v for k, v in state.items()}
                changed = True
    return state, metadata


def _checkpoint_model_file(folder: Path) -> Path:
    """`model.safetensors` of the newest checkpoint in a run / checkpoint folder."""
    direct = folder / "model.safetensors"
    if direct.is_file():
        return direct
    return resolve_checkpoint(folder) / "model.safetensors"


def _hf_config(path: Path):
    """(CUVOConfig, network size, sha256) from the `config.json` beside a `model.safetensors` (the Hugging Face
    layout, `cuvo.weights.pretrained`), or None when there is none."""
    config_file = path.parent / CONFIG_FILE
    if path.name != WEIGHTS_FILE or not config_file.is_file():
        return None
    try:  # another library's config.json (e.g. SEA-RAFT's own HF folder) is not ours to read
        if json.loads(config_file.read_text(encoding="utf-8")).get("model_type") != MODEL_TYPE:
            return None
    except (json.JSONDecodeError, AttributeError):
        return None
    return read_config(path.parent)


def _parse_size(value) -> tuple[int, int] | None:
    try:
        if isinstance(value, str):
            value = json.loads(value)
        h, w = (int(v) for v in value)
        return h, w
    except (TypeError, ValueError):
        return None


def _training_config(path: Path, network_size):
    """(CUVOConfig, network size) from `model.cuvo` of the training `config.yaml` (`cuvo.train.config`) beside
    `path`, else (None, size). The size is the model's `image_size`, which stage 2 trains at."""
    config_file = path.with_name("config.yaml")
    if not config_file.is_file():
        return None, network_size
    try:
        model = (yaml.safe_load(config_file.read_text(encoding="utf-8")) or {}).get("model") or {}
        config = CUVOConfig.from_dict(model.get("cuvo") or {})
    except Exception:  # an unreadable training config only loses the stored settings; keys still decide
        return None, network_size
    return config, network_size or config.image_size


def infer_config(state_dict: Mapping[str, torch.Tensor]):
    """A `CUVOConfig` guessed from checkpoint keys (variant from the pose-network modules present, SEA-RAFT
    variant from its block names)."""
    has_context = any(k.startswith("pose_net.context_attention.") for k in state_dict)
    has_local = any(k.startswith("pose_net.decoder.") for k in state_dict)
    variant = variant_of(use_context=has_context, use_uncertainty=has_local)
    flow_keys = {k[len("flow_net."):]: v for k, v in state_dict.items() if k.startswith("flow_net.")}
    flow_variant = guess_variant(flow_keys) or "S"
    return CUVOConfig(variant=variant, flow_variant=flow_variant)


def load_cuvo(source: str | Path = DEFAULT_BUNDLED, flow_weights: str | Path | None = None,
              expected_sha256: str | None = None, config=None, seed: int = 0):
    """A `CUVO` model in eval mode (CPU) from a bundled name, a checkpoint path or `"random"`.

    Args:
        source: a registry name (`cuvo_synthetic`), a path to a CUVO checkpoint (.safetensors, or a .pt/.pth
            holding plain containers), or "random" (seeded random initialisation, for tests only).
        flow_weights: official SEA-RAFT weights (.pth / HF model.safetensors) replacing the checkpoint's flow net.
        expected_sha256: checked against the file of any source, bundled or a path (for a path without it, a
            `<path>.sha256` file next to it is used when present); refused for "random", which has no file.
        config: `CUVOConfig` for "random" (default: the full model), or to override a checkpoint's stored one.
        seed: seed for "random".

    Raises:
        WeightsError (a `UserError`): missing file, hash mismatch, unsafe pickle, keys that do not fit.
    """
    text = str(source)
    if expected_sha256 is not None and text == RANDOM:
        raise WeightsError("--weights-sha256: random weights have no file to check")
    if text == RANDOM:
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            model = CUVO(config or CUVOConfig())
        record = WeightsRecord(source=RANDOM, seed=seed)
    else:
        if text in REGISTRY:
            path = resolve_bundled(text)
            sha = REGISTRY[text].sha256
            if expected_sha256 is not None:  # the user's pin holds for a bundled file too
                verify_file(path, expected_sha256)
            hf_config = _hf_config(path)
        else:
            path = Path(text)
            if path.is_dir():  # a training run or checkpoint folder (cuvo.train.checkpoint layout)
                path = _checkpoint_model_file(path)
            if not path.is_file():
                hint = f"; bundled weights: {', '.join(sorted(REGISTRY))}" if not path.suffix else ""
                raise WeightsError(f"{path}: weights file not found{hint}")
            hf_config = _hf_config(path)
            if expected_sha256 is None and hf_config is not None:
                expected_sha256 = hf_config[2]
            sidecar = path.with_name(path.name + ".sha256")
            if expected_sha256 is None and sidecar.is_file():
                expected_sha256 = sidecar.read_text().split()[0] if sidecar.read_text().split() else None
            if expected_sha256:
                verify_file(path, expected_sha256)
            sha = sha256_file(path)
        state, metadata = _read_checkpoint(path)
        if state and not any(k.startswith(("flow_net.", "pose_net.")) for k in state) and \
                any(k.startswith("voflow_trans.") for k in state):
            state = {f"pose_net.{k}": v for k, v in state.items()}  # a stage-1 pose-network checkpoint
        network_size = None
        if config is None and hf_config is not None:  # config.json of a Hugging Face-layout folder comes first
            config, network_size = hf_config[0], hf_config[1]
        if config is None and "cuvo_config" in metadata:
            try:
                config = config_from_dict(json.loads(metadata["cuvo_config"]))
            except json.JSONDecodeError:
                raise WeightsError(f"{path}: the checkpoint's cuvo_config metadata is not valid JSON") from None
        if "network_size" in metadata and network_size is None:
            network_size = _parse_size(metadata["network_size"])
        if config is None:
            config, network_size = _training_config(path, network_size)
        config = config or infer_config(state)
        model = CUVO(config)
        flow_state = {k[len("flow_net."):]: v for k, v in state.items() if k.startswith("flow_net.")}
        pose_state = {k[len("pose_net."):]: v for k, v in state.items() if k.startswith("pose_net.")}
        other = sorted(k for k in state if not k.startswith(("flow_net.", "pose_net.")))
        if other:
            shown = ", ".join(other[:5]) + (" ..." if len(other) > 5 else "")
            raise WeightsError(f"{path}: not a CUVO checkpoint ({len(other)} entries outside flow_net./pose_net.: {shown})")
        if not pose_state:
            raise WeightsError(f"{path}: the checkpoint holds no pose-network (pose_net.*) weights")
        try:
            load_strict(model.pose_net, pose_state, what=f"CUVO pose network ({config.variant})")
        except WeightsError as exc:
            raise WeightsError(f"{path}: {exc}") from None
        if flow_state:
            try:
                load_strict(model.flow_net, fill_aliases(flow_state, model.flow_net), what="SEA-RAFT flow network")
            except WeightsError as exc:
                raise WeightsError(f"{path}: {exc}") from None
        elif flow_weights is None:
            raise WeightsError(f"{path}: the checkpoint holds no flow-network weights; pass --flow-weights (official SEA-RAFT)")
        record = WeightsRecord(source=str(path), sha256=sha, variant=config.variant, flow_variant=config.flow_variant,
                               network_size=None if network_size is None else (int(network_size[0]),
                                                                               int(network_size[1])))
    if flow_weights is not None:
        flow_net = load_searaft(flow_weights, variant=model.config.flow_variant)
        model.flow_net.load_state_dict(flow_net.state_dict(), strict=True)
        record = dataclasses.replace(record, flow_weights=FlowWeightsRecord(str(flow_weights),
                                                                            sha256_file(flow_weights)))
    model.weights_record = record
    return model.eval()
