"""`flop_counter()`: `torch.utils.flop_counter.FlopCounterMode` that also counts the fused oneDNN kernels our
CPU inference paths call (`cuvo.models.flow.convnext.linear_gelu`), which PyTorch's counter does not know.
Use it wherever FLOPs are reported, so that fused and unfused runs give the same count."""

from __future__ import annotations

import torch
from torch.utils.flop_counter import FlopCounterMode


def linear_pointwise_flops(input_shape, weight_shape, *args, out_shape=None, **kwargs) -> int:
    """oneDNN's fused linear: 2 FLOPs per multiply-add, as `addmm` counts (the bias and activation are free)."""
    rows = 1
    for size in input_shape[:-1]:
        rows *= size
    return 2 * rows * weight_shape[0] * weight_shape[1]


def flop_counter(**kwargs) -> FlopCounterMode:
    """A `FlopCounterMode(**kwargs)` (e.g. `display=False`) with the fused kernels registered."""
    custom = dict(kwargs.pop("custom_mapping", None) or {})
    if hasattr(torch.ops.mkldnn, "_linear_pointwise"):
        custom.setdefault(torch.ops.mkldnn._linear_pointwise, linear_pointwise_flops)  # keyed by the op packet
    return FlopCounterMode(custom_mapping=custom, **kwargs)
