"""Loading weights: the official SEA-RAFT and TartanVO releases, our checkpoints and the bundled model.

    from cuvo.weights import load_searaft, load_tartanvo_posenet
    flow_net = load_searaft("Tartan-C-T-TSKH-spring540x960-S.pth", variant="S")
    pose_net = load_tartanvo_posenet("tartanvo_1914.pkl")

Every loader is strict (missing/unexpected keys are an error that lists them) and never unpickles code.
"""

from __future__ import annotations


def load_searaft(source, variant: str = "S"):
    """SEA-RAFT in eval mode from an official `.pth`, an HF `model.safetensors`, a `module.`-prefixed
    state dict, one of our checkpoints, or a mapping with the official names. See `cuvo.weights.searaft`."""
    from cuvo.weights.searaft import load_searaft as _load

    return _load(source, variant=variant)


def load_tartanvo_posenet(source):
    """TartanVO's pose network (VOFlowRes) in eval mode from a mapping with the official names or a path
    (including the official `tartanvo_1914.pkl`). See `cuvo.weights.tartanvo`."""
    from cuvo.weights.tartanvo import load_tartanvo_posenet as _load

    return _load(source)
