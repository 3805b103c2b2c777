"""CUVO's CNN decoder: the right half of a U-Net over TartanVO's encoder, to pixel-wise pose (paper Fig. 3).

From the last encoder stage (`layer5`, 256x2x3 at a 112x160 input), each level upsamples bilinearly to the
next-shallower encoder stage's size, concatenates that stage's features (skip connection) and applies two
3x3 conv + ReLU. After the `firstconv` level (1/2 resolution) a final level upsamples to the pose-input
resolution, concatenates the pose input itself (flow and K^c: the pixel's motion and ray) and maps to 6
linear channels `[T_P (3), R_P (3)]` in the network encoding with one 3x3 conv.

Sizing (the paper gives only the total, 19.92 M for the pose network): `(288, 288, 128, 64, 32)` at the
`layer4, layer3, layer2, layer1, firstconv` resolutions, the widths that give the paper's total (19,923,545
for the full variant; 4.71 M decoder parameters, 0.79 GMAC at 112x160; see docs/pose_network.md).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from cuvo.models.pose.blocks import conv_relu


class UpBlock(nn.Module):
    """Upsample to the skip's size, concatenate the skip, two 3x3 conv + ReLU."""

    def __init__(self, in_channels: int, skip_channels: int, out_channels: int):
        super().__init__()
        self.conv1 = conv_relu(in_channels + skip_channels, out_channels)
        self.conv2 = conv_relu(out_channels, out_channels)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        """x (B,C_in,h,w), skip (B,C_skip,H,W) -> (B,C_out,H,W)."""
        x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        return self.conv2(self.conv1(torch.cat([x, skip], dim=1)))


class UNetDecoder(nn.Module):
    """Encoder stages + pose input -> pixel-wise pose (B,6,H,W).

    `encoder_channels`: channels of the six encoder stages (shallow to deep); `channels`: width of each decoder
    level, deep to shallow (one per skip, i.e. five); `input_channels`: channels of the pose input.
    """

    def __init__(self, encoder_channels: tuple[int, ...] = (32, 64, 128, 128, 256, 256),
                 channels: tuple[int, ...] = (288, 288, 128, 64, 32), input_channels: int = 4,
                 out_channels: int = 6):
        super().__init__()
        if len(channels) != len(encoder_channels) - 1:
            raise ValueError(f"need {len(encoder_channels) - 1} decoder widths, got {len(channels)}")
        skips = list(reversed(encoder_channels[:-1]))
        blocks, previous = [], encoder_channels[-1]
        for skip, width in zip(skips, channels):
            blocks.append(UpBlock(previous, skip, width))
            previous = width
        self.levels = nn.ModuleList(blocks)
        self.head = nn.Conv2d(previous + input_channels, out_channels, 3, padding=1, bias=True)

    def forward(self, features: list[torch.Tensor], pose_input: torch.Tensor) -> torch.Tensor:
        """features: the six encoder stage outputs (shallow to deep); pose_input (B,4,H,W) -> (B,6,H,W)."""
        x = features[-1]
        for level, skip in zip(self.levels, reversed(features[:-1])):
            x = level(x, skip)
        x = F.interpolate(x, size=pose_input.shape[-2:], mode="bilinear", align_corners=False)
        return self.head(torch.cat([x, pose_input], dim=1))
