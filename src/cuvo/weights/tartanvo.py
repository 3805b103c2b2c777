"""TartanVO's pose network (`VOFlowRes`) weights: official checkpoints and stage-1 initialisation.

    from cuvo.weights import load_tartanvo_posenet
    net = load_tartanvo_posenet("tartanvo_1914.pkl")      # TartanVOPoseNet in eval mode
    pose = net(x)                                          # (B,4,112,160) -> (B,6), network encoding

`source` is a path (`.pkl`/`.pth`/`.pt`/`.safetensors`, read with `weights_only=True`, so a pickle that
carries code is refused) or a mapping of names to tensors. The official `tartanvo_1914.pkl` holds the whole
VONet: PWC-Net entries (`flowNet.*`) and the pose network under `flowPoseNet.` — or `module.flowPoseNet.`
when saved from DataParallel. The pose-network prefix is found from the key `...firstconv.0.0.weight`,
stripped, and the other entries are ignored. Loading is strict: a missing, unexpected or mis-shaped pose
network entry raises `WeightsError` listing it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch

from cuvo.errors import WeightsError
from cuvo.models.pose.tartanvo import GLOBAL_PREFIXES, TartanVOPoseNet
from cuvo.models.state_dict import load_strict
from cuvo.weights.safe_load import read_tensor_file, strip_prefix, unwrap_state_dict

ANCHOR_KEY = "firstconv.0.0.weight"
"""The entry whose name locates the pose network inside a larger checkpoint."""

def _as_state_dict(source) -> dict[str, torch.Tensor]:
    if isinstance(source, (str, Path)):
        return unwrap_state_dict(read_tensor_file(source))
    if isinstance(source, Mapping):
        return unwrap_state_dict(source)
    raise WeightsError(f"weights source must be a path or a mapping of names to tensors, got {type(source).__name__}")


def find_posenet_prefix(state_dict: Mapping[str, torch.Tensor]) -> str:
    """The prefix in front of the pose-network names (`""`, `"flowPoseNet."`, `"module.flowPoseNet."`,
    `"pose_net."`, ...); `WeightsError` if there is none or more than one."""
    prefixes = sorted({k[: -len(ANCHOR_KEY)] for k in state_dict if k == ANCHOR_KEY or k.endswith("." + ANCHOR_KEY)})
    if not prefixes:
        shown = ", ".join(sorted(state_dict)[:5])
        raise WeightsError(
            f"no TartanVO pose-network entries (a key ending in '{ANCHOR_KEY}') in the weights; first keys: {shown}"
        )
    if len(prefixes) > 1:
        raise WeightsError(f"several pose networks in the weights (prefixes {prefixes}); pass one of them alone")
    return prefixes[0]


def posenet_state_dict(source, extra: str = "error") -> dict[str, torch.Tensor]:
    """The pose-network entries of `source` with the prefix stripped.

    `extra="error"` keeps every entry under the prefix (so strict loading reports unexpected ones);
    `extra="ignore"` keeps only the encoder and global heads (for stage-2 initialisation from a CUVO pose
    network that also holds a decoder etc.).
    """
    if extra not in ("error", "ignore"):
        raise ValueError(f"extra must be 'error' or 'ignore', got {extra!r}")
    state_dict = _as_state_dict(source)
    entries = strip_prefix(state_dict, find_posenet_prefix(state_dict))
    if extra == "ignore":
        entries = {k: v for k, v in entries.items() if k.startswith(GLOBAL_PREFIXES)}
    return entries


def load_tartanvo_posenet(source):
    """TartanVO's pose network from `source` (path or mapping, see the module docstring), in eval mode.

    Returns a `cuvo.models.pose.tartanvo.TartanVOPoseNet` whose `forward(x)` maps (B,4,112,160)
    `[flow·0.05 @1/4, K^c @1/4]` to (B,6) in the network encoding. Raises `WeightsError` when the weights do not
    fit (the message lists missing/unexpected/mis-shaped names) or cannot be read safely.
    """
    net = TartanVOPoseNet()
    entries = posenet_state_dict(source, extra="error")
    entries = {k: v.to(torch.float32) if v.is_floating_point() else v for k, v in entries.items()}
    load_strict(net, entries, what="TartanVO pose network")
    return net.eval()
