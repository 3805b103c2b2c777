"""Epipolar refinement on dense flow: from a perturbed start it recovers the exact rotation and translation
direction of rigid flow (to the Gauss-Newton convergence floor), keeps the start's translation length,
resists moving-object outliers, and leaves degenerate cases at the start."""

import math

import torch

from cuvo.geometry.so3 import so3_exp
from cuvo.vo.refine import refine_pose

H, W = 112, 160
K = torch.tensor([80.0, 80.0, 80.0, 56.0], dtype=torch.float64)


def _pose(rotvec, t):
    T = torch.eye(4, dtype=torch.float64)
    T[:3, :3] = so3_exp(torch.tensor(rotvec, dtype=torch.float64))
    T[:3, 3] = torch.tensor(t, dtype=torch.float64)
    return T


def _rigid_flow(T_c0_c1, seed=0):
    """Exact flow of a random-depth scene seen from camera 0 and camera 1 (X0 = R X1 + t)."""
    g = torch.Generator().manual_seed(seed)
    depth = torch.exp(torch.rand(H, W, generator=g, dtype=torch.float64) * math.log(30.0 / 3.0)) * 3.0
    fx, fy, cx, cy = K
    ys, xs = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
    X0 = torch.stack([(xs - cx) / fx * depth, (ys - cy) / fy * depth, depth], -1)
    R, t = T_c0_c1[:3, :3], T_c0_c1[:3, 3]
    X1 = (X0 - t) @ R  # R^T (X0 - t), row vectors
    u1 = fx * X1[..., 0] / X1[..., 2] + cx
    v1 = fy * X1[..., 1] / X1[..., 2] + cy
    return torch.stack([u1 - xs, v1 - ys]).float()


def _errors(T, T_true):
    dR = T[:3, :3].T @ T_true[:3, :3]
    rot = math.degrees(math.acos(max(-1.0, min(1.0, (float(torch.trace(dR)) - 1) / 2))))
    a, b = T[:3, 3], T_true[:3, 3]
    direction = math.degrees(math.acos(max(-1.0, min(1.0, float(a @ b / (a.norm() * b.norm()))))))
    return rot, direction


def test_recovers_exact_pose_from_a_perturbed_start():
    T_true = _pose([0.01, -0.05, 0.005], [0.1, -0.02, 1.0])
    flow = _rigid_flow(T_true)
    start = _pose([0.03, -0.02, -0.01], [0.35, 0.1, 1.0])  # ~2.1 deg rotation and ~18 deg direction error
    rot0, dir0 = _errors(start, T_true)
    assert rot0 > 1.5 and dir0 > 15
    refined = refine_pose(start, flow, K)
    rot, direction = _errors(refined, T_true)
    # float32 flow limits the correspondences to ~1e-5 px, i.e. ~1e-4 deg at this baseline
    assert rot < 1e-3 and direction < 1e-2
    assert float(refined[:3, 3].norm()) == float(start[:3, 3].norm())


def test_moving_object_outliers_are_down_weighted():
    T_true = _pose([0.0, 0.04, 0.0], [-0.05, 0.0, 1.0])
    flow = _rigid_flow(T_true, seed=1)
    outlier = flow.clone()
    outlier[:, 20:70, 30:90] += torch.tensor([6.0, -2.0]).view(2, 1, 1)  # a box moving on its own: ~19 % of pixels
    start = _pose([0.01, 0.02, 0.01], [0.2, 0.05, 1.0])
    rot0, dir0 = _errors(start, T_true)
    rot, direction = _errors(refine_pose(start, outlier, K), T_true)
    assert rot < 0.05 and direction < 0.5 < dir0
    # zero confidence on the box removes it entirely: back to the exact solution
    weights = torch.ones(H, W)
    weights[20:70, 30:90] = 0.0
    rot, direction = _errors(refine_pose(start, outlier, K, weights=weights), T_true)
    assert rot < 1e-3 and direction < 1e-2


def test_degenerate_inputs_return_the_start():
    start = _pose([0.01, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert torch.equal(refine_pose(start, torch.zeros(2, H, W), K), start)  # no translation: nothing to fit
    start = _pose([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    assert torch.equal(refine_pose(start, torch.zeros(2, H, W), K), start)  # zero flow already fits exactly
    input_copy = start.clone()
    refine_pose(start, _rigid_flow(_pose([0, 0.02, 0], [0, 0, 1.0])), K)
    assert torch.equal(start, input_copy)  # the caller's pose is not modified
