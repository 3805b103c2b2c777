"""A `cuvo train` killed with SIGKILL resumes from its last checkpoint and ends like an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cuvo.train.checkpoint import list_checkpoints, load_checkpoint
from cuvo.train.logging import metric_series

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
ARGS = [
    "data.train.pairs=16", "data.val.pairs=2", "data.val_sequences=null", "data.num_workers=1",
    "trainer.batch_size=2", "trainer.epochs=1", "trainer.val_every=0", "trainer.ckpt_every=2",
    "trainer.tensorboard=false", "trainer.threads=1", "trainer.progress=off", "trainer.log_every=1",
    "optim.lr=3e-4",
]


@pytest.mark.slow
def test_sigkill_mid_run_then_resume_matches_uninterrupted(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "cuvo", "train", "--config", str(CONFIGS / "smoke/stage1.yaml")]
    subprocess.run([*cmd, "--run-dir", str(tmp_path / "full"), *ARGS], check=True, env=env, timeout=900,
                   capture_output=True)

    run = tmp_path / "killed"
    proc = subprocess.Popen([*cmd, "--run-dir", str(run), *ARGS], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 600
        while time.time() < deadline and proc.poll() is None:
            done = [p for p in list_checkpoints(run / "checkpoints") if int(p.name.split("-")[1]) >= 4]
            if done:
                break
            time.sleep(0.2)
        assert proc.poll() is None, "the run finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    last = load_checkpoint(run)  # the newest complete checkpoint survived the kill
    assert 4 <= last.step < 8
    subprocess.run([*cmd, "--run-dir", str(run), "--resume", str(run), *ARGS], check=True, env=env, timeout=900,
                   capture_output=True)
    assert load_checkpoint(run).step == 8
    full = metric_series(tmp_path / "full", "train", "loss")
    resumed = metric_series(run, "train", "loss")
    assert [s for s, _ in resumed] == [s for s, _ in full] == list(range(1, 9))
    for (_, a), (_, b) in zip(full, resumed):
        assert a == pytest.approx(b, rel=1e-5, abs=1e-6)
