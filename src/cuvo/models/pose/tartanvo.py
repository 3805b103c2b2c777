"""TartanVO's pose network (`VOFlowRes`): the CUVO baseline, key-compatible with the official weights.

    net = TartanVOPoseNet()                    # or cuvo.weights.load_tartanvo_posenet("tartanvo_1914.pkl")
    pose = net(torch.cat([flow_quarter * 0.05, intrinsics_layer], dim=1))   # (B,4,112,160) -> (B,6)

The output is `[tx, ty, tz, rx, ry, rz]` in the network encoding (NED axes / `POSE_STD`, docs/design.md §2.1);
`cuvo.models.pose.encoding.encoding_to_motion` turns it into `T_c0_c1`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from cuvo.errors import UserError
from cuvo.models.pose.encoder import (
    INPUT_CHANNELS,
    STAGES,
    TARTANVO_FIRSTCONV_CHANNELS,
    TARTANVO_STAGE_BLOCKS,
    TARTANVO_STAGE_CHANNELS,
    TartanVOEncoder,
)
from cuvo.models.pose.heads import HEAD_FEATURE_SHAPE, HEAD_GRID, PoseHead, check_pose_input_size, global_pose

GLOBAL_PREFIXES = ("firstconv.", "layer1.", "layer2.", "layer3.", "layer4.", "layer5.", "voflow_trans.", "voflow_rot.")
"""Prefixes of TartanVO's pose-network entries (encoder + global heads): the part stage 2 takes from stage 1."""


def check_pose_input(x: torch.Tensor, channels: int = INPUT_CHANNELS, name: str = "pose input",
                     head_channels: int = HEAD_FEATURE_SHAPE[0]) -> None:
    """Raise `UserError` unless `x` is a float (B,channels,H,W) tensor of a size the FC heads take
    (`head_channels`: the last stage's width, for the message)."""
    if not isinstance(x, torch.Tensor) or x.ndim != 4 or x.shape[1] != channels:
        shape = tuple(x.shape) if isinstance(x, torch.Tensor) else type(x).__name__
        raise UserError(f"{name} must be (B,{channels},H,W), got {shape}")
    if not x.is_floating_point():
        raise UserError(f"{name} must be a floating-point tensor, got {x.dtype}")
    check_pose_input_size(int(x.shape[2]), int(x.shape[3]), head_channels)


class TartanVOPoseNet(TartanVOEncoder):
    """Encoder (`firstconv`, `layer1..layer5`) + global heads (`voflow_trans`, `voflow_rot`); 15,135,142
    parameters, state-dict names identical to the official `VOFlowRes`.

    The widths default to TartanVO's; other widths give the same layout (and names) with
    `C_layer5·2·3`-input heads, which TartanVO's weights do not fit.
    """

    def __init__(self, firstconv_channels: int = TARTANVO_FIRSTCONV_CHANNELS,
                 stage_channels: Sequence[int] = TARTANVO_STAGE_CHANNELS,
                 stage_blocks: Sequence[int] = TARTANVO_STAGE_BLOCKS):
        super().__init__(firstconv_channels, stage_channels, stage_blocks)
        head_in = self.stage_widths["layer5"] * HEAD_GRID[0] * HEAD_GRID[1]
        self.voflow_trans = PoseHead(head_in)
        self.voflow_rot = PoseHead(head_in)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B,4,H,W) `[flow*0.05 @1/4, K^c @1/4]` -> (B,6) pose in the network encoding (H, W as in
        `check_pose_input_size`; the paper's 112x160)."""
        check_pose_input(x, head_channels=self.stage_widths["layer5"])
        return global_pose(self.voflow_trans, self.voflow_rot, self.encode(x)[-1])

    def stage_outputs(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """(B,4,H,W) -> {stage name: (B,C_s,H_s,W_s)} for `firstconv`, `layer1..layer5` (for debugging/tests)."""
        check_pose_input(x, head_channels=self.stage_widths["layer5"])
        return dict(zip(STAGES, self.encode(x)))
