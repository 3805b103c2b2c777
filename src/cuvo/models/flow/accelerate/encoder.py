"""SEA-RAFT's ResNet encoders (`cuvo.models.flow.extractor`) for inference, on the modules' own parameters.

Each eval-mode BatchNorm is folded into the convolution before it (one pass over the activations instead
of two); the ReLU, and a residual block's shortcut sum, are applied as the convolution writes its output.
Every block's input is a ReLU's output (the stem and each block end in one): with an identity shortcut the
block's final ReLU then adds two non-negative tensors and changes nothing, so it is skipped, and the sum is
taken in place (no new 1/2-resolution buffer; page faults cost more than the add).
"""

from __future__ import annotations

import torch

from cuvo.models.flow.accelerate.kernels import conv
from cuvo.models.flow.accelerate.precision import Precision
from cuvo.models.flow.extractor import ResidualBlock, ResNetEncoder


def residual_block(block: ResidualBlock, x: torch.Tensor, precision: Precision) -> torch.Tensor:
    """`block(x)` for a non-negative x (B, in, H, W) -> (B, out, H/stride, W/stride)."""
    y = conv(block.conv1, x, precision, "relu", fold=block.bn1)
    y = conv(block.conv2, y, precision, "relu", fold=block.bn2)
    if block.downsample is not None:  # relu(bn3(conv(x)) + y): the sum and ReLU fused into the 1x1 conv
        return conv(block.downsample[0], x, precision, "relu", fold=block.bn3, residual=y)
    return precision.round_(y.add_(x))


def encode(encoder: ResNetEncoder, x: torch.Tensor, precision: Precision, stem: Precision | None = None,
           head: Precision | None = None) -> torch.Tensor:
    """`encoder(x)`: (B, input_dim, H, W) -> (B, output_dim, H/8, W/8) in `precision`, channels-last memory
    (what the correlation and the refinement read fastest). `stem` / `head`: another precision for the first
    convolution / the final one (default `precision`); each layer's input is cast to the layer's precision."""
    stem, head = stem or precision, head or precision
    x = stem.cast(x).contiguous(memory_format=torch.channels_last)
    x = conv(encoder.conv1, x, stem, "relu", fold=encoder.bn1)
    x = precision.cast(x)
    for layer in (encoder.layer1, encoder.layer2, encoder.layer3):
        for block in layer:
            x = residual_block(block, x, precision)
    return conv(encoder.final_conv, head.cast(x), head)
