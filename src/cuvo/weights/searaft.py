"""Loading SEA-RAFT weights: the official releases, `module.`-prefixed copies and our own checkpoints.

Accepted sources (`load_searaft(source, variant)`):
- a path to an official Google-Drive `.pth` (a flat state dict with both alias names of each projected
  shortcut's BatchNorm, `...0.bn3.*` and `...0.downsample.1.*`);
- a path to an HF-hub `model.safetensors` (the aliases `...downsample.1.*` are dropped; they are refilled from
  `bn3`);
- a state dict whose keys all carry a `module.` (DataParallel/DDP) or `_orig_mod.` (torch.compile) prefix;
- one of our checkpoints (`save_searaft_checkpoint`: `{"format": "cuvo.searaft", "variant", "config",
  "state_dict"}`), or any dict nesting the state dict under `state_dict` / `model`;
- a mapping with the official key names.

Loading is strict (missing/unexpected keys and shape mismatches raise `WeightsError` listing them),
pickles are read with `weights_only=True` (a pickle that needs code is refused), and the two alias names
must hold equal tensors when both are present.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch

from cuvo.errors import UserError, WeightsError
from cuvo.models.flow.config import SEARAFTConfig, searaft_config
from cuvo.models.flow.searaft import SEARAFT
from cuvo.models.state_dict import load_strict
from cuvo.weights.safe_load import read_tensor_file, strip_prefix, unwrap_state_dict

CHECKPOINT_FORMAT = "cuvo.searaft"
WRAPPER_PREFIXES = ("module.", "_orig_mod.")


def alias_pairs(model: torch.nn.Module) -> list[tuple[str, str]]:
    """(canonical, alias) state-dict names that are one tensor in `model` (`bn3.*` and `downsample.1.*`)."""
    pairs = []
    for name, module in model.named_modules():
        downsample = getattr(module, "downsample", None)
        bn3 = getattr(module, "bn3", None)
        if bn3 is not None and downsample is not None and downsample[1] is bn3:
            for key in bn3.state_dict():
                pairs.append((f"{name}.bn3.{key}", f"{name}.downsample.1.{key}"))
    return pairs


def _strip_wrapper_prefixes(state_dict: dict) -> dict:
    changed = True
    while changed and state_dict:
        changed = False
        for prefix in WRAPPER_PREFIXES:
            if all(key.startswith(prefix) for key in state_dict):
                state_dict = strip_prefix(state_dict, prefix)
                changed = True
    return state_dict


def fill_aliases(state_dict: Mapping[str, torch.Tensor], model: torch.nn.Module) -> dict:
    """Complete the alias names of `model` in `state_dict`: a missing `downsample.1.*` (HF safetensors) is
    copied from `bn3.*` and vice versa. Raises `WeightsError` when both are present and differ."""
    filled = dict(state_dict)
    for canonical, alias in alias_pairs(model):
        if canonical in filled and alias not in filled:
            filled[alias] = filled[canonical]
        elif alias in filled and canonical not in filled:
            filled[canonical] = filled[alias]
        elif canonical in filled and alias in filled:
            a, b = filled[canonical], filled[alias]
            if a.shape != b.shape or not torch.equal(a, b):
                raise WeightsError(f"weights: {canonical} and {alias} must be the same tensor but differ")
    return filled


def guess_variant(state_dict: Mapping[str, torch.Tensor]) -> str | None:
    """"S" or "M" from the residual-block names of the context encoder, None when unclear."""
    blocks = {key.split(".")[2] for key in state_dict if key.startswith("cnet.layer3.")}
    if not blocks:
        return None
    return "M" if len(blocks) == 6 else "S" if len(blocks) == 2 else None


def _read_source(source) -> tuple[dict, str, dict]:
    """(flat state dict, description, our checkpoint's metadata: {"variant", "config"} or {})."""
    if isinstance(source, (str, Path)):
        what = str(source)
        obj = read_tensor_file(source)
    elif isinstance(source, Mapping):
        what = "mapping"
        obj = source
    else:
        raise UserError(f"load_searaft: source must be a path or a mapping of names to tensors, got {type(source).__name__}")
    meta = {}
    if isinstance(obj, Mapping) and obj.get("format") == CHECKPOINT_FORMAT:
        meta = {"variant": obj.get("variant"), "config": obj.get("config")}
    try:
        state_dict = unwrap_state_dict(obj)
    except WeightsError as exc:
        raise WeightsError(f"{what}: {exc}") from None
    return _strip_wrapper_prefixes(state_dict), what, meta


def load_searaft(source, variant: str | SEARAFTConfig | None = "S") -> SEARAFT:
    """SEA-RAFT with weights from `source`, in eval mode, on the CPU.

    Args:
        source: path (`.pth`/`.pt`/`.ckpt`/`.safetensors`) or mapping; see the module docstring.
        variant: "S", "M", a `SEARAFTConfig`, or None to take it from our checkpoint's metadata or the keys.

    Raises:
        WeightsError: unreadable or unsafe file, missing/unexpected keys, shape mismatches, variant clash.
    """
    state_dict, what, meta = _read_source(source)
    meta_variant = meta.get("variant")
    if variant is None:
        variant = meta_variant or guess_variant(state_dict)
        if variant is None:
            raise WeightsError(f"{what}: cannot tell the SEA-RAFT variant from the weights; pass variant='S' or 'M'")
    config = searaft_config(variant)
    if meta_variant is not None:
        if str(meta_variant).upper() != config.name.upper():
            raise WeightsError(f"{what}: checkpoint holds SEA-RAFT-{meta_variant}, but variant={config.name!r} was requested")
        if isinstance(meta.get("config"), Mapping) and not isinstance(variant, SEARAFTConfig):
            config = SEARAFTConfig.from_dict(meta["config"])  # keeps e.g. a changed default `iters`
    model = SEARAFT(config)
    state_dict = fill_aliases(state_dict, model)
    try:
        load_strict(model, state_dict, what=f"SEA-RAFT-{config.name}")
    except WeightsError as exc:
        hint = guess_variant(state_dict)
        extra = f" (the weights look like variant {hint!r})" if hint and hint != config.name else ""
        raise WeightsError(f"{what}: {exc}{extra}") from None
    return model.eval()


def save_searaft_checkpoint(model: SEARAFT, path: str | Path) -> Path:
    """Write `model` as our checkpoint (torch.save of plain containers, loadable with weights_only=True),
    atomically (temp file + rename). Returns the path."""
    path = Path(path)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "variant": model.config.name,
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path
