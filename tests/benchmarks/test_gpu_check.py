"""`benchmarks/gpu_check.py` on the CPU (`--device cpu --quick`): its plumbing works before it runs on a
GPU. Every step must succeed and leave the JSON that the docs read."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_gpu_check_dry_run_writes_every_result(tmp_path):
    out = tmp_path / "gpu"
    env = dict(os.environ, OMP_NUM_THREADS="1")  # the steps run beside the other slow tests' processes
    completed = subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "gpu_check.py"), "--out", str(out),
                                "--device", "cpu", "--quick"], cwd=REPO_ROOT, env=env, capture_output=True, text=True,
                               timeout=900)
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]
    assert sorted(p.name for p in out.iterdir()) == sorted([
        "agreement.json", "searaft_S_cpu_batch1.json", "searaft_S_cpu_batch8.json", "runner.json", "profile_fp32.json",
        "profile_bf16.json", "log.txt"])

    agreement = json.loads((out / "agreement.json").read_text())
    # CPU against CPU: the same kernels on the same inputs, so the comparison itself must report agreement
    assert agreement["within_tolerance"] and agreement["worst"] <= 1e-6
    assert {"searaft.flow", "searaft.hidden", "searaft.context", "cuvo.pose"} <= set(agreement["outputs"])
    assert sum(name.startswith("searaft.flows[") for name in agreement["outputs"]) == 5  # iters + 1

    for batch in (1, 8):
        searaft = json.loads((out / f"searaft_S_cpu_batch{batch}.json").read_text())
        assert searaft["batch"] == batch and searaft["official_gflops_per_pair"] > 0
        assert {"plain_fp32_pairwise", "fp32_pairwise", "fp32_sequence"} <= set(searaft["configurations"])
        assert all(row["seconds_per_frame_or_pair"] > 0 for row in searaft["configurations"].values())

    runner = json.loads((out / "runner.json").read_text())
    assert {"pairwise", "streaming"} <= set(runner["modes"])
    assert all(mode["ms_per_frame"] > 0 for mode in runner["modes"].values())

    for name in ("profile_fp32.json", "profile_bf16.json"):
        profile = json.loads((out / name).read_text())
        assert profile, name
    log = (out / "log.txt").read_text()
    assert log.count(": exit 0 after") == 5
