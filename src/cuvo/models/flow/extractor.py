"""The ResNet feature and context encoders of SEA-RAFT (official `ResNetFPN`, output at 1/8 resolution).

    stem:   conv 7x7 stride 2 -> BatchNorm -> ReLU                      (1/2, initial_dim channels)
    layer1: residual blocks, stride 1                                    (1/2, block_dims[0])
    layer2: residual blocks, the first with stride 2                     (1/4, block_dims[1])
    layer3: residual blocks, the first with stride 2                     (1/8, block_dims[2])
    final_conv: 1x1 conv to the output channels                          (1/8, output_dim)

The same module is the feature encoder `fnet` (3 input channels: one image) and the context encoder `cnet`
(6 input channels: both images stacked). Every convolution has a bias, as in the official code.
"""

from __future__ import annotations

import torch
from torch import nn


class ResidualBlock(nn.Module):
    """Two 3x3 conv + BatchNorm + ReLU layers with an identity or 1x1-conv + BatchNorm shortcut:
    `relu(shortcut(x) + relu(bn2(conv2(relu(bn1(conv1(x)))))))`.

    When the shortcut is projected, its BatchNorm is registered twice, as `bn3` and as `downsample.1`
    (the same module, as in the official `BasicBlock`), so the state dict holds both alias names.
    """

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, out_channels, 3, stride=stride, padding=1)
        self.conv2 = nn.Conv2d(out_channels, out_channels, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(out_channels)
        self.bn2 = nn.BatchNorm2d(out_channels)
        self.relu = nn.ReLU(inplace=True)
        if stride == 1 and in_channels == out_channels:
            self.downsample = None
        else:
            self.bn3 = nn.BatchNorm2d(out_channels)
            self.downsample = nn.Sequential(nn.Conv2d(in_channels, out_channels, 1, stride=stride), self.bn3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in, H, W) -> (B, out, H/stride, W/stride)."""
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.relu(self.bn2(self.conv2(y)))
        if self.downsample is not None:
            x = self.downsample(x)
        return self.relu(x + y)


class ResNetEncoder(nn.Module):
    """Image(s) -> features at 1/8 resolution.

    Args:
        input_dim: 3 for the feature encoder, 6 for the context encoder.
        output_dim: channels of the output (256 for SEA-RAFT S and M).
        blocks_per_stage: residual blocks in layer1..layer3 ((2,2,2) for S, (3,4,6) for M).
        initial_dim, block_dims: stem and stage channels.
    """

    def __init__(
        self,
        input_dim: int,
        output_dim: int,
        blocks_per_stage: tuple[int, int, int] = (2, 2, 2),
        initial_dim: int = 64,
        block_dims: tuple[int, int, int] = (64, 128, 256),
    ):
        super().__init__()
        self.input_dim = input_dim
        self.conv1 = nn.Conv2d(input_dim, initial_dim, kernel_size=7, stride=2, padding=3)
        self.bn1 = nn.BatchNorm2d(initial_dim)
        self.relu = nn.ReLU(inplace=True)
        in_channels = initial_dim
        stages = []
        for stage, (channels, blocks) in enumerate(zip(block_dims, blocks_per_stage)):
            stride = 1 if stage == 0 else 2
            layer = []
            for index in range(blocks):
                layer.append(ResidualBlock(in_channels, channels, stride=stride if index == 0 else 1))
                in_channels = channels
            stages.append(nn.Sequential(*layer))
        self.layer1, self.layer2, self.layer3 = stages
        self.final_conv = nn.Conv2d(block_dims[2], output_dim, 1)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """The official initialisation: Kaiming-normal (fan_out, ReLU) convolution weights, BatchNorm 1/0."""
        for module in self.modules():
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(module, nn.BatchNorm2d):
                nn.init.ones_(module.weight)
                nn.init.zeros_(module.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, input_dim, H, W) with H, W multiples of 8 -> (B, output_dim, H/8, W/8)."""
        x = self.relu(self.bn1(self.conv1(x)))
        x = self.layer1(x)
        x = self.layer2(x)
        x = self.layer3(x)
        return self.final_conv(x)
