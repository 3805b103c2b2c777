"""`Conv2d`: `nn.Conv2d` with an optional fused ReLU, run by oneDNN's fused kernel in CPU float32 inference.

The refinement's convolutions (motion encoder, flow and upsampling heads, `init_conv`) read channels-last
activations. Through `F.conv2d` each call then copies its NCHW weight to channels-last and the ReLU after it
is another pass over the output. In inference this class keeps a channels-last copy of the weight
(`cuvo.models.flow.derived`: made again whenever the parameter changes) and calls
`mkldnn._convolution_pointwise` with the ReLU applied as the output is written — about 1 ms per call at
448x640 (docs/searaft.md, Speed). Same parameters and names as `nn.Conv2d`; with autograd, autocast, another
dtype or device, or NCHW input it is `nn.Conv2d` followed by `F.relu`. Equal up to float rounding (tested).
`convolution` is the call itself, also used by the encoders with their BatchNorm-folded weights.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from cuvo.models.flow.derived import derived_tensor
from cuvo.models.flow.fast_path import fused_inference
from cuvo.models.flow.winograd import conv3x3_winograd, transform_weight, winograd_applies

ACTIVATIONS = ("none", "relu")


def fast_path_applies(x: torch.Tensor, conv: nn.Conv2d) -> bool:
    """Whether `convolution(x, ..., conv)` runs oneDNN's fused kernel: CPU float32 inference on channels-last
    input, zero padding given as numbers."""
    return (fused_inference(x, conv.weight) and x.is_contiguous(memory_format=torch.channels_last)
            and conv.padding_mode == "zeros" and not isinstance(conv.padding, str))


def convolution(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, conv: nn.Conv2d,
                activation: str = "none", residual: torch.Tensor | None = None) -> torch.Tensor:
    """`conv`'s convolution (its stride, padding, dilation, groups) of x (B, in, H, W) with `weight` and `bias`
    — the module's own or a folded pair — plus `residual` (B, out, H', W') when given, then `activation`
    ("none" or "relu") -> (B, out, H', W'). oneDNN's fused kernel where `fast_path_applies(x, conv)` (pass
    `weight` in channels-last memory there): the sum and the ReLU are applied as the output is written."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"convolution: activation must be one of {ACTIVATIONS}, got {activation!r}")
    if fast_path_applies(x, conv):
        geometry = (list(conv.padding), list(conv.stride), list(conv.dilation), conv.groups)
        if residual is None and winograd_applies(x, weight, *geometry):
            transformed = derived_tensor(conv, "winograd_weight", (weight,), lambda: transform_weight(weight))
            return conv3x3_winograd(x, transformed, bias, activation)
        if residual is None:
            return torch.ops.mkldnn._convolution_pointwise(x, weight, bias, *geometry, activation, [], "")
        return torch.ops.mkldnn._convolution_pointwise.binary(
            x, residual, weight, bias, *geometry, "add", None, None if activation == "none" else activation, [], "")
    y = conv._conv_forward(x, weight, bias)
    if residual is not None:
        y = y + residual
    return F.relu(y, inplace=not torch.is_grad_enabled()) if activation == "relu" else y


class Conv2d(nn.Conv2d):
    """`nn.Conv2d`; `forward(x, activation="relu")` gives `relu(conv(x))`."""

    def forward(self, x: torch.Tensor, activation: str = "none") -> torch.Tensor:
        """(B, in, H, W) -> (B, out, H', W'); `activation` "none" or "relu"."""
        weight = self._channels_last_weight() if fast_path_applies(x, self) else self.weight
        return convolution(x, weight, self.bias, self, activation)

    def _channels_last_weight(self) -> torch.Tensor:
        return derived_tensor(self, "channels_last_weight", (self.weight,),
                              lambda: self.weight.detach().contiguous(memory_format=torch.channels_last))
