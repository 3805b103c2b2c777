"""`benchmarks/bench_searaft.py --quick`: one JSON per batch size with every configuration timed, the
executed FLOPs of the engine below the plain modules' (the official formulation's), and the ratios to the
plain fp32 pairwise call taken within the run."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]


def test_quick_run_writes_one_json_per_batch_with_every_configuration(tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    completed = subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "bench_searaft.py"), "--quick",
                                "--threads", "1", "--batch-sizes", "1", "--precision", "fp32", "bf16",
                                "--json-dir", str(tmp_path)], cwd=REPO_ROOT, env=env, capture_output=True, text=True,
                               timeout=600)
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]
    assert [p.name for p in tmp_path.iterdir()] == ["searaft_S_cpu_batch1.json"]
    result = json.loads((tmp_path / "searaft_S_cpu_batch1.json").read_text())
    rows = result["configurations"]
    expected = {"plain_fp32_pairwise", "fp32_pairwise", "fp32_sequence"}
    if result["native_bf16"]:
        from cuvo.models.flow.accelerate.tune import candidates

        expected |= {"bf16_pairwise", "bf16_sequence"}
        expected |= {f"path[{c.name}]_sequence" for c in candidates("bf16")
                     if c.precision == "bf16" and c.name != "engine bf16, context fp32"}
    else:
        assert "bf16" in result["skipped"]
    assert set(rows) == expected
    plain = rows["plain_fp32_pairwise"]
    for row in rows.values():  # the ratio is the median of the per-repeat ratios, each taken within one repeat
        ratios = [t / p for t, p in zip(row["seconds_all"], plain["seconds_all"])]
        assert row["vs_plain_fp32_pairwise_median"] == pytest.approx(statistics.median(ratios), rel=1e-12)
    # the plain modules execute the official formulation; the engine composes and uses Winograd: fewer FLOPs
    assert abs(plain["executed_gflops_per_call"] - result["official_gflops_per_pair"]) <= 0.01 * plain["executed_gflops_per_call"]
    assert rows["fp32_pairwise"]["executed_gflops_per_call"] < plain["executed_gflops_per_call"]
    assert rows["fp32_sequence"]["executed_gflops_per_call"] < rows["fp32_pairwise"]["executed_gflops_per_call"]
    assert result["matmul_peak_gflops"]["fp32"] > 0 and result["matmul_peak_gflops"]["bf16"] > 0
