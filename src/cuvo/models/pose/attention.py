"""CUVO's context attention (paper §III-A, Fig. 2, Eq. 2–3; docs/design.md §3.2).

    F_CA   = CA(F + ReLU(Conv(C)))
    F_PACA = F + PA(F_CA)

`F` is an encoder stage output (default: `layer1`, 64x28x40 at a 112x160 pose input), `C` SEA-RAFT's context
features (128 channels at 1/8 of the flow-network input, 56x80). `Conv` is a 3x3 convolution whose stride
brings C to the stage's size (2 for `layer1` at the paper's 448x640 flow input). With `adaptive=True` (as in
`PoseNet`) the stride is derived from the actual sizes on every call: the integer stride s with
ceil(H_C/s) = H_F and ceil(W_C/s) = W_F when there is one (1 for a 224x320 flow input: C 28x40 = layer1's
28x40), otherwise a stride-1 convolution resized bilinearly to the stage. CA and PA are FFA-Net's channel and
pixel attention (channel reduction 8):
- CA: global average pool -> 1x1 conv C->C/8 -> ReLU -> 1x1 conv C/8->C -> sigmoid, scales each channel;
- PA: 1x1 conv C->C/8 -> ReLU -> 1x1 conv C/8->1 -> sigmoid, scales each pixel.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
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


def fitting_stride(context_size: tuple[int, int], feature_size: tuple[int, int]) -> int | None:
    """The integer stride s >= 1 for which a 3x3, padding-1 convolution maps a `context_size` (H, W) grid onto
    `feature_size` (ceil(H_C/s) = H_F and ceil(W_C/s) = W_F), or None when no such stride exists."""
    (hc, wc), (hf, wf) = context_size, feature_size
    if hf < 1 or wf < 1 or hc < hf or wc < wf:
        return None
    for s in sorted({max(1, hc // hf), max(1, round(hc / hf)), max(1, -(-hc // hf))}):
        if -(-hc // s) == hf and -(-wc // s) == wf:
            return s
    return None


class ContextAttention(nn.Module):
    """Fuse context features C into an encoder stage F: `F + PA(CA(F + ReLU(Conv(C))))`.

    `stride` is the ratio between the context grid and the stage grid (2 for `layer1`: 56x80 -> 28x40). With
    `adaptive=False` a context that this stride does not bring to the stage's size is an error; with
    `adaptive=True` the stride is derived from the actual sizes (`fitting_stride`), and a context no integer
    stride fits (e.g. coarser than the stage) goes through the convolution at stride 1 and is then resized
    bilinearly to the stage. The convolution's weights are the same in every case.
    """

    def __init__(self, feature_channels: int, context_channels: int = 128, stride: int = 2, reduction: int = 8,
                 adaptive: bool = False):
        super().__init__()
        self.adaptive = bool(adaptive)
        self.context_conv = nn.Conv2d(context_channels, feature_channels, 3, stride=stride, padding=1, bias=True)
        self.channel_attention = ChannelAttention(feature_channels, reduction)
        self.pixel_attention = PixelAttention(feature_channels, reduction)

    def context_term(self, context: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """`ReLU(Conv(C))` at the stage size `size` (H_F, W_F) (see the class docstring for the stride)."""
        size = (int(size[0]), int(size[1]))
        nominal = self.context_conv.stride[0]
        if not self.adaptive:
            return torch.relu(self.context_conv(context))
        stride = fitting_stride(tuple(context.shape[-2:]), size)
        conv = self.context_conv
        if stride == nominal:
            return torch.relu(conv(context))
        out = F.conv2d(context, conv.weight, conv.bias, stride=stride or 1, padding=conv.padding)
        if stride is None:
            out = F.interpolate(out, size=size, mode="bilinear", align_corners=False)
        return torch.relu(out)

    def forward(self, feature: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """feature (B,C_F,h,w), context (B,C_C,H_c,W_c) with ceil(H_c/stride) = h (any H_c, W_c when
        `adaptive`) -> F_PACA (B,C_F,h,w)."""
        context_term = self.context_term(context, feature.shape[-2:])
        if context_term.shape[-2:] != feature.shape[-2:] or context.shape[0] != feature.shape[0]:
            raise UserError(
                f"context features {tuple(context.shape)} do not fit the encoder stage {tuple(feature.shape)}: "
                f"a stride-{self.context_conv.stride[0]} conv gives {tuple(context_term.shape[-2:])}"
            )
        f_ca = self.channel_attention(feature + context_term)   # Eq. 2
        return feature + self.pixel_attention(f_ca)             # Eq. 3
