"""Stage-1 flow-only sampler: exact rigid flow, deterministic items, motion statistics, DataLoader use."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cuvo.data.sample import collate_pairs
from cuvo.synthetic import FlowSampler, sample_motion
from cuvo.geometry import in_view, rigid_flow


@pytest.mark.parametrize("motion", ["tartanair", "kitti"])
def test_items_are_exact_rigid_flow(motion):
    sampler = FlowSampler(size=(448, 640), length=50, seed=3, motion=motion)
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
