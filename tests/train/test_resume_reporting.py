"""After SIGTERM and resume: the run says where it resumed, and the first logged loss averages the same steps
as an uninterrupted run (the averaging window is in the checkpoint); without a terminal, progress lines."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
import torch

from cuvo.train.config import load_config
from cuvo.train.logging import Progress, metric_series
from cuvo.train.stage1 import Stage1Task
from cuvo.train.trainer import Trainer

SMOKE1 = Path(__file__).resolve().parents[2] / "configs" / "smoke" / "stage1.yaml"
TINY = [
    "data.train.pairs=12", "data.val.pairs=4", "data.val_sequences=null", "data.num_workers=0",
    "trainer.batch_size=2", "trainer.epochs=1", "trainer.val_every=0", "trainer.ckpt_every=0",
    "trainer.log_every=4", "trainer.tensorboard=false", "trainer.threads=1", "trainer.progress=off",
    "optim.lr=3e-4",
]


class _TinyPoseNet(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.conv = torch.nn.Conv2d(4, 8, 5, stride=4)
        self.head = torch.nn.Linear(8 * 4 * 4, 6)

    def forward(self, flow_input, intrinsics_layer):
        x = torch.relu(self.conv(torch.cat([flow_input, intrinsics_layer], dim=1)))
        x = torch.nn.functional.adaptive_avg_pool2d(x, 4).flatten(1)
        return type("Out", (), {"pose": self.head(x)})()


class _TinyTask(Stage1Task):
    def build_model(self):
        return _TinyPoseNet()


def _fit(run_dir, **kw):
    cfg = load_config(SMOKE1, TINY)
    return Trainer(cfg, _TinyTask(cfg), run_dir=run_dir, **kw).fit()


def test_sigterm_and_resume_log_the_same_losses_and_say_the_step(tmp_path, monkeypatch, capsys):
    full = _fit(tmp_path / "full")
    assert full.step == 6
    expected = metric_series(tmp_path / "full", "train", "loss")
    assert [s for s, _ in expected] == [4, 6]
    assert expected[0][1] == pytest.approx(sum(full.losses[:4]) / 4, rel=1e-6)  # the window: steps 1..4

    original = Trainer._count_skipped

    def signal_after_step_3(self, run, *args):
        original(self, run, *args)
        if run.position.step == 3:
            os.kill(os.getpid(), signal.SIGTERM)  # caught by the loop's StopSignal: checkpoint, then stop

    monkeypatch.setattr(Trainer, "_count_skipped", signal_after_step_3)
    with pytest.raises(KeyboardInterrupt, match="after step 3"):
        _fit(tmp_path / "split")
    monkeypatch.setattr(Trainer, "_count_skipped", original)
    capsys.readouterr()
    rest = _fit(tmp_path / "split", resume=tmp_path / "split")
    assert rest.step == 6
    resumed = metric_series(tmp_path / "split", "train", "loss")
    assert [s for s, _ in resumed] == [4, 6]
    for (_, a), (_, b) in zip(expected, resumed):
        assert a == pytest.approx(b, rel=1e-5, abs=1e-7)
    err = capsys.readouterr().err
    assert "resumed from" in err and "at step 3 of 6" in err and "step-00000003" in err


def test_progress_without_a_terminal_prints_plain_lines(capsys):
    progress = Progress(3, mode="auto", interval=3600.0, desc="stage 1")  # stderr is captured: not a terminal
    for _ in range(3):
        progress.update(1, loss=0.25)
    progress.close()
    lines = capsys.readouterr().err.strip().splitlines()
    # the first step, then none within the interval, then the last step
    assert len(lines) == 2 and lines[0].startswith("stage 1: step 1/3 (33%), loss 0.25")
    assert lines[1].startswith("stage 1: step 3/3 (100%)") and "ETA 0 s" in lines[1]
    quiet = Progress(3, mode="off")
    quiet.update(1, loss=0.25)
    assert capsys.readouterr().err == ""
