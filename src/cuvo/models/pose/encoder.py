"""TartanVO's CNN encoder: `firstconv` and the residual stages `layer1..layer5` (DESIGN §3.2).

Input (B,4,H,W) = [flow u, flow v (×0.05, 1/4 resolution), K_x, K_y]; six stages of stride 2 each:

| stage     | blocks | channels | size at 112x160 |
|-----------|--------|----------|-----------------|
| firstconv | 3 conv | 32       | 56x80           |
| layer1    | 3      | 64       | 28x40           |
| layer2    | 4      | 128      | 14x20           |
| layer3    | 6      | 128      | 7x10            |
| layer4    | 7      | 256      | 4x5             |
| layer5    | 3      | 256      | 2x3             |
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch
from torch import nn

from cuvo.models.pose.blocks import conv_relu, residual_stage

STAGES = ("firstconv", "layer1", "layer2", "layer3", "layer4", "layer5")
"""Encoder stage names, in order (also the official parameter-name prefixes)."""

STAGE_CHANNELS = {"firstconv": 32, "layer1": 64, "layer2": 128, "layer3": 128, "layer4": 256, "layer5": 256}
"""Output channels of each stage."""

INPUT_CHANNELS = 4
"""flow u, flow v, K_x, K_y."""


def stage_size(size: int, stage: str) -> int:
    """Spatial size (H or W) of a stage's output for an input of `size` pixels (each stage: ceil(x/2))."""
    for name in STAGES:
        size = (size - 1) // 2 + 1
        if name == stage:
            return size
    raise KeyError(stage)


class TartanVOEncoder(nn.Module):
    """`firstconv` + `layer1..layer5` of TartanVO's `VOFlowRes`, with the official parameter names.

    Used as the base class of the TartanVO and CUVO pose networks, so that their state dicts keep the official
    names (`firstconv.0.0.weight`, `layer1.0.conv1.0.weight`, ...) at the top level.
    """

    def __init__(self):
        super().__init__()
        self.firstconv = nn.Sequential(
            conv_relu(INPUT_CHANNELS, 32, 3, 2, 1),
            conv_relu(32, 32, 3, 1, 1),
            conv_relu(32, 32, 3, 1, 1),
        )
        self.layer1 = residual_stage(32, 64, 3)
        self.layer2 = residual_stage(64, 128, 4)
        self.layer3 = residual_stage(128, 128, 6)
        self.layer4 = residual_stage(128, 256, 7)
        self.layer5 = residual_stage(256, 256, 3)

    def encode(
        self, x: torch.Tensor, fuse: Mapping[str, Callable[[torch.Tensor], torch.Tensor]] | None = None
    ) -> list[torch.Tensor]:
        """Run the six stages; (B,4,H,W) -> list of the six stage outputs (B,C_s,H_s,W_s), in `STAGES` order.

        `fuse` maps a stage name to a function applied to that stage's output before the next stage (CUVO puts
        the context attention there); the listed output is the fused one.
        """
        features = []
        for name in STAGES:
            x = getattr(self, name)(x)
            if fuse is not None and name in fuse:
                x = fuse[name](x)
            features.append(x)
        return features
