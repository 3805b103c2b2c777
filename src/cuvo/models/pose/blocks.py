"""Building blocks of TartanVO's pose encoder (VOFlowRes), with the official parameter layout.

The official network has no normalisation layers: every 3x3 convolution carries a bias and is followed by a
ReLU, except the second convolution of a residual block, whose ReLU comes after the shortcut addition.
"""

from __future__ import annotations

import torch
from torch import nn


def conv_relu(in_channels: int, out_channels: int, kernel_size: int = 3, stride: int = 1, padding: int = 1,
              dilation: int = 1) -> nn.Sequential:
    """`Sequential(Conv2d(bias=True), ReLU)`; its weights are named `0.weight`, `0.bias` as in TartanVO."""
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel_size, stride=stride, padding=padding, dilation=dilation, bias=True),
        nn.ReLU(inplace=True),
    )


class ResidualBlock(nn.Module):
    """TartanVO's `BasicBlock`: `relu(conv2(relu(conv1(x))) + shortcut(x))`.

    `conv1` is a 3x3 convolution with `stride` (+ ReLU), `conv2` a 3x3 convolution with stride 1 and no ReLU
    of its own. The shortcut is a biased 1x1 convolution with `stride` (`downsample`) when the stride or the
    channel count changes, else the identity.
    """

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1):
        super().__init__()
        self.conv1 = conv_relu(in_channels, out_channels, 3, stride, 1)
        self.conv2 = nn.Conv2d(out_channels, out_channels, 3, stride=1, padding=1, bias=True)
        if stride != 1 or in_channels != out_channels:
            self.downsample = nn.Conv2d(in_channels, out_channels, 1, stride=stride, bias=True)
        else:
            self.downsample = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B,C_in,H,W) -> (B,C_out,ceil(H/stride),ceil(W/stride))."""
        out = self.conv2(self.conv1(x))
        shortcut = x if self.downsample is None else self.downsample(x)
        return torch.relu(out + shortcut)


def residual_stage(in_channels: int, out_channels: int, num_blocks: int, stride: int = 2) -> nn.Sequential:
    """`num_blocks` residual blocks; the first one changes stride and channels (TartanVO's `_make_layer`)."""
    blocks = [ResidualBlock(in_channels, out_channels, stride)]
    blocks += [ResidualBlock(out_channels, out_channels, 1) for _ in range(num_blocks - 1)]
    return nn.Sequential(*blocks)
