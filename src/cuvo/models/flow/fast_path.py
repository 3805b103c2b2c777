"""When SEA-RAFT's CPU inference fast paths apply: the oneDNN fused kernels exist in this build and the call
is float32 inference on the CPU (no autograd, no autocast). Every fast path checks `fused_inference`; with
autograd, autocast, another dtype or device, or while the model is traced for export (`tracing`), the plain
modules run."""

from __future__ import annotations

import torch


def _has_onednn_fused_kernels() -> bool:
    try:
        return (torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_linear_pointwise")
                and hasattr(torch.ops.mkldnn, "_convolution_pointwise"))
    except (AttributeError, RuntimeError):
        return False


ONEDNN_FUSED_KERNELS = _has_onednn_fused_kernels()
"""oneDNN's linear and convolution with the bias and an activation applied as the output is written (the
kernels PyTorch's inductor uses on CPU), available in this build."""


def tracing() -> bool:
    """True while TorchScript tracing, torch.export or torch.compile records the model: exported graphs hold
    standard operators only (ONNX has no oneDNN fused kernels) and no tensors cached between calls."""
    return torch.jit.is_tracing() or torch.compiler.is_compiling()


def fused_inference(x: torch.Tensor, weight: torch.Tensor) -> bool:
    """Whether the oneDNN fused kernels apply: CPU float32 inference (no autograd, no autocast, no tracing)."""
    return (ONEDNN_FUSED_KERNELS and not torch.is_grad_enabled() and x.device.type == "cpu"
            and x.dtype == torch.float32 and weight.dtype == torch.float32 and not torch.is_autocast_enabled("cpu")
            and not tracing())
