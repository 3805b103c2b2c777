"""Keep freed tensor memory in the process, so CPU inference stops paying page faults for fresh tensors.

PyTorch's CPU tensors come from `malloc`. glibc serves large blocks (above its mmap threshold, at most 32 MB
by default) with a fresh `mmap` and returns them with `munmap` on free, and trims the heap top back to the
OS; the next tensor of that size then touches new pages, each a page fault plus zeroing, which for
SEA-RAFT's large activations can cost more than their arithmetic (measured in docs/searaft.md, Speed).
`keep_freed_memory()` raises both thresholds so that freed blocks are reused.

It is process-wide: the `cuvo` command calls it once at start-up (for every subcommand: inference, training,
and the synthetic renderer, whose many frame-sized temporaries fault the same way); library users opt in by
calling it. The cost is that the process's resident memory stays at its peak instead of shrinking after it.
The thresholds are set above every block the package allocates, not tuned to one workload: 1 GiB keeps even a
300 MB block (a correlation volume above 448x640) in the heap, where 256 MiB would `mmap` it afresh each time.
Same effect from outside: `MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=2147483648`, or a
caching allocator such as jemalloc or tcmalloc through `LD_PRELOAD`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
"""glibc's `mallopt` parameter numbers (malloc.h)."""

MMAP_THRESHOLD_BYTES = 1 << 30
"""Blocks below 1 GiB come from the heap (SEA-RAFT's largest, the 448x640 correlation volume, is 80 MB)."""
TRIM_THRESHOLD_BYTES = 1 << 31
"""Free heap space up to 2 GiB is kept for reuse (twice the largest heap block, so freeing one never trims)."""

_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Tell glibc's malloc to keep freed blocks for reuse. Returns True when applied (Linux with glibc;
    idempotent), False elsewhere, where it does nothing (other allocators keep their own caches)."""
    global _applied
    if _applied is not None:
        return _applied
    _applied = False
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and others: no mallopt
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _applied = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    return _applied
