"""Checkpoints: atomic writes, verification, corrupt/truncated detection, SIGKILL during a write."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
import torch

from cuvo.train.checkpoint import (
    CheckpointError,
    list_checkpoints,
    load_checkpoint,
    rng_state,
    save_checkpoint,
    set_rng_state,
    verify_checkpoint,
)


def _model_state(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"a.weight": torch.randn(8, 4, generator=g), "b.bias": torch.randn(3, generator=g)}


def _save(directory, step, seed=0, keep=2):
    lin = torch.nn.Linear(4, 2)
    opt = torch.optim.AdamW(lin.parameters(), lr=1e-3)
    lin(torch.randn(1, 4)).sum().backward()
    opt.step()
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, [1, 2], 0.2)
    state = {"optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "epoch": 1, "batch_in_epoch": 3}
    return save_checkpoint(directory, step=step, model_state=_model_state(seed), state=state,
                           config_yaml="schema_version: 1\n", meta={"note": "test"}, keep=keep)


def test_save_and_load_round_trip(tmp_path):
    path = _save(tmp_path, 12)
    assert path.name == "step-00000012"
    ckpt = load_checkpoint(tmp_path)
    assert ckpt.step == 12 and ckpt.state["epoch"] == 1 and ckpt.state["batch_in_epoch"] == 3
    for k, v in _model_state().items():
        assert torch.equal(ckpt.model[k], v)
    assert ckpt.config_yaml == "schema_version: 1\n"
    assert ckpt.meta["note"] == "test" and "git_revision" in ckpt.meta
    assert "rng" in ckpt.state and "optimizer" in ckpt.state
    manifest = json.loads((path / "MANIFEST.json").read_text())
    assert set(manifest["files"]) == {"model.safetensors", "state.pt", "config.yaml", "meta.json"}


def test_keeps_the_newest_two(tmp_path):
    for step in (1, 2, 3, 4):
        _save(tmp_path, step)
    assert [p.name for p in list_checkpoints(tmp_path)] == ["step-00000003", "step-00000004"]
    _save(tmp_path, 4, seed=5)  # the same step again replaces it safely
    assert torch.equal(load_checkpoint(tmp_path / "step-00000004").model["b.bias"], _model_state(5)["b.bias"])


def test_corrupt_checkpoint_is_detected_and_previous_stays_usable(tmp_path):
    _save(tmp_path, 1)
    newest = _save(tmp_path, 2)
    weights = newest / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"model.safetensors: corrupt .*previous good checkpoint is .*step-00000001"):
        load_checkpoint(tmp_path)
    assert load_checkpoint(tmp_path / "step-00000001").step == 1


def test_truncated_checkpoint_is_detected(tmp_path):
    _save(tmp_path, 1)
    newest = _save(tmp_path, 2)
    state = newest / "state.pt"
    state.write_bytes(state.read_bytes()[:100])
    with pytest.raises(CheckpointError, match=r"state.pt: truncated or modified"):
        verify_checkpoint(newest)
    with pytest.raises(CheckpointError, match="step-00000001"):
        load_checkpoint(newest)
    (newest / "MANIFEST.json").unlink()
    with pytest.raises(CheckpointError, match="incomplete checkpoint"):
        load_checkpoint(newest)


def test_missing_checkpoint_errors(tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint found"):
        load_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "nope")


def test_rng_state_round_trip():
    import random

    import numpy as np

    state = rng_state()
    a = (random.random(), float(np.random.rand()), float(torch.rand(1)))
    set_rng_state(state)
    b = (random.random(), float(np.random.rand()), float(torch.rand(1)))
    assert a == b


KILL_SCRIPT = textwrap.dedent("""
    import sys, time, torch
    from cuvo.train import checkpoint as C
    directory = sys.argv[1]
    C.save_checkpoint(directory, step=1, model_state={"w": torch.ones(1000, 100)}, state={"x": 1},
                      config_yaml="a: 1\\n")
    real = C._write_file
    def slow_write(path, data):
        if path.name == "state.pt":
            with open(path, "wb") as handle:
                handle.write(data[: len(data) // 2])
                handle.flush()
            print("WRITING", flush=True)
            time.sleep(60)
        real(path, data)
    C._write_file = slow_write
    C.save_checkpoint(directory, step=2, model_state={"w": torch.zeros(1000, 100)}, state={"x": 2},
                      config_yaml="a: 2\\n")
""")


def test_sigkill_during_checkpoint_write_leaves_previous_loadable(tmp_path):
    script = tmp_path / "kill.py"
    script.write_text(KILL_SCRIPT)
    ckdir = tmp_path / "ck"
    proc = subprocess.Popen([sys.executable, str(script), str(ckdir)], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        deadline = time.time() + 120
        line = ""
        while time.time() < deadline:
            line = proc.stdout.readline()
            if "WRITING" in line or not line:
                break
        assert "WRITING" in line, "the child never reached the checkpoint write"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    leftovers = [p.name for p in ckdir.iterdir()]
    assert any(name.startswith(".tmp-step-00000002") for name in leftovers)  # the interrupted write
    ckpt = load_checkpoint(ckdir)  # the previous checkpoint is the newest complete one
    assert ckpt.step == 1 and torch.equal(ckpt.model["w"], torch.ones(1000, 100))
    # the next save clears the debris
    save_checkpoint(ckdir, step=3, model_state={"w": torch.full((2,), 3.0)}, state={}, config_yaml="")
    assert not any(p.name.startswith(".tmp") for p in ckdir.iterdir())
    assert load_checkpoint(ckdir).step == 3
