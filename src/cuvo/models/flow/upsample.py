"""Convex upsampling from the 1/8 grid to full resolution (RAFT/SEA-RAFT).

Each full-resolution pixel of an 8x8 cell is a convex combination (softmax over 9 weights) of the 3x3
coarse neighbourhood of its cell. Flow is multiplied by 8 (1/8-grid pixels -> pixels); the MoL `info` is
upsampled with the same weights but not scaled.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class UpsampleWeightHead(nn.Sequential):
    """hidden (B, dim, h, w) -> (B, 576, h, w) mask logits (9 neighbours x 8 x 8 sub-pixels):
    conv3x3 -> ReLU -> conv1x1.

    Official names `upsample_weight.0/2`; the caller multiplies the output by 0.25 as the official code does.
    """

    def __init__(self, dim: int = 128):
        super().__init__(
            nn.Conv2d(dim, 2 * dim, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(2 * dim, 64 * 9, 1),
        )


def convex_upsample(flow_8x: torch.Tensor, info_8x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Upsample flow (B, 2, h, w) and info (B, C, h, w) with mask logits (B, 576, h, w).

    The mask channel index is `k * 64 + sy * 8 + sx` (k = 3x3 neighbour, (sy, sx) the sub-pixel).
    Returns flow (B, 2, 8h, 8w) in full-resolution pixels and info (B, C, 8h, 8w).

    Computed pixel-major — (B, pixel, neighbour, sub-pixel) — which is how a channels-last mask lies in
    memory: the softmax then reads it in place (an NCHW mask costs one copy). Either layout is accepted.
    """
    batch, _, height, width = flow_8x.shape
    pixels = height * width
    logits = mask.permute(0, 2, 3, 1).reshape(batch, pixels, 9, 64)
    weights = torch.softmax(logits, dim=2)  # (B, pixel, neighbour, sub-pixel)
    values = torch.cat([8 * flow_8x, info_8x], dim=1)
    channels = values.shape[1]
    neighbours = F.unfold(values, [3, 3], padding=1).view(batch, channels, 9, pixels)
    neighbours = neighbours.permute(0, 3, 1, 2).contiguous()  # (B, pixel, C, neighbour): small
    # sum over the 9 neighbours, accumulated in place (no (B, pixel, C, 9, 64) temporary)
    upsampled = neighbours[..., 0, None] * weights[:, :, None, 0]  # (B, pixel, C, sub-pixel)
    for k in range(1, 9):
        upsampled.addcmul_(neighbours[..., k, None], weights[:, :, None, k])
    upsampled = upsampled.view(batch, height, width, channels, 8, 8).permute(0, 3, 1, 4, 2, 5)
    upsampled = upsampled.reshape(batch, channels, 8 * height, 8 * width)
    return upsampled[:, :2], upsampled[:, 2:]
