"""Timing of device work: the one place that waits for a device and times calls (the profiler, the matmul
peak of `cuvo.report.peak` and the benchmarks use it).

    seconds = time_once(fn, device)                              # one call, the device's queued work included
    seconds_each = time_calls(fn, device, warmup=2, repeats=10)  # `repeats` timed calls after `warmup` others

CUDA runs kernels asynchronously, so a call is timed from a synchronised device to a synchronised device;
on the CPU `synchronize` does nothing.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch


def synchronize(device: str | torch.device) -> None:
    """Wait until every kernel queued on `device` ("cpu", "cuda", "cuda:1", a torch.device) has finished."""
    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def time_once(fn: Callable[[], object], device: str | torch.device = "cpu",
              clock: Callable[[], float] = time.perf_counter) -> float:
    """Seconds of one call of `fn()` on `device`, by `clock` (wall time by default; `time.process_time` for
    this process's CPU time)."""
    synchronize(device)
    start = clock()
    fn()
    synchronize(device)
    return clock() - start


def time_calls(fn: Callable[[], object], device: str | torch.device = "cpu", warmup: int = 0, repeats: int = 1,
               clock: Callable[[], float] = time.perf_counter) -> list[float]:
    """Seconds of each of `repeats` (at least 1) calls of `fn()` after `warmup` untimed calls (see `time_once`)."""
    if warmup < 0:
        raise ValueError(f"time_calls: warmup must be >= 0, got {warmup}")
    for _ in range(warmup):
        fn()
    return [time_once(fn, device, clock) for _ in range(max(1, int(repeats)))]
