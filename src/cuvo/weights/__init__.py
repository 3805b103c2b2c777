"""Loading weights: the official SEA-RAFT and TartanVO releases, our checkpoints and the bundled model.

    from cuvo.weights import load_searaft, load_tartanvo_posenet
    flow_net = load_searaft("Tartan-C-T-TSKH-spring540x960-S.pth", variant="S")
    pose_net = load_tartanvo_posenet("tartanvo_1914.pkl")

Every loader is strict (missing/unexpected keys are an error that lists them) and never unpickles code.
"""

from __future__ import annotations

from cuvo.weights.searaft import load_searaft
from cuvo.weights.tartanvo import load_tartanvo_posenet

__all__ = ["load_searaft", "load_tartanvo_posenet"]
