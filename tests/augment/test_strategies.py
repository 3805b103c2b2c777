"""Strategies by name, the views builder for the analogous loss, logging and replay of the draws."""

from __future__ import annotations

import json

import pytest
import torch

from cuvo.augment import STRATEGY_NAMES, Strategy, build_views, make_transforms, params_from_dict, replay
from cuvo.augment import HorizontalMirror, Rotation, TemporalReversal, VerticalMirror
from cuvo.data.sample import PairSample, collate_pairs
from cuvo.errors import UserError
from cuvo.geometry import pose6_to_transform


def sample(seed=0, H=48, W=64, flow=True) -> PairSample:
    g = torch.Generator().manual_seed(seed)
    return PairSample(
        image0=255 * torch.rand(3, H, W, generator=g),
        image1=255 * torch.rand(3, H, W, generator=g),
        intrinsics=torch.tensor([32.0, 32.0, 31.5, 23.5], dtype=torch.float64),
        T_c0_c1=pose6_to_transform(torch.tensor([0.1, 0.02, 0.5, 0.01, -0.02, 0.005], dtype=torch.float64)),
        flow=torch.randn(2, H, W, generator=g) if flow else None,
        valid=torch.rand(H, W, generator=g) > 0.1 if flow else None,
        depth0=1 + 5 * torch.rand(H, W, generator=g),
        depth1=1 + 5 * torch.rand(H, W, generator=g),
        meta={"sequence": "x", "indices": (3, 4)},
    )


def test_named_strategies():
    kinds = {name: [type(t) for t in make_transforms(name)] for name in STRATEGY_NAMES}
    assert kinds == {
        "none": [], "reversal": [TemporalReversal], "hmirror": [HorizontalMirror], "vmirror": [VerticalMirror],
        "rotation": [Rotation], "full": [TemporalReversal, HorizontalMirror, Rotation],
    }
    with pytest.raises(UserError, match="unknown augmentation strategy"):
        Strategy("everything")
    assert make_transforms("full", reversal_mode="paper")[0].mode == "paper"
    assert make_transforms("rotation", rotation_angles=(90, 270))[0].angles == (90.0, 270.0)


def test_views_are_the_original_and_one_per_transform():
    s = sample()
    views = build_views(s, "full", torch.Generator().manual_seed(0))
    assert len(views) == 4 and views[0] is s
    assert [v.meta["augment"][0]["name"] for v in views[1:]] == ["reversal", "mirror", "rotation"]
    assert all(v.size == s.size for v in views)
    assert torch.equal(views[1].image0, s.image1)
    assert build_views(s, "none") == [s]
    # the views of several samples collate into batches (one per view), ready for one batched forward
    batches = [collate_pairs(list(vs)) for vs in zip(build_views(s, "full", torch.Generator().manual_seed(1)),
                                                     build_views(sample(1), "full", torch.Generator().manual_seed(2)))]
    assert [b.image0.shape[0] for b in batches] == [2, 2, 2, 2]


def test_draws_are_deterministic_logged_and_replayable():
    s = sample()
    strat = Strategy("full", rotation_angles=None)
    a = strat.views(s, torch.Generator().manual_seed(7))
    b = strat.views(s, torch.Generator().manual_seed(7))
    c = strat.views(s, torch.Generator().manual_seed(8))
    assert torch.equal(a[3].image0, b[3].image0) and not torch.equal(a[3].image0, c[3].image0)
    for view in a[1:]:
        records = json.loads(json.dumps(view.meta["augment"]))  # logs are plain JSON
        again = replay(s, records)
        for name in ("image0", "image1", "flow", "valid", "depth0", "T_c0_c1", "intrinsics"):
            assert torch.equal(getattr(again, name), getattr(view, name)), name
    record = a[3].meta["augment"][0]
    assert params_from_dict(record).theta == record["theta"]
    assert s.meta == {"sequence": "x", "indices": (3, 4)}  # the input sample is never modified


def test_chain_applies_the_transforms_in_sequence():
    s = sample(flow=False)
    out = Strategy("full").chain(s, torch.Generator().manual_seed(0))
    assert [r["name"] for r in out.meta["augment"]] == ["reversal", "mirror", "rotation"]
    again = replay(s, out.meta["augment"])
    assert torch.equal(again.image0, out.image0) and torch.allclose(again.T_c0_c1, out.T_c0_c1)
    none = Strategy("full").chain(s, torch.Generator().manual_seed(0), p=0.0)
    assert none is s
    counts = [len(Strategy("full").chain(s, torch.Generator().manual_seed(k), p=0.5).meta.get("augment", []))
              for k in range(20)]
    assert 0 < sum(counts) < 60


def test_views_of_a_batch():
    batch = collate_pairs([sample(0), sample(1)])
    views = Strategy("full").views(batch, torch.Generator().manual_seed(0))
    assert all(v.image0.shape == batch.image0.shape for v in views)
    assert views[3].meta[1]["augment"][0]["name"] == "rotation"


def test_invalid_records():
    with pytest.raises(UserError, match="unknown augmentation record"):
        replay(sample(), [{"name": "shear"}])
    with pytest.raises(UserError, match="unknown fields"):
        replay(sample(), [{"name": "mirror", "axis": "horizontal", "angle": 3}])


def test_uint8_image_pairs_stay_uint8():
    s = sample(flow=False)
    s = s.replace(image0=s.image0.to(torch.uint8), image1=s.image1.to(torch.uint8))
    views = Strategy("full").views(s, torch.Generator().manual_seed(3))
    assert all(v.image0.dtype == torch.uint8 and v.image1.dtype == torch.uint8 for v in views)
    assert torch.equal(views[2].image0, s.image0.flip(-1))
