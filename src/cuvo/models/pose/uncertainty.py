"""The two learnable convolutions from SEA-RAFT's pooled uncertainty U to U^T and U^R (paper §III-A).

`U` (B,1,H,W) at the pose-input resolution -> `U^T` (B,3,H,W) and `U^R` (B,3,H,W): per-dimension uncertainty
of translation and rotation, aligned with `T_P` and `R_P`. Each is one KxK convolution (default 3x3) with
replicate padding, so a constant U gives a constant map (no border artefacts when stage 1 feeds a constant).

Initialisation `"identity"` (default) sets each output channel to a copy of U (centre tap 1, others and bias
0): at the start of stage 2 the selection then picks SEA-RAFT's lowest-uncertainty pixels, and the maps adapt
from there. `"default"` keeps PyTorch's random init.
"""

from __future__ import annotations

import torch
from torch import nn


class UncertaintyMaps(nn.Module):
    """U (B,1,H,W) -> (U^T, U^R), each (B,3,H,W)."""

    def __init__(self, kernel_size: int = 3, init: str = "identity", channels: int = 3):
        super().__init__()
        if kernel_size % 2 != 1:
            raise ValueError(f"uncertainty conv kernel size must be odd, got {kernel_size}")
        if init not in ("identity", "default"):
            raise ValueError(f"uncertainty conv init must be 'identity' or 'default', got {init!r}")
        pad = kernel_size // 2
        self.conv_T = nn.Conv2d(1, channels, kernel_size, padding=pad, padding_mode="replicate", bias=True)
        self.conv_R = nn.Conv2d(1, channels, kernel_size, padding=pad, padding_mode="replicate", bias=True)
        if init == "identity":
            with torch.no_grad():
                for conv in (self.conv_T, self.conv_R):
                    conv.weight.zero_()
                    conv.weight[:, 0, pad, pad] = 1.0
                    conv.bias.zero_()

    def forward(self, uncertainty: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,1,H,W) -> (U^T (B,3,H,W), U^R (B,3,H,W))."""
        return self.conv_T(uncertainty), self.conv_R(uncertainty)
