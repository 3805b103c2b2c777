"""bf16 autocast training tracks float32 training (slow: three short stage-1 runs).

The yardstick is the run-to-run spread of float32 itself: the same run with another seed. bf16 rounds the
matrix work to 8 mantissa bits, so its loss curve may leave float32's step by step, but it must not drift further
from the float32 run than a float32 run with a different seed does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

TINY = [
    "data.train.pairs=2000", "data.train.motion=kitti", "data.val.motion=kitti", "data.val.pairs=64",
    "data.val_sequences=null", "data.num_workers=0", "augment.strategy=none", "model.network_size=[112,160]",
    "model.pose.firstconv_channels=8", "model.pose.stage_channels=[16,32,32,64,64]",
    "model.pose.decoder_channels=[64,64,32,16,8]",
    "trainer.batch_size=8", "trainer.epochs=100", "trainer.max_steps=80", "trainer.val_every=0",
    "trainer.ckpt_every=0", "trainer.tensorboard=false", "trainer.progress=off", "trainer.log_every=20",
    "trainer.threads=1", "optim.lr=5e-4", "optim.milestones=[100000]", "optim.milestone_unit=step",
]


def _windows(losses, width=20):
    losses = np.asarray(losses, dtype=np.float64)
    return losses[: len(losses) // width * width].reshape(-1, width).mean(axis=1)


@pytest.mark.slow
def test_bf16_loss_curve_tracks_float32(tmp_path):
    from cuvo.train.stage1 import train

    runs = {}
    for name, extra in {"fp32": ["trainer.amp=off", "seed=0"], "fp32_seed1": ["trainer.amp=off", "seed=1"],
                        "bf16": ["trainer.amp=bf16", "seed=0"]}.items():
        runs[name] = _windows(train(CONFIGS / "smoke" / "stage1.yaml", TINY + extra, run_dir=tmp_path / name).losses)
    fp32, other_seed, bf16 = runs["fp32"], runs["fp32_seed1"], runs["bf16"]
    assert len(fp32) == 4 and np.all(np.isfinite(bf16))
    assert fp32[-1] < 0.8 * fp32[0] and bf16[-1] < 0.8 * bf16[0]  # both learn
    seed_spread = np.abs(other_seed - fp32).max()
    assert np.abs(bf16 - fp32).max() <= 1.5 * seed_spread, (fp32, bf16, other_seed)
