"""Tests that read `../shared` skip with their reason when it is absent, and fail instead under
CUVO_REQUIRE_SHARED=1, which CI (`.ci/run`, where `../shared` exists) sets."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
PROBE = "tests/models/flow/test_flow_metrics.py::test_kitti_devkit_sample_figures"  # reads ../shared/data


def run_probe(tmp_path: Path, require: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, CUVO_SHARED=str(tmp_path / "absent"), CUVO_REQUIRE_SHARED=require, OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", "-p", "no:xdist",
                           PROBE], cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=300)


def test_missing_shared_skips_with_its_reason(tmp_path):
    done = run_probe(tmp_path, "")
    assert done.returncode == 0, done.stdout[-2000:]
    assert "1 skipped" in done.stdout and "needs ../shared" in done.stdout and str(tmp_path / "absent") in done.stdout


def test_missing_shared_fails_when_required(tmp_path):
    done = run_probe(tmp_path, "1")
    assert done.returncode == 1, done.stdout[-2000:]
    assert "1 error" in done.stdout and "CUVO_REQUIRE_SHARED=1" in done.stdout and "skipped" not in done.stdout


def test_ci_requires_shared_before_running_the_tests():
    lines = (REPO_ROOT / ".ci" / "run").read_text().splitlines()
    assert "export CUVO_REQUIRE_SHARED=1" in lines
    assert lines.index("export CUVO_REQUIRE_SHARED=1") < lines.index("make test")
