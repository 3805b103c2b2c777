"""The paper's NED matrices T_1..T_4 against our OpenCV-frame maps, in the network encoding: equal for the
mirrors and the rotation, an approximation for temporal reversal."""

from __future__ import annotations

import math

import torch

from cuvo.augment import functional as fn
from cuvo.augment import paper_matrices as pm
from cuvo.augment.rotation import rotation_affine
from cuvo.geometry import pose6_to_transform, so3_log
from cuvo.models.pose.encoding import POSE_STD, motion_to_encoding


def motions(n=64, seed=0, rot=0.3, trans=0.5):
    g = torch.Generator().manual_seed(seed)
    pose = torch.cat([trans * torch.randn(n, 3, generator=g, dtype=torch.float64),
                      rot * torch.randn(n, 3, generator=g, dtype=torch.float64)], 1)
    return pose6_to_transform(pose)


def test_constants():
    assert torch.equal(pm.T_1, -torch.eye(6, dtype=torch.float64))
    assert torch.equal(pm.M_1, -torch.eye(2, dtype=torch.float64))
    assert torch.equal(torch.diagonal(pm.T_3), torch.tensor([1.0, -1, 1, -1, 1, -1], dtype=torch.float64))
    assert torch.equal(torch.diagonal(pm.T_4), torch.tensor([1.0, 1, -1, -1, -1, 1], dtype=torch.float64))
    assert torch.equal(torch.diagonal(pm.M_3), torch.tensor([-1.0, 1], dtype=torch.float64))
    assert torch.equal(torch.diagonal(pm.M_4), torch.tensor([1.0, -1], dtype=torch.float64))
    assert torch.allclose(pm.T_2(0.0), torch.eye(6, dtype=torch.float64))


def test_mirrors_equal_T3_T4_in_the_encoding():
    T = motions()
    enc = motion_to_encoding(T)
    assert torch.allclose(motion_to_encoding(fn.mirror_motion(T, "horizontal")), enc @ pm.T_3.T, atol=1e-9)
    assert torch.allclose(motion_to_encoding(fn.mirror_motion(T, "vertical")), enc @ pm.T_4.T, atol=1e-9)
    assert torch.allclose(pm.apply_paper_matrix(pm.T_3, T), fn.mirror_motion(T, "horizontal"), atol=1e-9)


def test_rotation_equals_T2_in_the_encoding():
    T = motions()
    enc = motion_to_encoding(T)
    for theta in (0.4, -1.9, math.pi / 2, 3.0):
        assert torch.allclose(motion_to_encoding(fn.rotate_motion(T, theta)), enc @ pm.T_2(theta).T, atol=1e-9)


def test_flow_matrices():
    g = torch.Generator().manual_seed(1)
    flow = torch.randn(1, 2, 6, 9, generator=g, dtype=torch.float64)
    # M_3 / M_4 applied at the mirrored pixel
    h = torch.einsum("ij,bjhw->bihw", pm.M_3, flow).flip(-1)
    v = torch.einsum("ij,bjhw->bihw", pm.M_4, flow).flip(-2)
    assert torch.equal(fn.mirror_flow(flow, "horizontal"), h) and torch.equal(fn.mirror_flow(flow, "vertical"), v)
    assert torch.equal(fn.reverse_flow_paper(flow), torch.einsum("ij,bjhw->bihw", pm.M_1, flow))
    # M_2: the linear part of the rotation's pixel map (rotation times the crop-resize scale)
    geom = rotation_affine((448, 640), 0.7, (448, 640))
    assert torch.allclose(geom.A[:, :2], pm.M_2(0.7, geom.scale), atol=1e-12)


def test_reversal_T1_is_a_first_order_approximation():
    """`T_1 = -I_6` negates the 6-vector. In rotation it is exact (log Rᵀ = -log R); in translation the exact
    reversal is `-Rᵀ t`, so the paper's `-t` is off by `(I - Rᵀ) t`: at most angle · |t|, zero without rotation."""
    T = motions(rot=0.1)
    paper = motion_to_encoding(T) @ pm.T_1.T
    exact = motion_to_encoding(fn.reverse_motion(T, "exact"))
    assert torch.allclose(motion_to_encoding(fn.reverse_motion(T, "paper")), paper, atol=1e-9)
    assert torch.allclose(paper[:, 3:], exact[:, 3:], atol=1e-9)
    scale = POSE_STD[:3]
    diff = ((paper[:, :3] - exact[:, :3]) * scale).norm(dim=1)
    angle = so3_log(T[:, :3, :3]).norm(dim=1)
    t = T[:, :3, 3].norm(dim=1)
    assert bool((diff <= angle * t + 1e-12).all()) and float(diff.max()) > 1e-3
    pure = pose6_to_transform(torch.tensor([[0.3, -0.1, 1.0, 0, 0, 0]], dtype=torch.float64))
    assert torch.allclose(motion_to_encoding(pure) @ pm.T_1.T, motion_to_encoding(fn.reverse_motion(pure)), atol=1e-12)
