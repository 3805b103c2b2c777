"""The training loop on tiny stage-1 runs: exact resume, the non-finite guard, bad samples, views, CLI errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from cuvo.data.sample import PairSample
from cuvo.errors import UserError
from cuvo.train.checkpoint import list_checkpoints, load_checkpoint
from cuvo.train.config import load_config
from cuvo.train.logging import metric_series
from cuvo.train.stage1 import Stage1Task, train
from cuvo.train.trainer import Trainer, TrainingError

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SMOKE1 = CONFIGS / "smoke" / "stage1.yaml"

TINY = [
    "data.train.pairs=12", "data.val.pairs=4", "data.val_sequences=null", "data.num_workers=0",
    "trainer.batch_size=4", "trainer.epochs=2", "trainer.val_every=0", "trainer.ckpt_every=0",
    "trainer.log_every=1", "trainer.tensorboard=false", "trainer.threads=1", "trainer.progress=off",
    "optim.milestones=[1]", "optim.milestone_unit=epoch", "optim.lr=3e-4",
]


def _cfg(*extra):
    return load_config(SMOKE1, TINY + list(extra))


class _TinyPoseNet(torch.nn.Module):
    """A small stand-in for the pose network (same inputs and output), so the loop tests run in seconds."""

    def __init__(self):
        super().__init__()
        self.conv = torch.nn.Conv2d(4, 8, 5, stride=4)
        self.head = torch.nn.Linear(8 * 4 * 4, 6)

    def forward(self, flow_input, intrinsics_layer):
        x = torch.relu(self.conv(torch.cat([flow_input, intrinsics_layer], dim=1)))
        x = torch.nn.functional.adaptive_avg_pool2d(x, 4).flatten(1)
        return type("Out", (), {"pose": self.head(x)})()


class TinyTask(Stage1Task):
    def build_model(self):
        return _TinyPoseNet()


def tiny_train(cfg, task_cls=TinyTask, **kw):
    return Trainer(cfg, task_cls(cfg), **kw).fit()


def test_exact_resume_gives_the_same_losses(tmp_path):
    """Stop after k steps (mid-epoch), resume from the checkpoint: the same losses as one uninterrupted run
    (with the per-sample augmentation draws, the optimizer and a learning-rate milestone in between)."""
    full = tiny_train(_cfg(), run_dir=tmp_path / "full")
    assert full.step == 6 and full.epoch == 2 and len(full.losses) == 6
    first = tiny_train(_cfg("trainer.max_steps=4"), run_dir=tmp_path / "split")
    assert first.step == 4 and first.stopped == "max_steps"
    rest = tiny_train(_cfg(), run_dir=tmp_path / "split", resume=tmp_path / "split")
    assert rest.step == 6
    resumed = first.losses + rest.losses
    assert len(resumed) == 6
    for a, b in zip(full.losses, resumed):
        assert a == pytest.approx(b, rel=1e-5, abs=1e-6)
    a, b = load_checkpoint(tmp_path / "full").model, load_checkpoint(tmp_path / "split").model
    assert max(float((a[k] - b[k]).abs().max()) for k in a) < 1e-5
    # the scheduler decayed at the epoch boundary in both runs
    state = load_checkpoint(tmp_path / "split").state
    assert state["scheduler"]["last_epoch"] == 2 and state["optimizer"]["param_groups"][0]["lr"] == pytest.approx(1.5e-4)  # 3e-4 x gamma 0.5
    # the metrics log of the resumed run has one row per step, like the uninterrupted one
    assert [s for s, _ in metric_series(tmp_path / "split", "train", "loss")] == list(range(1, 7))
    assert (tmp_path / "split" / "config.yaml").is_file() and (tmp_path / "split" / "summary.json").is_file()


def test_exact_resume_with_the_pose_network(tmp_path):
    small = ("trainer.batch_size=2", "data.train.pairs=4", "data.val.pairs=2", "trainer.epochs=1")
    full = train(_cfg(*small), run_dir=tmp_path / "full")
    first = train(_cfg(*small, "trainer.max_steps=1"), run_dir=tmp_path / "split")
    rest = train(_cfg(*small), run_dir=tmp_path / "split", resume=tmp_path / "split")
    assert full.losses == pytest.approx(first.losses + rest.losses, rel=1e-5)


def test_run_folder_with_checkpoints_needs_resume(tmp_path):
    tiny_train(_cfg("trainer.max_steps=1"), run_dir=tmp_path / "r")
    with pytest.raises(UserError, match="already holds checkpoints.*--resume"):
        tiny_train(_cfg("trainer.max_steps=1"), run_dir=tmp_path / "r")


class _Poisoned(torch.utils.data.Dataset):
    """Wraps a dataset: index `nan_at` gets a NaN flow in the valid region, `broken_at` raises like a
    corrupt file."""

    def __init__(self, base, nan_at=(), broken_at=()):
        self.base, self.nan_at, self.broken_at = base, set(nan_at), set(broken_at)

    def __len__(self):
        return len(self.base)

    def __getitem__(self, i):
        if i in self.broken_at:
            raise ValueError(f"/data/pairs/{i:06d}_flow.npy: cannot read array (truncated file)")
        s: PairSample = self.base[i]
        if i in self.nan_at:
            flow = s.flow.clone()
            flow[0, 5, 5] = float("nan")
            s = s.replace(flow=flow, valid=torch.ones_like(s.valid))
        return s

    def describe(self, i):
        return f"/data/pairs/{i:06d}_flow.npy"


class _PoisonedTask(TinyTask):
    def train_dataset(self):
        return _Poisoned(super().train_dataset(), nan_at=(1,), broken_at=(3,))


def test_bad_samples_are_skipped_and_reported(tmp_path):
    cfg = _cfg("trainer.epochs=1", "data.max_bad_fraction=0.5")
    result = Trainer(cfg, _PoisonedTask(cfg), run_dir=tmp_path).fit()
    assert result.bad_samples == 2 and result.bad_steps == 0
    assert all(math.isfinite(x) for x in result.losses)
    reports = [json.loads(line) for line in (tmp_path / "bad_samples.jsonl").read_text().splitlines()]
    assert {r["where"] for r in reports} == {"/data/pairs/000001_flow.npy", "/data/pairs/000003_flow.npy"}
    assert any("non-finite flow" in r["error"] for r in reports)
    assert any("truncated file" in r["error"] for r in reports)


def test_too_many_bad_samples_stop_with_an_error(tmp_path):
    class AllBroken(TinyTask):
        def train_dataset(self):
            base = super().train_dataset()
            return _Poisoned(base, broken_at=range(len(base)))

    cfg = _cfg("trainer.epochs=1")
    with pytest.raises(TrainingError, match=r"bad.*/data/pairs/"):
        Trainer(cfg, AllBroken(cfg), run_dir=tmp_path).fit()


def test_non_finite_steps_are_skipped_counted_and_bounded(tmp_path):
    class NanPredict(TinyTask):
        calls = 0

        def predict(self, model, batch):
            out = super().predict(model, batch)
            NanPredict.calls += 1
            return out * float("nan") if NanPredict.calls == 2 else out

    cfg = _cfg("trainer.epochs=1")
    result = Trainer(cfg, NanPredict(cfg), run_dir=tmp_path / "a").fit()
    assert result.bad_steps == 1 and math.isnan(result.losses[1])
    assert all(math.isfinite(x) for i, x in enumerate(result.losses) if i != 1)
    assert metric_series(tmp_path / "a", "train", "bad_steps")[-1][1] == 1

    class AlwaysNan(TinyTask):
        def predict(self, model, batch):
            return super().predict(model, batch) * float("nan")

    cfg = _cfg("trainer.epochs=1", "trainer.max_bad_steps=2")
    with pytest.raises(TrainingError, match="2 consecutive steps had a non-finite loss"):
        Trainer(cfg, AlwaysNan(cfg), run_dir=tmp_path / "b").fit()
    assert list_checkpoints(tmp_path / "b" / "checkpoints")  # the state is kept for inspection


@pytest.mark.parametrize("mode", ["analogous", "separate", "random"])
def test_loss_modes_run(tmp_path, mode):
    cfg = _cfg("trainer.epochs=1", "trainer.max_steps=2", f"augment.loss_mode={mode}", "augment.strategy=hmirror",
               "augment.weights={hmirror: 0.5}")
    result = tiny_train(cfg, run_dir=tmp_path)
    assert result.step == 2 and all(math.isfinite(x) for x in result.losses)
    records = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    logged = set([r for r in records if r["split"] == "train"][-1])
    if mode in ("analogous", "separate"):
        assert {"loss_original", "loss_hmirror"} <= logged


def test_views_at_pose_resolution_from_full_size_flow(tmp_path):
    """448x640 flow: the views are built at 112x160 (augment.resolution=pose) and the step runs."""
    cfg = _cfg("trainer.epochs=1", "trainer.max_steps=1", "trainer.batch_size=2", "data.train.size=[448,640]",
               "data.val.size=[448,640]", "data.val.pairs=2", "augment.strategy=full")
    result = train(cfg, run_dir=tmp_path)
    assert result.step == 1 and math.isfinite(result.losses[0])


def test_validation_metrics_and_ate(tmp_path):
    cfg = _cfg("trainer.epochs=1", "trainer.max_steps=1",
               "data.val_sequences={source: synthetic_sequences, size: [112, 160], seed: 3, sequence_length: 4}")
    result = train(cfg, run_dir=tmp_path)
    for key in ("loss", "trans_dir_err_deg", "rot_err_deg", "ate"):
        assert math.isfinite(result.val_metrics[key])
    assert result.val_history[0]["step"] == 1


def test_cli_reports_config_errors(tmp_path, capsys):
    from cuvo.cli.main import main

    assert main(["train", "--config", str(SMOKE1), "trainer.bach_size=3"]) == 1
    err = capsys.readouterr().err
    assert "unknown key 'trainer.bach_size'" in err and "trainer.batch_size" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("extends: " + str(SMOKE1) + "\noptim:\n  lr: fast\n")
    assert main(["train", "--config", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "optim.lr: expected a number" in err
    assert main(["train", "--config", str(SMOKE1), "--print-config"]) == 0
    assert "# Global batch size" in capsys.readouterr().out
    if not torch.cuda.is_available():
        assert main(["train", "--config", str(SMOKE1), "--run-dir", str(tmp_path / "gpu"), "--device", "cuda"]) == 1
        assert "CUDA is not available" in capsys.readouterr().err


def test_cli_train_and_resume(tmp_path, capsys):
    from cuvo.cli.main import main

    run = tmp_path / "run"
    args = ["train", "--config", str(SMOKE1), "--run-dir", str(run), *TINY, "trainer.batch_size=2",
            "data.val.pairs=2", "trainer.max_steps=1"]
    assert main(args) == 0
    assert "final checkpoint" in capsys.readouterr().out
    assert main(["train", "--resume", str(run), "trainer.max_steps=2"]) == 0
    assert load_checkpoint(run).step == 2


def test_stage2_pose_init_from_stage1_checkpoint_and_tartanvo_file(tmp_path):
    from cuvo.models.pose.config import PoseNetConfig
    from cuvo.models.pose.posenet import GLOBAL_PREFIXES, PoseNet
    from cuvo.train.stage1 import load_pose_init

    first = train(_cfg("trainer.epochs=1", "trainer.max_steps=1"), run_dir=tmp_path / "s1")
    trained = load_checkpoint(first.final_checkpoint).model
    full = PoseNet(PoseNetConfig.for_variant("full"))
    before = {k: v.clone() for k, v in full.state_dict().items()}
    load_pose_init(full, str(tmp_path / "s1"))  # the run folder: its newest checkpoint
    after = full.state_dict()
    for k, v in after.items():
        if k.startswith(GLOBAL_PREFIXES):
            assert torch.equal(v, trained[k])
        else:  # context attention, decoder, uncertainty convs keep their initialisation
            assert torch.equal(v, before[k])
    # TartanVO's release layout: the pose network under `module.flowPoseNet.` next to PWC-Net entries
    official = {f"module.flowPoseNet.{k}": v for k, v in trained.items()}
    official["module.flowNet.conv1a.0.weight"] = torch.zeros(1)
    path = tmp_path / "tartanvo_like.pkl"
    torch.save(official, path)
    baseline = PoseNet(PoseNetConfig.for_variant("baseline"))
    load_pose_init(baseline, str(path))
    assert all(torch.equal(v, trained[k]) for k, v in baseline.state_dict().items())
    with pytest.raises(UserError, match="not found"):
        load_pose_init(baseline, str(tmp_path / "missing.pkl"))


def test_fit_leaves_the_callers_torch_settings_as_they_were(tmp_path):
    """`trainer.threads` and `trainer.deterministic` hold during the run only: a grid of runs, a notebook or
    this test suite keeps its own thread count afterwards."""
    before = torch.get_num_threads()
    torch.set_num_threads(3)
    try:
        seen = []

        class Watching(TinyTask):
            def build_model(self):
                seen.append((torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()))
                return super().build_model()

        tiny_train(_cfg(f"output_dir={tmp_path}", "trainer.deterministic=true"), task_cls=Watching)
        assert seen and seen[0] == (1, True)  # the config's settings during the run
        assert torch.get_num_threads() == 3 and not torch.are_deterministic_algorithms_enabled()
    finally:
        torch.set_num_threads(before)
