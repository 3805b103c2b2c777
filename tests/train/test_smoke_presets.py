"""The smoke presets of both stages run end to end (CLI included) and their training loss falls (slow: ~1 min each)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from cuvo.train.checkpoint import load_checkpoint
from cuvo.train.logging import metric_series

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _falls(run_dir: Path, k: int) -> tuple[float, float]:
    losses = [v for _, v in metric_series(run_dir, "train", "loss")]
    assert len(losses) >= 2 * k and all(math.isfinite(v) for v in losses)
    first, last = sum(losses[:k]) / k, sum(losses[-k:]) / k
    return first, last


@pytest.mark.slow
def test_stage1_smoke_preset_loss_falls(tmp_path):
    from cuvo.cli.main import main

    run = tmp_path / "s1"
    assert main(["train", "--config", str(CONFIGS / "smoke/stage1.yaml"), "--run-dir", str(run),
                 "trainer.progress=off"]) == 0
    first, last = _falls(run, 2)
    assert last < first
    val = [v for _, v in metric_series(run, "val", "loss")]
    assert val[-1] < val[0]
    assert math.isfinite(metric_series(run, "val", "ate")[-1][1])
    ckpt = load_checkpoint(run)
    assert ckpt.step == 32 and "model.safetensors" in {p.name for p in ckpt.path.iterdir()}


@pytest.mark.slow
def test_stage2_smoke_preset_loss_falls(tmp_path):
    from cuvo.train.stage2 import train

    run = tmp_path / "s2"
    result = train(CONFIGS / "smoke/stage2.yaml", ["trainer.progress=off"], run_dir=run)
    assert result.step == 6
    first, last = _falls(run, 2)
    assert last < first
    assert math.isfinite(result.val_metrics["ate"]) and math.isfinite(result.val_metrics["loss"])
    # the checkpoints hold the whole CUVO; SEA-RAFT is frozen (equal at steps 3 and 6), the pose network trains
    from cuvo.train.checkpoint import list_checkpoints

    a, b = (load_checkpoint(p).model for p in list_checkpoints(run / "checkpoints")[-2:])
    flow_keys = [k for k in a if k.startswith("flow_net.")]
    pose_keys = [k for k in a if k.startswith("pose_net.")]
    assert flow_keys and pose_keys
    assert all(torch.equal(a[k], b[k]) for k in flow_keys)
    assert any(not torch.equal(a[k], b[k]) for k in pose_keys)
