"""The number format of the engine's matrix work: float32, or bfloat16 with float32 accumulation.

`Precision("bf16")` holds activations and weights of the matrix work (convolutions, linear layers) in
bfloat16; every kernel accumulates in float32 and rounds its output to bfloat16 once, as AMX, AVX-512-BF16
and CUDA tensor cores do. `Precision("bf16", emulate=True)` computes the same roundings on float32 tensors
(round every input, weight and output to the nearest bfloat16, accumulate in float32): on a CPU without
native bfloat16 kernels (where PyTorch's bfloat16 matmul runs ~100x slower than float32) this gives the
numbers of native bfloat16 up to the accumulation order, at float32 speed — what the accuracy tests run.

`resolve_precision("auto", device)` picks bf16 only where the hardware has native bfloat16 matrix units
(`native_bf16`). The default everywhere is `DEFAULT_PRECISION`, float32, so that a result is the same on
every CPU; bf16 and auto are opt-ins for speed.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import torch

PRECISIONS = ("fp32", "bf16", "auto")
"""Values of `--precision`."""
DEFAULT_PRECISION = "fp32"
"""The precision of the CLI, the API, the runner, the demo and the profiler unless asked otherwise: float32
gives the same numbers on CPUs with and without bf16 units."""

CPU_BF16_FLAGS = ("amx_bf16", "avx512_bf16")
"""/proc/cpuinfo flags of native bfloat16 matrix units on x86 CPUs (AMX tiles, AVX-512 BF16 dot products)."""


CPU_FLAGS_ENV = "CUVO_CPU_FLAGS"
"""Environment variable that replaces the CPU's flags (space-separated), to run the suite as another CPU kind
would: `CUVO_CPU_FLAGS="avx2 fma" make test`, `"avx512f avx512_bf16"`, `"amx_tile amx_bf16"`."""


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> frozenset[str]:
    """The first processor's feature flags: `CPU_FLAGS_ENV` when set, else /proc/cpuinfo's (empty where it does
    not exist)."""
    faked = os.environ.get(CPU_FLAGS_ENV)
    if faked is not None:
        return frozenset(faked.split())
    try:
        text = cpuinfo.read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith(("flags", "Features")):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def native_bf16(device: torch.device | str, flags: frozenset[str] | None = None) -> bool:
    """Whether `device` has native bfloat16 matrix units: a CUDA GPU that supports bf16 (compute
    capability 8.0+), or a CPU with one of `CPU_BF16_FLAGS`."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported(including_emulation=False)
    if device.type == "cpu":
        return bool(CPU_BF16_FLAGS and set(CPU_BF16_FLAGS) & (cpu_flags() if flags is None else flags))
    return False


def resolve_precision(precision: str, device: torch.device | str, flags: frozenset[str] | None = None) -> str:
    """"fp32" or "bf16" for `precision` in `PRECISIONS`: "auto" is "bf16" where `native_bf16(device)`."""
    from cuvo.errors import UserError

    if precision not in PRECISIONS:
        raise UserError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return "bf16" if native_bf16(device, flags) else "fp32"
    return precision


def describe_precision(requested: str, resolved: str, device: torch.device | str) -> str:
    """One line for the user: the precision used and, for "auto", why."""
    if requested != "auto":
        return f"precision: {resolved}"
    units = "native bf16 matrix units" if resolved == "bf16" else "no native bf16 matrix units"
    return f"precision: {resolved} (auto: {units} on {torch.device(device).type})"


@dataclass(frozen=True)
class Precision:
    """How the engine stores and rounds the operands of its matrix work."""

    name: str = "fp32"
    """"fp32" or "bf16"."""
    emulate: bool = False
    """bf16 only: hold the bfloat16 values in float32 tensors (see the module docstring)."""

    def __post_init__(self):
        if self.name not in ("fp32", "bf16"):
            raise ValueError(f"Precision: name must be 'fp32' or 'bf16', got {self.name!r}")

    @property
    def reduced(self) -> bool:
        """Whether the matrix work is rounded to bfloat16."""
        return self.name == "bf16"

    @property
    def dtype(self) -> torch.dtype:
        """The dtype the matrix work's tensors are held in."""
        return torch.bfloat16 if self.reduced and not self.emulate else torch.float32

    @property
    def key(self) -> str:
        """Name for caches of weights prepared for this precision."""
        return self.name + ("-emulated" if self.emulate else "")

    def cast(self, x: torch.Tensor) -> torch.Tensor:
        """An operand (activation or weight) in this precision: cast, or rounded when emulated."""
        if not self.reduced:
            return x.float()
        if self.emulate:
            return x.to(torch.bfloat16).float()
        return x.to(torch.bfloat16)

    def round_(self, y: torch.Tensor) -> torch.Tensor:
        """A kernel's output rounded as the native kernel writes it (in place; a no-op unless emulated)."""
        if self.reduced and self.emulate:
            y.copy_(y.to(torch.bfloat16))
        return y


FP32 = Precision("fp32")
