"""A 3x3 convolution with few output channels as one GEMM and nine shifted sums (CPU inference).

oneDNN runs `conv3x3(256 -> 6)` — SEA-RAFT's flow head output, five times per pair — at about a fifth of the
machine's matmul rate: with so few output channels its kernels cannot fill the vector registers. Written as

    y[p, (ky, kx, o)] = sum_c x[p, c] * weight[o, c, ky, kx]          one (pixels x C) @ (C x 9*O) GEMM
    out[o, i, j]      = bias[o] + sum_{ky, kx} y[(i + ky - 1, j + kx - 1), (ky, kx, o)]   (inside the image)

the multiply-adds run as a GEMM with 9*O columns and the rest is nine small additions (about 2x faster at
448x640; equal to `F.conv2d` up to float rounding, tested).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def conv3x3_by_gemm(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None) -> torch.Tensor:
    """`F.conv2d(x, weight, bias, padding=1)` for a 3x3, stride-1, ungrouped convolution.

    Args:
        x: (B, C, H, W), best in channels-last memory (its NHWC view is then read without a copy).
        weight: (O, C, 3, 3).
        bias: (O,) or None.

    Returns:
        (B, O, H, W) in channels-last memory.
    """
    batch, channels, height, width = x.shape
    out_channels = weight.shape[0]
    if weight.shape != (out_channels, channels, 3, 3):
        raise ValueError(f"conv3x3_by_gemm: weight {tuple(weight.shape)} is not (O, {channels}, 3, 3)")
    taps = weight.permute(2, 3, 0, 1).reshape(9 * out_channels, channels)  # rows ordered (ky, kx, o)
    y = F.linear(x.permute(0, 2, 3, 1), taps).view(batch, height, width, 3, 3, out_channels)
    if bias is None:
        out = x.new_zeros(batch, height, width, out_channels)
    else:
        out = bias.expand(batch, height, width, out_channels).clone()
    for ky in range(3):
        dy = ky - 1
        rows = slice(max(0, -dy), height - max(0, dy))
        rows_in = slice(rows.start + dy, rows.stop + dy)
        for kx in range(3):
            dx = kx - 1
            cols = slice(max(0, -dx), width - max(0, dx))
            cols_in = slice(cols.start + dx, cols.stop + dx)
            out[:, rows, cols] += y[:, rows_in, cols_in, ky, kx]
    return out.permute(0, 3, 1, 2)
