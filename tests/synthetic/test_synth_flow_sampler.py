"""Stage-1 flow-only sampler: exact rigid flow, deterministic items, motion statistics, DataLoader use."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cuvo.data.sample import collate_pairs
from cuvo.synthetic import FlowSampler, sample_motion
from cuvo.geometry import in_view, rigid_flow


@pytest.mark.parametrize("motion", ["tartanair", "kitti", "highway", "handheld", "mixed"])
def test_items_are_exact_rigid_flow(motion):
    sampler = FlowSampler(size=(448, 640), length=50, seed=3, motion=motion,
                          focal_range=None if motion in ("tartanair", "kitti") else (0.7, 3.0))
    layouts = set()
    for i in range(5):
        s = sampler[i]
        assert s.image0 is None and s.image1 is None
        assert s.flow.shape == (2, 448, 640) and s.flow.dtype == torch.float32
        assert s.valid.shape == (448, 640) and s.valid.dtype == torch.bool
        assert s.T_c0_c1.dtype == torch.float64 and s.intrinsics.dtype == torch.float64
        flow, front = rigid_flow(s.depth0[None].double(), s.T_c0_c1[None], s.intrinsics[None])
        valid = front & in_view(flow)
        err = (flow[0] - s.flow.double()).abs().amax(0)
        assert err[s.valid].max() < 2e-3
        assert (valid[0] == s.valid).float().mean() > 0.9999
        assert s.valid.float().mean() > 0.2
        assert float(s.depth0.min()) > 0.05 and float(s.depth0.max()) <= 1000.0
        layouts.add(s.meta["layout"])
    assert len(layouts) >= 2


def test_deterministic_per_index_and_seed():
    a = FlowSampler(size=(64, 96), length=10, seed=1)
    b = FlowSampler(size=(64, 96), length=10, seed=1)
    c = FlowSampler(size=(64, 96), length=10, seed=2)
    for i in (7, 0, 7):  # any order
        assert torch.equal(a[i].flow, b[i].flow) and torch.equal(a[i].T_c0_c1, b[i].T_c0_c1)
    assert not torch.equal(a[3].flow, c[3].flow)
    assert not torch.equal(a[3].flow, a[4].flow)
    assert torch.equal(a[-1].flow, a[9].flow)
    with pytest.raises(IndexError):
        a[10]


def test_motion_distributions():
    rng = np.random.default_rng(0)
    T = np.stack([sample_motion(rng, "tartanair") for _ in range(3000)])
    t = T[:, :3, 3]
    rot = np.degrees(np.arccos(np.clip((np.trace(T[:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert np.linalg.norm(t, axis=1).max() <= 0.3 + 1e-12
    assert t[:, 2].mean() > 0.05, "forward bias"
    assert (t[:, 0] < 0).mean() > 0.2 and (t[:, 2] < 0).mean() > 0.05, "any direction"
    assert 0.5 < np.std(t, axis=0).mean() / 0.13 * 1.3 < 1.5  # comparable to TartanVO's pose_std 0.13 m
    assert rot.max() < 9 and 1.0 < np.median(rot) < 3.0
    K = np.stack([sample_motion(rng, "kitti") for _ in range(2000)])
    assert (K[:, 2, 3] >= 0.5).all() and (K[:, 2, 3] <= 1.5).all()
    yaw = np.degrees(np.arctan2(K[:, 0, 2], K[:, 2, 2]))
    assert np.abs(yaw).max() <= 6.0 + 1e-9 and np.abs(K[:, :2, 3]).mean() < 0.05
    D = np.stack([sample_motion(rng, "driving") for _ in range(4000)])
    yaw = np.arctan2(D[:, 0, 2], D[:, 2, 2])
    turning = np.abs(yaw) > np.radians(7.5)  # beyond 5 sigma of the straight half: the U(-15, 15) deg half
    assert np.abs(yaw).max() <= np.radians(15) + 1e-9
    assert 0.2 < turning.mean() < 0.3  # half of the pairs turn, half of those by more than 7.5 deg
    # a car's chord: the lateral step follows half the yaw, up to the N(0, 0.03) m slip
    slip = D[:, 0, 3] - D[:, 2, 3] * np.sin(yaw / 2)
    assert abs(slip.std() - 0.03) < 0.003 and np.corrcoef(D[turning, 0, 3], yaw[turning])[0, 1] > 0.9
    with pytest.raises(ValueError):
        sample_motion(rng, "drone")


def test_highway_and_handheld_motions():
    rng = np.random.default_rng(1)
    H = np.stack([sample_motion(rng, "highway") for _ in range(4000)])
    assert H[:, 2, 3].min() >= 1.0 and H[:, 2, 3].max() <= 3.0  # 1-3 m forward per frame
    yaw = np.arctan2(H[:, 0, 2], H[:, 2, 2])
    # the yaw read back from R mixes in a little of the N(0, 0.3 deg) pitch and roll (second order: < 0.01 deg)
    assert np.abs(yaw).max() <= np.radians(5.01) and abs(np.degrees(yaw.std()) - 2.0) < 0.15
    slip = H[:, 0, 3] - H[:, 2, 3] * np.sin(yaw / 2)  # the chord turns by half the yaw
    assert abs(slip.std() - 0.03) < 0.003
    D = np.stack([sample_motion(rng, "handheld") for _ in range(4000)])
    angle = np.degrees(np.arccos(np.clip((np.trace(D[:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1)))
    step = np.linalg.norm(D[:, :3, 3], axis=1)
    assert step.min() >= 0.005 - 1e-12 and step.max() <= 0.4 + 1e-12
    # log-uniform length: the median is the geometric mean of the bounds
    assert abs(np.median(step) - np.sqrt(0.005 * 0.4)) < 0.01
    # rotation-dominant: a rotation vector of N(0, 4 deg) per axis has a median angle of ~1.54 * 4 deg
    assert 5.5 < np.median(angle) < 6.8 and angle.max() <= np.sqrt(3) * 15 + 1e-6


def test_mixed_motion_shares_and_focal_range():
    sampler = FlowSampler(size=(28, 40), length=600, seed=5, motion="mixed", focal_range=(0.7, 3.0))
    rng_items = [sampler.rng(i) for i in range(600)]
    from cuvo.synthetic.flow_sampler import MIXED, pick_motion, sample_intrinsics

    kinds = [pick_motion(r, "mixed") for r in rng_items]
    for name, share in MIXED.items():  # binomial: 3 sigma of 600 draws is < 0.06
        assert abs(kinds.count(name) / 600 - share) < 0.06
    assert [sampler[i].meta["motion"] for i in range(20)] == kinds[:20]
    # focal lengths: log-uniform in [0.7, 3.0] * W/2, so KITTI's 2.67 after the paper's crop is covered
    rng = np.random.default_rng(0)
    f = np.array([sample_intrinsics(rng, 112, 160, (0.7, 3.0))[0] for _ in range(4000)]) / 80
    assert f.min() >= 0.7 and f.max() <= 3.0 and abs(np.median(f) - np.sqrt(0.7 * 3.0)) < 0.05
    # no focal_range: the earlier U(0.7, 1.5) draw, the same numbers as before the option existed
    a, b = np.random.default_rng(9), np.random.default_rng(9)
    assert np.array_equal(sample_intrinsics(a, 112, 160), sample_intrinsics(b, 112, 160, None))
    assert pick_motion(np.random.default_rng(0), "kitti") == "kitti"
    with pytest.raises(ValueError):
        FlowSampler(size=(28, 40), length=2, focal_range=(0.0, 1.0))


def test_dataloader_batches_and_occlusion_option():
    sampler = FlowSampler(size=(48, 64), length=6, seed=0, occlusion=True)
    loader = torch.utils.data.DataLoader(sampler, batch_size=3, collate_fn=collate_pairs)
    batches = list(loader)
    assert len(batches) == 2
    b = batches[0]
    assert b.image0 is None and b.flow.shape == (3, 2, 48, 64) and b.T_c0_c1.shape == (3, 4, 4)
    plain = FlowSampler(size=(48, 64), length=6, seed=0)
    for i in range(6):
        assert (sampler[i].valid <= plain[i].valid).all(), "occlusion only removes valid pixels"
    with pytest.raises(ValueError):
        FlowSampler(motion="rocket")
