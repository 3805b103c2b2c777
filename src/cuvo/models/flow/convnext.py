"""The ConvNeXt block that replaces RAFT's ConvGRU in SEA-RAFT's update block.

    y = final( x + gamma * pwconv2(GELU(pwconv1(LayerNorm(dwconv7x7(x))))) )     (exact, erf GELU)

`dwconv` is a depthwise 7x7 convolution, `pwconv1`/`pwconv2` are per-pixel linear layers (dim -> 4*output_dim
-> dim) applied channels-last, `gamma` a per-channel layer scale (initialised to 1e-6), and `final` a 1x1
convolution from dim to output_dim channels (the residual sum is taken before it).

In SEA-RAFT's update block one slice of the input channels, the context, is the same in every iteration.
`constant_channels` does the block's work on that slice once (its depthwise convolution, and its term of
`final`), and `forward_split` runs the block on the other channels with it (inference only).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from cuvo.models.flow.derived import derived_tensor
from cuvo.models.flow.fast_path import ONEDNN_FUSED_KERNELS, fused_inference


FUSED_LINEAR_GELU = ONEDNN_FUSED_KERNELS
"""oneDNN's linear with the bias and the exact (erf) GELU applied as the GEMM writes its output, available in
this build (`cuvo.models.flow.fast_path`)."""


def linear_gelu(x: torch.Tensor, linear: nn.Linear) -> torch.Tensor:
    """`GELU(linear(x))`, (..., in) -> (..., out). CPU float32 inference runs it as one fused oneDNN kernel
    (no separate passes for the bias and the GELU over the 4·dim-wide activations; same values up to float
    rounding, tested); with autograd, autocast or another device it is the two modules."""
    if fused_inference(x, linear.weight):
        return torch.ops.mkldnn._linear_pointwise(x, linear.weight, linear.bias, "gelu", [], "none")
    return F.gelu(linear(x))


@dataclass(frozen=True)
class ConstantChannels:
    """A `ConvNextBlock`'s work on input channels that stay the same across calls, done once
    (`ConvNextBlock.constant_channels`)."""

    start: int
    """Index of the first of these channels in the block's input."""
    dwconv: torch.Tensor
    """(B, n, H, W) channels-last: their depthwise-convolution output, bias included."""
    final: torch.Tensor
    """(B*H*W, output_dim): their term of `final`, plus the block's whole output bias (see `forward`)."""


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
        """(B, dim, H, W) -> (B, output_dim, H, W) (channels-last memory, like the input should be)."""
        # Everything runs in channels-last memory: the NHWC view LayerNorm and the linear layers need is then
        # free, and the residual sum adds two tensors of one layout (a mixed-layout add was 5x slower).
        x = x.contiguous(memory_format=torch.channels_last)
        x_nhwc = x.permute(0, 2, 3, 1)
        expanded = linear_gelu(self.norm(self.dwconv(x).permute(0, 2, 3, 1)), self.pwconv1)
        final_weight = self.final.weight.flatten(1)  # the 1x1 `final` conv: one GEMM on the NHWC sum
        if not fused_inference(x, final_weight):
            y = torch.addcmul(x_nhwc, self.gamma, self.pwconv2(expanded))
            return F.linear(y, final_weight, self.final.bias).permute(0, 3, 1, 2)
        # inference: `final` is linear and the residual sum is read by nothing else, so
        #   final(x + gamma*(e W2^T + b2)) = x Wf^T + e (Wf diag(gamma) W2)^T + (bf + Wf (gamma*b2)):
        # the dim-wide sum is never formed and the expanded activations e meet a (output_dim x 4*output_dim)
        # weight instead of a (dim x 4*output_dim) one (4480x512x128 instead of 4480x512x384 multiply-adds
        # per block in SEA-RAFT; equal up to float rounding, tested)
        batch, height, width, channels = x_nhwc.shape
        composed_weight, final_bias = self._composed()
        out = torch.ops.mkldnn._linear_pointwise(
            expanded.reshape(-1, expanded.shape[-1]), composed_weight, final_bias, "none", [], "none")
        out.addmm_(x_nhwc.reshape(-1, channels), final_weight.t())
        return out.view(batch, height, width, -1).permute(0, 3, 1, 2)

    def constant_channels(self, constant: torch.Tensor, start: int) -> ConstantChannels:
        """Precompute the block's work on input channels `start : start + n` that are `constant` (B, n, H, W)
        in every later `forward_split` call (inference: `fused_inference` must hold)."""
        channels = constant.shape[1]
        if not (fused_inference(constant, self.final.weight) and 0 <= start and start + channels <= self.dwconv.in_channels):
            raise ValueError(f"constant_channels: needs CPU float32 inference and channels {start}..{start + channels} "
                             f"within the block's {self.dwconv.in_channels}")
        constant = constant.contiguous(memory_format=torch.channels_last)
        final_weight = self.final.weight.flatten(1)
        final_bias = self._composed()[1]
        term = torch.addmm(final_bias, constant.permute(0, 2, 3, 1).reshape(-1, channels),
                           final_weight[:, start:start + channels].t())
        return ConstantChannels(start, self._depthwise(constant, start), term)

    def forward_split(self, before: torch.Tensor, constant: ConstantChannels, after: torch.Tensor) -> torch.Tensor:
        """`forward(cat([before, constant channels, after], dim=1))` (B, output_dim, H, W), channels-last, with
        the constant channels' work taken from `constant`; the concatenated input is never formed.

        The depthwise convolution runs per slice: besides skipping the constant one, oneDNN's kernel is about
        2x faster per channel on 128 channels than on SEA-RAFT's 384 (docs/searaft.md, Speed)."""
        split = before.shape[1]
        if split != constant.start or split + constant.dwconv.shape[1] + after.shape[1] != self.dwconv.in_channels:
            raise ValueError(f"forward_split: {split} + {constant.dwconv.shape[1]} + {after.shape[1]} channels do not "
                             f"match the block's {self.dwconv.in_channels} with the constant slice at {constant.start}")
        before = before.contiguous(memory_format=torch.channels_last)
        after = after.contiguous(memory_format=torch.channels_last)
        batch, _, height, width = before.shape
        start_after = split + constant.dwconv.shape[1]
        depthwise = torch.cat([self._depthwise(before, 0), constant.dwconv, self._depthwise(after, start_after)], dim=1)
        expanded = linear_gelu(self.norm(depthwise.permute(0, 2, 3, 1)), self.pwconv1)
        final_weight = self.final.weight.flatten(1)
        out = torch.addmm(constant.final, expanded.reshape(-1, expanded.shape[-1]), self._composed()[0].t())
        out.addmm_(before.permute(0, 2, 3, 1).reshape(-1, split), final_weight[:, :split].t())
        out.addmm_(after.permute(0, 2, 3, 1).reshape(-1, after.shape[1]), final_weight[:, start_after:].t())
        return out.view(batch, height, width, -1).permute(0, 3, 1, 2)

    def _depthwise(self, x: torch.Tensor, start: int) -> torch.Tensor:
        """`dwconv` on the input channels `start : start + x.shape[1]`, given as x (B, n, H, W)."""
        channels = x.shape[1]
        weight = self.dwconv.weight[start:start + channels]
        bias = None if self.dwconv.bias is None else self.dwconv.bias[start:start + channels]
        return F.conv2d(x, weight, bias, padding=self.dwconv.padding, groups=channels)

    def _composed(self) -> tuple[torch.Tensor, torch.Tensor]:
        """`final` composed with the layer-scaled pwconv2 (see `forward`): weight (output_dim, 4*output_dim)
        and the whole output bias (output_dim,), cached until a parameter changes."""
        final_weight = self.final.weight.flatten(1)
        sources = (self.final.weight, self.final.bias, self.pwconv2.weight, self.pwconv2.bias, self.gamma)
        return derived_tensor(self, "composed", sources, lambda: (
            final_weight @ (self.pwconv2.weight * self.gamma[:, None]),
            torch.addmv(self.final.bias, final_weight, self.gamma * self.pwconv2.bias)))
