"""The machine's measured matrix-multiply peak, the yardstick of every "fraction of peak" figure.

    from cuvo.report.peak import measure_matmul_peak_gflops
    peak = measure_matmul_peak_gflops()              # GFLOP/s, float32, current thread count

It times several large square matmuls (2*n^3 FLOPs each) and returns the best rate: the highest throughput
the BLAS reaches on the machine it runs on, which a network of convolutions and matmuls cannot exceed.
"""

from __future__ import annotations

import time

import torch

from cuvo.report.timing import synchronize


def measure_matmul_peak_gflops(
    dtype: torch.dtype = torch.float32,
    threads: int | None = None,
    sizes: tuple[int, ...] = (1024, 2048, 3072),
    repeats: int = 5,
    device: str | torch.device = "cpu",
    min_seconds: float = 0.05,
    clock=time.perf_counter,
) -> float:
    """Best GFLOP/s of square matmuls of the given sizes on `device`.

    Args:
        dtype: element type (float32 by default; bfloat16/float16 measure the low-precision peak).
        threads: intra-op threads for the measurement (CPU; restored afterwards); default the current setting.
        sizes: matrix sides tried; repeats: timed runs per size (each runs the matmul until `min_seconds`).
        clock: `time.perf_counter` (wall time, default) or `time.process_time` (CPU time of this process:
            with one thread on a shared machine it leaves out the time other processes hold the core).
    """
    device = torch.device(device)
    previous_threads = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(int(threads))
    try:
        best = 0.0
        for n in sizes:
            a = torch.randn(n, n, device=device).to(dtype)
            b = torch.randn(n, n, device=device).to(dtype)
            out = torch.empty(n, n, device=device, dtype=dtype)
            torch.matmul(a, b, out=out)  # warm-up
            synchronize(device)
            for _ in range(repeats):
                calls, start = 0, clock()
                while True:
                    torch.matmul(a, b, out=out)
                    calls += 1
                    synchronize(device)
                    elapsed = clock() - start
                    if elapsed >= min_seconds:
                        break
                best = max(best, 2.0 * n**3 * calls / elapsed / 1e9)
        return best
    finally:
        torch.set_num_threads(previous_threads)


if __name__ == "__main__":  # python -m cuvo.report.peak
    print(f"matmul peak float32: {measure_matmul_peak_gflops():.1f} GFLOP/s ({torch.get_num_threads()} threads)")
