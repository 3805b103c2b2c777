"""Stage 1 learns (slow, a few CPU minutes): the pose network trained from scratch on the flow-only sampler
halves its held-out loss and gets the translation direction of held-out synthetic flows within 10 degrees.

The sampler's KITTI-like motion profile (forward driving, yaw of a few degrees) is used: its directions and
the yaw are learnable within a few thousand samples, which is what a CI CPU can afford. The TartanAir-like
profile (translations in any direction) needs far longer (tens of thousands of samples for the direction
alone). `evaluate_pose_net` is checked against the loop's own validation on the same held-out set.
"""

from __future__ import annotations

from pathlib import Path

import pytest

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

LEARN = [
    "data.train.pairs=20000", "data.train.motion=kitti", "data.val.motion=kitti", "data.val.pairs=128",
    "data.val_sequences=null", "data.num_workers=1", "augment.strategy=none",
    "trainer.batch_size=16", "trainer.epochs=100", "trainer.max_steps=STEPS", "trainer.val_every=50",
    "trainer.ckpt_every=0", "trainer.tensorboard=false", "trainer.progress=off", "trainer.log_every=10", "trainer.threads=1",
    "optim.lr=5e-4", "optim.milestones=[100000]", "optim.milestone_unit=step",
]
STEPS = 300


@pytest.mark.slow
def test_stage1_learns_direction_and_halves_the_held_out_loss(tmp_path):
    from cuvo.synthetic.flow_sampler import FlowSampler
    from cuvo.train.stage1 import evaluate_pose_net, train

    overrides = [o.replace("STEPS", str(STEPS)) for o in LEARN]
    result = train(CONFIGS / "smoke" / "stage1.yaml", overrides, run_dir=tmp_path / "run")
    start, end = result.val_history[0], result.val_history[-1]
    assert start["step"] == 0 and end["step"] == STEPS
    assert end["loss"] < 0.5 * start["loss"], result.val_history
    assert end["trans_dir_err_deg"] < 10.0, result.val_history
    held_out = FlowSampler(size=(112, 160), length=128, seed=1_000_003, motion="kitti")
    metrics = evaluate_pose_net(result.final_checkpoint, held_out)
    assert metrics["pairs"] == 128
    assert metrics["loss"] == pytest.approx(end["loss"], rel=1e-4)
    assert metrics["trans_dir_err_deg"] == pytest.approx(end["trans_dir_err_deg"], rel=1e-4)
