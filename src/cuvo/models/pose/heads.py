"""The global pose heads `voflow_trans` / `voflow_rot` of TartanVO (docs/design.md §3.2).

Each head: flatten(256x2x3 = 1536) -> Linear 128 + ReLU -> Linear 32 + ReLU -> Linear 3, laid out as
`Sequential(Sequential(Linear, ReLU), Sequential(Linear, ReLU), Linear)` so the names match the official
`voflow_trans.0.0.weight`, ..., `voflow_trans.2.bias`. With other encoder widths the input is
`C_layer5 x 2 x 3` (e.g. 128x2x3 = 768 at width multiplier 0.5).
"""

from __future__ import annotations

import torch
from torch import nn

from cuvo.errors import UserError
from cuvo.models.pose.encoder import stage_size

HEAD_FEATURE_SHAPE = (256, 2, 3)
"""The encoder output TartanVO's FC heads take (C, H, W); the flatten order is channel-major as in TartanVO."""

HEAD_GRID = HEAD_FEATURE_SHAPE[1:]
"""The (H, W) grid of the last encoder stage the FC heads take, whatever the width."""

_SIZE_HINT = ("the pose input must be 65..128 pixels high and 129..192 wide (the paper's 112x160, i.e. a 448x640 "
              "flow-network input)")


class PoseHead(nn.Sequential):
    """One FC head: (B, in_features = C_layer5·2·3, 1536 for TartanVO) -> (B, 3)."""

    def __init__(self, in_features: int = 1536, hidden: tuple[int, int] = (128, 32), out_features: int = 3):
        super().__init__(
            nn.Sequential(nn.Linear(in_features, hidden[0]), nn.ReLU(inplace=True)),
            nn.Sequential(nn.Linear(hidden[0], hidden[1]), nn.ReLU(inplace=True)),
            nn.Linear(hidden[1], out_features),
        )

    @property
    def feature_channels(self) -> int:
        """Channels of the (C,2,3) encoder output this head takes."""
        return self[0][0].in_features // (HEAD_GRID[0] * HEAD_GRID[1])


def check_pose_input_size(height: int, width: int, channels: int = HEAD_FEATURE_SHAPE[0]) -> None:
    """Raise `UserError` unless a (H, W) pose input reaches the (2, 3) grid the FC heads take after six stride-2
    stages (H in 65..128, W in 129..192). `channels` (the last stage's width) only enters the message."""
    got = (stage_size(height, "layer5"), stage_size(width, "layer5"))
    if got != HEAD_GRID:
        raise UserError(
            f"a {height}x{width} pose input gives a {got[0]}x{got[1]} last encoder stage, but the global pose heads "
            f"take {channels}x2x3 features: {_SIZE_HINT}"
        )


def check_head_features(feature: torch.Tensor, input_size: tuple[int, int] | None = None,
                        channels: int = HEAD_FEATURE_SHAPE[0]) -> None:
    """Raise `UserError` unless `feature` is (B,channels,2,3), the only size the FC heads take."""
    expected = (channels, *HEAD_GRID)
    if tuple(feature.shape[1:]) != expected:
        where = f" for a pose input of {input_size[0]}x{input_size[1]}" if input_size else ""
        raise UserError(
            f"the global pose heads take encoder features of shape {expected}, got {tuple(feature.shape[1:])}{where}; "
            f"{_SIZE_HINT}"
        )


def global_pose(voflow_trans: PoseHead, voflow_rot: PoseHead, feature: torch.Tensor) -> torch.Tensor:
    """(B,C,2,3) last encoder stage (C = 256 for TartanVO) -> (B,6) `[T_g, R_g]` in the network encoding."""
    check_head_features(feature, channels=voflow_trans.feature_channels)
    flat = feature.reshape(feature.shape[0], -1)
    return torch.cat([voflow_trans(flat), voflow_rot(flat)], dim=1)
