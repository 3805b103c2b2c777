"""`benchmarks/bench_searaft.py --breakdown`: the parts are timed inside the same pairwise calls, so they add
up to the call they come from and their FLOPs to the pair's."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]


def test_breakdown_parts_add_up_to_their_pair(tmp_path):
    out = tmp_path / "bench.json"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    completed = subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "bench_searaft.py"), "--quick",
                                "--breakdown", "--threads", "1", "--seq-frames", "0", "--outputs", "final",
                                "--json", str(out)], cwd=REPO_ROOT, env=env, capture_output=True, text=True,
                               timeout=600)
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]
    result = json.loads(out.read_text())
    parts = result["breakdown"]
    assert set(parts) == {"feature_encoder", "context_encoder", "rest"}
    assert [parts[name]["passes_per_pair"] for name in ("feature_encoder", "context_encoder", "rest")] == [2, 1, 1]
    pair = {part["pair_seconds"] for part in parts.values()}
    assert len(pair) == 1 and pair.pop() > 0  # every part from the same call
    assert sum(part["share_of_pair"] for part in parts.values()) == pytest.approx(1.0, abs=1e-12)
    assert all(part["seconds"] > 0 for part in parts.values())
    gflops = sum(part["gflops"] * part["passes_per_pair"] for part in parts.values())
    assert gflops == pytest.approx(result["gflops_per_pair"], rel=1e-12)
