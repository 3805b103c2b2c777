"""SEA-RAFT's inference engine: every fast path of SEA-RAFT inference, in one place, applied explicitly.

    from cuvo.models.flow.accelerate import accelerate
    engine = accelerate(model, precision="bf16")       # fp32 | bf16 | auto; the plain model when switched off
    out = engine(image1, image2)

The plain modules (`cuvo.models.flow.searaft`, `extractor`, `update`, `convnext`, `upsample`, `corr`) are
the official architecture and know nothing of this package. Here: BatchNorm folding and oneDNN's fused
convolutions with the activation and residual sum applied as they write (`kernels`, `encoder`), Winograd
F(4x4, 3x3) (`winograd`), the flow head's GEMM convolution (`gemm_conv`), the fused ConvNeXt with the
context's share computed once per pair (`refinement`), GEMM sampling grids (`corr`), and bfloat16 matrix work
with float32 where sub-pixel information lives (`precision`, `engine`). One switch turns all of it off:
`CUVO_ACCELERATE=0` (or `accelerate(..., enabled=False)`).
"""

from cuvo.models.flow.accelerate.engine import (FP32_STAGES, STAGES, SWITCH, AcceleratedSEARAFT, accelerate,
                                                acceleration_enabled)
from cuvo.models.flow.accelerate.precision import (DEFAULT_PRECISION, PRECISIONS, Precision, describe_precision,
                                                   native_bf16, resolve_precision)

__all__ = ["AcceleratedSEARAFT", "DEFAULT_PRECISION", "FP32_STAGES", "PRECISIONS", "Precision", "STAGES", "SWITCH", "accelerate",
           "acceleration_enabled", "describe_precision", "native_bf16", "resolve_precision"]
