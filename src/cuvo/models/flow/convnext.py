"""The ConvNeXt block that replaces RAFT's ConvGRU in SEA-RAFT's update block.

    y = final( x + gamma * pwconv2(GELU(pwconv1(LayerNorm(dwconv7x7(x))))) )     (exact, erf GELU)

`dwconv` is a depthwise 7x7 convolution, `pwconv1`/`pwconv2` are per-pixel linear layers (dim -> 4*output_dim
-> dim) applied channels-last, `gamma` a per-channel layer scale (initialised to 1e-6), and `final` a 1x1
convolution from dim to output_dim channels (the residual sum is taken before it).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class ConvNextBlock(nn.Module):
    """(B, dim, H, W) -> (B, output_dim, H, W)."""

    def __init__(self, dim: int, output_dim: int, layer_scale_init: float = 1e-6):
        super().__init__()
        self.dwconv = nn.Conv2d(dim, dim, kernel_size=7, padding=3, groups=dim)
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.pwconv1 = nn.Linear(dim, 4 * output_dim)
        self.pwconv2 = nn.Linear(4 * output_dim, dim)
        self.gamma = nn.Parameter(torch.full((dim,), float(layer_scale_init)))
        self.final = nn.Conv2d(dim, output_dim, kernel_size=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, dim, H, W) -> (B, output_dim, H, W)."""
        y = self.dwconv(x).permute(0, 2, 3, 1)  # (B, H, W, dim): LayerNorm and the linear layers act on the last dim
        y = self.pwconv2(F.gelu(self.pwconv1(self.norm(y))))
        y = self.gamma * y
        return self.final(x + y.permute(0, 3, 1, 2))
