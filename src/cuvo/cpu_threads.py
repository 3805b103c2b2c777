"""How many CPU threads PyTorch gets by default: the cores that are idle now, not every core.

PyTorch splits each operation's work evenly across its OpenMP threads and waits for the slowest. When another
process keeps one of the cores busy, the thread on that core gets a time slice only every few milliseconds, so
every parallel region waits for it: on a 2-core machine with one busy process, `cuvo run` on 51 KITTI frames
took 123 s with 2 threads against 12 s with 1 (docs/benchmarks/threads_busy_2cores.json has the current
figures). Letting the waiting threads sleep (`OMP_WAIT_POLICY=PASSIVE`) removes the spinning but not the
wait, and costs 40 % on an idle machine, so the fix is the thread count.

`idle_cores()` samples /proc/stat for a moment and returns how many of the cores this process may use were
idle; `default_threads()` rounds that down (at least 1). `--threads N` always wins. Where /proc/stat does not
exist, every usable core counts as idle (PyTorch's own default).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

SAMPLE_SECONDS = 0.2
"""How long `idle_cores` watches the CPU counters (long enough for a scheduler tick of every core)."""
IDLE_SHARE = 0.75
"""A core counts as free when at least this share of it was idle (a desktop's background tasks leave ~0.95)."""


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _cpu_times(stat: Path) -> dict[str, tuple[int, int]]:
    """{cpuN: (idle + iowait jiffies, total jiffies)} from /proc/stat."""
    out = {}
    for line in stat.read_text().splitlines():
        name, *fields = line.split()
        if name.startswith("cpu") and name != "cpu":
            values = [int(v) for v in fields[:8]]
            out[name] = (values[3] + values[4], sum(values))
    return out


def idle_cores(seconds: float = SAMPLE_SECONDS, stat: Path = Path("/proc/stat")) -> float:
    """How many of the usable cores were idle over the next `seconds` (each core counted as its idle share)."""
    try:
        before = _cpu_times(stat)
        time.sleep(seconds)
        after = _cpu_times(stat)
    except (OSError, ValueError, IndexError):
        return float(usable_cores())
    try:
        allowed = {f"cpu{i}" for i in os.sched_getaffinity(0)}
    except (AttributeError, OSError):
        allowed = set(after)
    idle = 0.0
    for name in allowed & set(before) & set(after):
        d_idle, d_total = after[name][0] - before[name][0], after[name][1] - before[name][1]
        idle += 1.0 if d_total <= 0 else d_idle / d_total
    return idle


def threads_for(idle: float, usable: int) -> int:
    """The thread count for `idle` idle cores out of `usable`: the cores at least `IDLE_SHARE` idle, at least 1."""
    whole = int(idle // 1 + (1 if idle % 1 >= IDLE_SHARE else 0))
    return max(1, min(usable, whole))


def default_threads() -> int:
    """The number of CPU threads for PyTorch now (see the module docstring)."""
    return threads_for(idle_cores(), usable_cores())
