"""The engine's convolution and linear kernels: oneDNN's fused CPU kernels (bias, residual sum and
activation applied as the output is written), Winograd F(4x4, 3x3) for wide 3x3 convolutions in float32,
and plain PyTorch ops everywhere else (other devices, or a build without oneDNN). Inference only.

Weights are prepared once per precision and memory layout (`cuvo.models.flow.accelerate.derived`: made
again whenever the parameter changes).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from cuvo.models.flow.accelerate.derived import derived_tensor
from cuvo.models.flow.accelerate.precision import Precision
from cuvo.models.flow.accelerate.winograd import conv3x3_winograd, transform_weight, winograd_applies

ACTIVATIONS = ("none", "relu")


def _has_onednn_fused_kernels() -> bool:
    try:
        return (torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_linear_pointwise")
                and hasattr(torch.ops.mkldnn, "_convolution_pointwise"))
    except (AttributeError, RuntimeError):
        return False


def _has_onednn_bf16() -> bool:
    try:
        return ONEDNN_FUSED_KERNELS and bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


ONEDNN_FUSED_KERNELS = _has_onednn_fused_kernels()
"""oneDNN's linear and convolution with the bias and an activation applied as the output is written (the
kernels PyTorch's inductor uses on CPU), available in this build."""
ONEDNN_BF16 = _has_onednn_bf16()
"""oneDNN runs those kernels in bfloat16 on this CPU."""


def onednn_applies(x: torch.Tensor) -> bool:
    """Whether the oneDNN fused kernels take `x`: a CPU tensor in float32, or bfloat16 where oneDNN has
    bfloat16 kernels for this CPU."""
    return (ONEDNN_FUSED_KERNELS and x.device.type == "cpu"
            and (x.dtype == torch.float32 or (x.dtype == torch.bfloat16 and ONEDNN_BF16)))


def conv_weight(conv: nn.Conv2d, precision: Precision, fold: nn.BatchNorm2d | None = None,
                pad_outputs: int = 0) -> tuple[torch.Tensor, torch.Tensor | None]:
    """`conv`'s weight (channels-last) and bias in `precision`, with the eval-mode BatchNorm `fold` folded in
    (`norm(conv(x))` as one convolution) and `pad_outputs` zero output channels appended; cached."""
    sources = [conv.weight] + ([] if conv.bias is None else [conv.bias])
    if fold is not None:
        sources += [fold.weight, fold.bias, fold.running_mean, fold.running_var]

    def build():
        weight, bias = conv.weight, conv.bias
        if fold is not None:
            scale = fold.weight * torch.rsqrt(fold.running_var + fold.eps)
            weight = weight * scale.view(-1, 1, 1, 1)
            bias = ((0 if bias is None else bias) - fold.running_mean) * scale + fold.bias
        if pad_outputs:
            weight = torch.cat([weight, weight.new_zeros(pad_outputs, *weight.shape[1:])])
            bias = None if bias is None else torch.cat([bias, bias.new_zeros(pad_outputs)])
        weight = precision.cast(weight).contiguous(memory_format=torch.channels_last)
        return weight, None if bias is None else precision.cast(bias)

    return derived_tensor(conv, f"conv/{precision.key}/bn{fold is not None}/pad{pad_outputs}", tuple(sources), build)


def convolution(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, conv: nn.Conv2d,
                precision: Precision, activation: str = "none", residual: torch.Tensor | None = None) -> torch.Tensor:
    """`conv`'s convolution (its stride, padding, dilation, groups) of x (B, in, H, W) with a prepared
    `weight` and `bias` (`conv_weight`), plus `residual` (B, out, H', W') when given, then `activation`
    ("none" or "relu") -> (B, out, H', W'), rounded as `precision` writes it. oneDNN's fused kernel on
    channels-last CPU input (Winograd for wide 3x3 convolutions in float32), `F.conv2d` elsewhere."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"convolution: activation must be one of {ACTIVATIONS}, got {activation!r}")
    if (onednn_applies(x) and x.is_contiguous(memory_format=torch.channels_last)
            and conv.padding_mode == "zeros" and not isinstance(conv.padding, str)):
        geometry = (list(conv.padding), list(conv.stride), list(conv.dilation), conv.groups)
        if residual is None and not precision.reduced and winograd_applies(x, weight, *geometry):
            transformed = derived_tensor(conv, "winograd_weight", (weight,), lambda: transform_weight(weight))
            return conv3x3_winograd(x, transformed, bias, activation)
        if residual is None:
            y = torch.ops.mkldnn._convolution_pointwise(x, weight, bias, *geometry, activation, [], "")
        else:
            y = torch.ops.mkldnn._convolution_pointwise.binary(
                x, residual, weight, bias, *geometry, "add", None, None if activation == "none" else activation,
                [], "")
        return precision.round_(y)
    y = F.conv2d(x, weight, bias, conv.stride, conv.padding, conv.dilation, conv.groups)
    if residual is not None:
        y.add_(residual)
    if activation == "relu":
        y.relu_()
    return precision.round_(y)


def conv(module: nn.Conv2d, x: torch.Tensor, precision: Precision, activation: str = "none",
         fold: nn.BatchNorm2d | None = None, residual: torch.Tensor | None = None) -> torch.Tensor:
    """`module(x)` (then `fold`, the eval-mode BatchNorm after it, `residual` and `activation`) in
    `precision`; x (B, in, H, W) already in `precision` (`Precision.cast`)."""
    weight, bias = conv_weight(module, precision, fold)
    return convolution(x, weight, bias, module, precision, activation, residual)


def linear_gelu(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, precision: Precision) -> torch.Tensor:
    """`GELU(x W^T + b)` (exact erf GELU), (..., in) -> (..., out): one fused oneDNN kernel on the CPU (no
    separate passes for the bias and the GELU over the wide activations)."""
    if onednn_applies(x) and (x.dtype == torch.float32 or ONEDNN_BF16):
        y = torch.ops.mkldnn._linear_pointwise(x, weight, bias, "gelu", [], "none")
    else:
        y = F.gelu(precision.round_(F.linear(x, weight, bias)))
    return precision.round_(y)


def cast_parameter(owner: nn.Module, name: str, tensor: torch.Tensor, precision: Precision) -> torch.Tensor:
    """`tensor` (a parameter of `owner`) in `precision`, cached under `name`."""
    return derived_tensor(owner, f"{name}/{precision.key}", (tensor,), lambda: precision.cast(tensor))
