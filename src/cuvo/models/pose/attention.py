"""CUVO's context attention (paper §III-A, Fig. 2, Eq. 2–3; DESIGN §3.2).

    F_CA   = CA(F + ReLU(Conv(C)))
    F_PACA = F + PA(F_CA)

`F` is an encoder stage output (default: `layer1`, 64x28x40 at a 112x160 pose input), `C` SEA-RAFT's context
features (128 channels at 1/8 of the flow-network input, 56x80). `Conv` is a 3x3 convolution whose stride
brings C to the stage's size (2 for `layer1`). CA and PA are FFA-Net's channel and pixel attention (channel
reduction 8):
- CA: global average pool -> 1x1 conv C->C/8 -> ReLU -> 1x1 conv C/8->C -> sigmoid, scales each channel;
- PA: 1x1 conv C->C/8 -> ReLU -> 1x1 conv C/8->1 -> sigmoid, scales each pixel.
"""

from __future__ import annotations

import torch
from torch import nn

from cuvo.errors import UserError


class ChannelAttention(nn.Module):
    """FFA-Net channel attention: `x * sigmoid(W2 relu(W1 avgpool(x)))`, (B,C,H,W) -> (B,C,H,W)."""

    def __init__(self, channels: int, reduction: int = 8):
        super().__init__()
        hidden = max(1, channels // reduction)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.attention = nn.Sequential(
            nn.Conv2d(channels, hidden, 1, bias=True),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, channels, 1, bias=True),
            nn.Sigmoid(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B,C,H,W) -> (B,C,H,W), each channel scaled by its attention weight in (0, 1)."""
        return x * self.attention(self.pool(x))


class PixelAttention(nn.Module):
    """FFA-Net pixel attention: `x * sigmoid(W2 relu(W1 x))` with a 1-channel map, (B,C,H,W) -> (B,C,H,W)."""

    def __init__(self, channels: int, reduction: int = 8):
        super().__init__()
        hidden = max(1, channels // reduction)
        self.attention = nn.Sequential(
            nn.Conv2d(channels, hidden, 1, bias=True),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, 1, 1, bias=True),
            nn.Sigmoid(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B,C,H,W) -> (B,C,H,W), each pixel scaled by its attention weight in (0, 1)."""
        return x * self.attention(x)


class ContextAttention(nn.Module):
    """Fuse context features C into an encoder stage F: `F + PA(CA(F + ReLU(Conv(C))))`.

    `stride` is the ratio between the context grid and the stage grid (2 for `layer1`: 56x80 -> 28x40).
    """

    def __init__(self, feature_channels: int, context_channels: int = 128, stride: int = 2, reduction: int = 8):
        super().__init__()
        self.context_conv = nn.Conv2d(context_channels, feature_channels, 3, stride=stride, padding=1, bias=True)
        self.channel_attention = ChannelAttention(feature_channels, reduction)
        self.pixel_attention = PixelAttention(feature_channels, reduction)

    def forward(self, feature: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """feature (B,C_F,h,w), context (B,C_C,H_c,W_c) with ceil(H_c/stride) = h -> F_PACA (B,C_F,h,w)."""
        context_term = torch.relu(self.context_conv(context))
        if context_term.shape[-2:] != feature.shape[-2:] or context.shape[0] != feature.shape[0]:
            raise UserError(
                f"context features {tuple(context.shape)} do not fit the encoder stage {tuple(feature.shape)}: "
                f"a stride-{self.context_conv.stride[0]} conv gives {tuple(context_term.shape[-2:])}"
            )
        f_ca = self.channel_attention(feature + context_term)   # Eq. 2
        return feature + self.pixel_attention(f_ca)             # Eq. 3
