"""`data.<split>.camera_effects`: stage-2 pairs get real-camera photometric effects from the per-sample
generator of `KeyedViews`, so the draw is a function of (seed, epoch, index) and resume stays exact; poses,
intrinsics and sizes are untouched, and stage 1 (no images) refuses the option."""

from pathlib import Path

import pytest
import torch

from cuvo.schema import ConfigError
from cuvo.train.config import load_config
from cuvo.train.data import KeyedViews
from cuvo.train.datasets import build_pairs
from cuvo.train.inputs import stage2_inputs

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SPLIT = ["data.train.size=[56,80]", "data.train.pairs=4", "data.train.sequence_length=3"]


def _datasets():
    plain = load_config(CONFIGS / "smoke" / "stage2.yaml", SPLIT).data.train
    effects = load_config(CONFIGS / "smoke" / "stage2.yaml", SPLIT + ["data.train.camera_effects=true"]).data.train
    return build_pairs(plain, stage=2), build_pairs(effects, stage=2)


def test_effects_change_only_the_images_and_are_keyed_by_epoch_and_index():
    plain, effects = _datasets()
    keyed_plain = KeyedViews(plain, None, lambda s: stage2_inputs(s), seed=3)
    keyed = KeyedViews(effects, None, lambda s: stage2_inputs(s), seed=3)
    a, b = keyed_plain[(0, 1)].views[0], keyed[(0, 1)].views[0]
    assert b["image0"].dtype == a["image0"].dtype == torch.uint8 and b["image0"].shape == a["image0"].shape
    assert not torch.equal(a["image0"], b["image0"])
    for key in ("intrinsics", "target"):
        if key in a:
            assert torch.equal(a[key], b[key])
    again = keyed[(0, 1)].views[0]
    assert torch.equal(again["image0"], b["image0"]) and torch.equal(again["image1"], b["image1"])
    other_epoch = keyed[(1, 1)].views[0]
    assert not torch.equal(other_epoch["image0"], b["image0"])


def test_stage1_refuses_camera_effects():
    cfg = load_config(CONFIGS / "smoke" / "stage1.yaml", ["data.train.camera_effects=true"])
    with pytest.raises(ConfigError, match="camera_effects"):
        build_pairs(cfg.data.train, stage=1)


def test_rendered_pairs_mixed_styles_and_focal_range():
    import numpy as np

    from cuvo.train.datasets import MIXED_STYLES, SyntheticSequencePairs

    ds = SyntheticSequencePairs(3, 3, (24, 32), seed=40, motion="mixed", focal_range=(0.7, 3.0), moving_objects=0)
    styles = [ds.sequence(k).world.path.style for k in range(3)]
    focal = [float(ds[k * ds.pairs_per_sequence].intrinsics[0]) / 16 for k in range(3)]
    assert all(0.7 <= f <= 3.0 for f in focal) and len(set(focal)) == 3  # one camera per sequence
    again = SyntheticSequencePairs(3, 3, (24, 32), seed=40, motion="mixed", focal_range=(0.7, 3.0), moving_objects=0)
    assert float(again[ds.pairs_per_sequence].intrinsics[0]) / 16 == focal[1]  # drawn from (seed + k)
    assert styles == [MIXED_STYLES[k % len(MIXED_STYLES)] for k in range(3)]
    plain = SyntheticSequencePairs(1, 3, (24, 32), seed=40, motion="driving")
    assert float(plain[0].intrinsics[0]) == 320 * 32 / 640  # no focal_range: TartanAir's camera scaled
    assert np.isfinite(ds[0].flow.numpy()).all()
