"""SEA-RAFT's recurrent refinement: motion encoder, ConvNeXt update block and the flow/MoL head.

One iteration (see `SEARAFT.forward`):

    corr    = pyramid.lookup(coords0 + flow)                      (B, 324, h, w)
    motion  = MotionEncoder(flow, corr)                            (B, 128, h, w)  (126 features + flow)
    hidden  = UpdateBlock(hidden, context, motion)                 (B, 128, h, w)
    delta, info = FlowHead(hidden)                                 (B, 2, h, w), (B, 4, h, w)
    flow    = flow + delta
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from cuvo.models.flow.convnext import ConvNextBlock


class MotionEncoder(nn.Module):
    """Encodes the correlation windows and the current flow (official `BasicMotionEncoder`).

    corr (B, corr_channels, h, w), flow (B, 2, h, w) -> (B, dim, h, w): `dim - 2` features, then the flow.
    """

    def __init__(self, corr_channels: int = 324, dim: int = 128):
        super().__init__()
        self.convc1 = nn.Conv2d(corr_channels, 2 * dim, 1)
        self.convc2 = nn.Conv2d(2 * dim, dim + dim // 2, 3, padding=1)
        self.convf1 = nn.Conv2d(2, dim, 7, padding=3)
        self.convf2 = nn.Conv2d(dim, dim // 2, 3, padding=1)
        self.conv = nn.Conv2d(2 * dim, dim - 2, 3, padding=1)

    def forward(self, flow: torch.Tensor, corr: torch.Tensor) -> torch.Tensor:
        """flow (B, 2, h, w), corr (B, corr_channels, h, w) -> (B, dim, h, w)."""
        corr_features = F.relu(self.convc2(F.relu(self.convc1(corr))))
        flow_features = F.relu(self.convf2(F.relu(self.convf1(flow))))
        motion = F.relu(self.conv(torch.cat([corr_features, flow_features], dim=1)))
        return torch.cat([motion, flow], dim=1)


class UpdateBlock(nn.Module):
    """The recurrent cell: motion features + context refine the hidden state through ConvNeXt blocks
    (official `BasicUpdateBlock`). Each block sees `cat(hidden, context, motion)` (dim * 3 channels)."""

    def __init__(self, corr_channels: int = 324, dim: int = 128, num_blocks: int = 2):
        super().__init__()
        self.encoder = MotionEncoder(corr_channels, dim)
        self.refine = nn.ModuleList(ConvNextBlock(3 * dim, dim) for _ in range(num_blocks))

    def forward(self, hidden: torch.Tensor, context: torch.Tensor, corr: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
        """hidden, context (B, dim, h, w), corr (B, corr_channels, h, w), flow (B, 2, h, w) -> new hidden."""
        inputs = torch.cat([context, self.encoder(flow, corr)], dim=1)
        for block in self.refine:
            hidden = block(torch.cat([hidden, inputs], dim=1))
        return hidden


class FlowHead(nn.Sequential):
    """hidden (B, dim, h, w) -> (B, 6, h, w): flow (update) 2 channels, MoL weight logits 2, raw log-scales 2.

    conv3x3 -> ReLU -> conv3x3, a `Sequential` so the parameter names are the official `flow_head.0/2`.
    """

    def __init__(self, dim: int = 128):
        super().__init__(
            nn.Conv2d(dim, 2 * dim, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(2 * dim, 6, 3, padding=1),
        )
