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
        sources = (self.final.weight, self.final.bias, self.pwconv2.weight, self.pwconv2.bias, self.gamma)
        composed_weight, final_bias = derived_tensor(self, "composed", sources, lambda: (
            final_weight @ (self.pwconv2.weight * self.gamma[:, None]),  # (output_dim, 4*output_dim)
            torch.addmv(self.final.bias, final_weight, self.gamma * self.pwconv2.bias)))
        out = torch.ops.mkldnn._linear_pointwise(
            expanded.reshape(-1, expanded.shape[-1]), composed_weight, final_bias, "none", [], "none")
        out.addmm_(x_nhwc.reshape(-1, channels), final_weight.t())
        return out.view(batch, height, width, -1).permute(0, 3, 1, 2)
