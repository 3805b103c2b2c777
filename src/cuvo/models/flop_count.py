"""`flop_counter()`: `torch.utils.flop_counter.FlopCounterMode` that also counts the fused oneDNN kernels our
CPU inference engine calls (`cuvo.models.flow.accelerate.kernels`: `linear_gelu`, `convolution` with
or without a residual sum) and `Tensor.addmm_`, which PyTorch's counter does not know. Use it wherever FLOPs
are reported. (The inference
engine executes fewer FLOPs than the official formulation where layers are composed; count on the `meta`
device, where they do not apply, for the model's FLOPs.)"""

from __future__ import annotations

import torch
from torch.utils.flop_counter import FlopCounterMode, conv_flop_count


def linear_pointwise_flops(input_shape, weight_shape, *args, out_shape=None, **kwargs) -> int:
    """oneDNN's fused linear: 2 FLOPs per multiply-add, as `addmm` counts (the bias and activation are free)."""
    rows = 1
    for size in input_shape[:-1]:
        rows *= size
    return 2 * rows * weight_shape[0] * weight_shape[1]


def convolution_pointwise_flops(input_shape, second, third, *args, out_shape=None, **kwargs) -> int:
    """oneDNN's fused convolution: counted as `aten.convolution` counts (the bias, the residual sum and the
    activation are free). The counter keys both overloads by one op packet: `.default` is (X, W, B, ...),
    `.binary` (X, other, W, B, ...); only in `.binary` is the third argument a 4-D weight."""
    weight_shape = third if isinstance(third, (tuple, list, torch.Size)) and len(third) == 4 else second
    return conv_flop_count(list(input_shape), list(weight_shape), list(out_shape), transposed=False)


def addmm_inplace_flops(self_shape, a_shape, b_shape, *args, out_shape=None, **kwargs) -> int:
    """`Tensor.addmm_`: as `addmm` (PyTorch's table lists only the out-of-place op)."""
    rows, inner = a_shape
    return 2 * rows * inner * b_shape[1]


def flop_counter(**kwargs) -> FlopCounterMode:
    """A `FlopCounterMode(**kwargs)` (e.g. `display=False`) with the fused kernels and `addmm_` registered."""
    custom = dict(kwargs.pop("custom_mapping", None) or {})
    custom.setdefault(torch.ops.aten.addmm_, addmm_inplace_flops)
    if hasattr(torch.ops.mkldnn, "_linear_pointwise"):
        custom.setdefault(torch.ops.mkldnn._linear_pointwise, linear_pointwise_flops)  # keyed by the op packet
    if hasattr(torch.ops.mkldnn, "_convolution_pointwise"):
        custom.setdefault(torch.ops.mkldnn._convolution_pointwise, convolution_pointwise_flops)
    return FlopCounterMode(custom_mapping=custom, **kwargs)
