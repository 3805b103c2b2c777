"""`cuvo.report.timing`: the one device-sync and timing helper; nothing else in the package or the benchmarks
synchronises a device or defines a sync helper of its own."""

from __future__ import annotations

import ast
import re
import time
from pathlib import Path

import pytest

from cuvo.report.timing import synchronize, time_calls, time_once

REPO = Path(__file__).resolve().parents[2]
TIMING = REPO / "src" / "cuvo" / "report" / "timing.py"
SYNC_NAME = re.compile(r"(^|_)sync(hroni[sz]e)?(_|$)", re.IGNORECASE)
"""A function named like a sync helper (`_sync`, `synchronize`, `cuda_sync`; not `_fsync_dir`)."""


def test_time_calls_runs_warmup_untimed_then_times_each_repeat():
    calls = []

    def fn():  # 20 ms of sleep on the third and later calls: only the timed ones
        calls.append(1)
        if len(calls) > 2:
            time.sleep(0.02)

    times = time_calls(fn, "cpu", warmup=2, repeats=3)
    assert len(calls) == 5 and len(times) == 3
    assert all(0.02 <= t < 1.0 for t in times)
    with pytest.raises(ValueError, match="warmup"):
        time_calls(fn, "cpu", warmup=-1)


def test_time_once_uses_the_given_clock():
    ticks = iter([10.0, 12.5])
    assert time_once(lambda: None, "cpu", clock=lambda: next(ticks)) == 2.5
    synchronize("cpu")  # a no-op on the CPU


def sources() -> list[Path]:
    return sorted((REPO / "src" / "cuvo").rglob("*.py")) + sorted((REPO / "benchmarks").rglob("*.py"))


def sync_sites(path: Path) -> list[str]:
    """`torch.cuda.synchronize` calls and functions named like a sync helper in one file."""
    sites = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Attribute) and node.attr == "synchronize":
            sites.append(f"{path.relative_to(REPO)}:{node.lineno}: .synchronize")
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and SYNC_NAME.search(node.name):
            sites.append(f"{path.relative_to(REPO)}:{node.lineno}: def {node.name}")
    return sites


def test_only_the_timing_module_synchronises_a_device():
    files = sources()
    assert TIMING in files and len(files) > 100
    assert len(sync_sites(TIMING)) >= 2  # the helper itself is found, so the check can see one
    others = [site for path in files if path != TIMING for site in sync_sites(path)]
    assert others == []
