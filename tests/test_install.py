"""`pip install .` (not editable) into a fresh virtual environment, then `cuvo demo` run outside the
repository: the bundled weights folder and everything the demo needs ship in the wheel. Slow (minutes:
installs torch from the local wheel)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TORCH = "torch==2.13.0"  # the Makefile's pin, in the same pip command so pip takes the local CPU wheel


@pytest.mark.slow
def test_non_editable_install_runs_the_demo_outside_the_repository(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    install = subprocess.run([str(python), "-m", "pip", "install", "-q", TORCH, str(REPO)], env=env,
                             capture_output=True, text=True)
    assert install.returncode == 0, install.stderr[-3000:]
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = subprocess.run([str(python), "-c", "import cuvo, cuvo.weights.bundled as b; print(cuvo.__file__); "
                            "print(b.bundled_path()); print(b.model_card_path())"],
                           cwd=work, env=env, capture_output=True, text=True, check=True).stdout.split()
    assert all(str(venv) in line for line in where), where  # the installed copy, not the checkout
    assert Path(where[1]).is_file() and Path(where[2]).is_file() and (Path(where[1]).parent / "config.json").is_file()
    demo = subprocess.run([str(venv / "bin" / "cuvo"), "demo", "--quick", "--no-progress", "--out", "demo"],
                          cwd=work, env=env, capture_output=True, text=True)
    assert demo.returncode == 0, demo.stderr[-3000:]
    assert "ATE" in demo.stdout and "CUVO" in demo.stdout
    assert (work / "demo" / "cuvo" / "trajectory.txt").is_file() and (work / "demo" / "trajectory.png").is_file()
