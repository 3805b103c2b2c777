"""The plain-tensor core: motion maps (exact in float64), flow / intrinsics maps, identities, errors."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuvo.augment import functional as fn
from cuvo.augment import mirror_flow, mirror_intrinsics, mirror_motion, reverse_motion, rotate_motion
from .scene import mirrored_pose, rolled_pose
from cuvo.errors import UserError
from cuvo.geometry import pose6_to_transform, se3_inverse, transform_to_pose6

EXACT = 1e-9


def random_motions(n: int, seed: int = 0, rot_scale: float = 0.5, t_scale: float = 1.0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    pose = torch.cat([t_scale * torch.randn(n, 3, generator=g, dtype=torch.float64),
                      rot_scale * torch.randn(n, 3, generator=g, dtype=torch.float64)], dim=1)
    return pose6_to_transform(pose)


def random_world_poses(n: int, seed: int = 1) -> torch.Tensor:
    return random_motions(n, seed, rot_scale=1.5, t_scale=5.0)


motion_floats = st.floats(-2.0, 2.0, allow_nan=False)


@st.composite
def motions(draw):
    values = [draw(motion_floats) for _ in range(6)]
    return pose6_to_transform(torch.tensor([values], dtype=torch.float64))


# ------------------------------------------------------------------------------------------ motion maps


@pytest.mark.parametrize("axis", ["horizontal", "vertical"])
def test_mirror_motion_is_the_motion_of_the_mirrored_cameras(axis):
    """Mirrored camera frames X' = M X: T_w_c' = T_w_c M, so T_c0'_c1' = M T M — and it is a proper motion."""
    T_w_c0, T_w_c1 = random_world_poses(8, 1), random_world_poses(8, 2)
    T = se3_inverse(T_w_c0) @ T_w_c1
    expected = torch.linalg.inv(mirrored_pose(T_w_c0, axis)) @ mirrored_pose(T_w_c1, axis)
    got = mirror_motion(T, axis)
    assert torch.allclose(got, expected, atol=EXACT, rtol=0)
    assert torch.allclose(torch.linalg.det(got[:, :3, :3]), torch.ones(8, dtype=torch.float64), atol=1e-12)


@pytest.mark.parametrize(
    "axis, t_sign, r_sign", [("horizontal", (-1, 1, 1), (1, -1, -1)), ("vertical", (1, -1, 1), (-1, 1, -1))]
)
def test_mirror_motion_signs_match_design_table(axis, t_sign, r_sign):
    T = random_motions(16, 3)
    pose, mirrored = transform_to_pose6(T), transform_to_pose6(mirror_motion(T, axis))
    sign = torch.tensor(t_sign + r_sign, dtype=torch.float64)
    assert torch.allclose(mirrored, pose * sign, atol=EXACT, rtol=0)


def test_rotate_motion_is_the_motion_of_the_rolled_cameras():
    T_w_c0, T_w_c1 = random_world_poses(8, 4), random_world_poses(8, 5)
    T = se3_inverse(T_w_c0) @ T_w_c1
    for theta in (0.3, -1.2, math.pi / 2, 3.0):
        expected = torch.linalg.inv(rolled_pose(T_w_c0, theta)) @ rolled_pose(T_w_c1, theta)
        assert torch.allclose(rotate_motion(T, theta), expected, atol=EXACT, rtol=0)


def test_rotate_motion_acts_on_t_and_r_by_the_roll():
    T = random_motions(6, 6)
    theta = torch.linspace(-3, 3, 6, dtype=torch.float64)
    Q = fn.roll_matrix(theta)
    pose, rotated = transform_to_pose6(T), transform_to_pose6(rotate_motion(T, theta))
    assert torch.allclose(rotated[:, :3], (Q @ pose[:, :3, None])[..., 0], atol=EXACT, rtol=0)
    assert torch.allclose(rotated[:, 3:], (Q @ pose[:, 3:, None])[..., 0], atol=EXACT, rtol=0)


def test_roll_sign_convention():
    """Positive theta turns the picture counter-clockwise as displayed: a camera moving right (scene flows
    left) seen through a picture turned by +90° moves up (scene flows down)."""
    T = pose6_to_transform(torch.tensor([[1.0, 0, 0, 0, 0, 0]], dtype=torch.float64))
    t = rotate_motion(T, math.pi / 2)[0, :3, 3]
    assert torch.allclose(t, torch.tensor([0.0, -1.0, 0.0], dtype=torch.float64), atol=1e-12)


def test_reverse_motion_modes():
    T = random_motions(10, 7)
    exact = reverse_motion(T, "exact")
    assert torch.allclose(exact @ T, torch.eye(4, dtype=torch.float64).expand(10, 4, 4), atol=EXACT, rtol=0)
    paper = reverse_motion(T, "paper")
    assert torch.allclose(transform_to_pose6(paper), -transform_to_pose6(T), atol=EXACT, rtol=0)
    # same rotation, translation -t instead of -R^T t
    assert torch.allclose(paper[:, :3, :3], exact[:, :3, :3], atol=EXACT, rtol=0)
    assert torch.allclose(paper[:, :3, 3], -T[:, :3, 3], atol=EXACT, rtol=0)
    with pytest.raises(UserError, match="reversal mode"):
        reverse_motion(T, "approx")


@settings(max_examples=40, deadline=None)
@given(motions(), st.floats(-6.3, 6.3, allow_nan=False))
def test_identities_on_motions(T, theta):
    for axis in ("horizontal", "vertical"):
        assert torch.allclose(mirror_motion(mirror_motion(T, axis), axis), T, atol=EXACT, rtol=0)
    assert torch.allclose(reverse_motion(reverse_motion(T, "exact"), "exact"), T, atol=EXACT, rtol=0)
    assert torch.allclose(rotate_motion(rotate_motion(T, theta), -theta), T, atol=EXACT, rtol=0)
    # rotations compose: theta then 0.5 = theta + 0.5
    assert torch.allclose(rotate_motion(rotate_motion(T, theta), 0.5), rotate_motion(T, theta + 0.5), atol=EXACT)
    # a half turn is both mirrors
    both = mirror_motion(mirror_motion(T, "horizontal"), "vertical")
    assert torch.allclose(rotate_motion(T, math.pi), both, atol=EXACT, rtol=0)


def test_motion_shape_errors():
    with pytest.raises(UserError, match=r"\(B,4,4\)"):
        mirror_motion(torch.eye(4, dtype=torch.float64), "horizontal")
    with pytest.raises(UserError, match="axis"):
        mirror_motion(torch.eye(4, dtype=torch.float64)[None], "diagonal")
    with pytest.raises(UserError, match="angles"):
        rotate_motion(torch.eye(4, dtype=torch.float64).expand(3, 4, 4), torch.zeros(2))


# ---------------------------------------------------------------------------------- flow and intrinsics


def test_mirror_flow_definition():
    g = torch.Generator().manual_seed(0)
    flow = torch.randn(2, 2, 5, 7, generator=g)
    H, W = 5, 7
    h = mirror_flow(flow, "horizontal")
    v = mirror_flow(flow, "vertical")
    for y in range(H):
        for x in range(W):
            assert torch.equal(h[:, :, y, W - 1 - x], torch.stack([-flow[:, 0, y, x], flow[:, 1, y, x]], 1))
            assert torch.equal(v[:, :, H - 1 - y, x], torch.stack([flow[:, 0, y, x], -flow[:, 1, y, x]], 1))
    assert torch.equal(mirror_flow(h, "horizontal"), flow)
    with pytest.raises(UserError, match=r"\(B,2,H,W\)"):
        mirror_flow(flow[0], "horizontal")


def test_mirror_intrinsics_definition():
    K = torch.tensor([[320.0, 310.0, 300.0, 200.0], [100.0, 100.0, 79.5, 59.5]], dtype=torch.float64)
    h = mirror_intrinsics(K, (480, 640), "horizontal")
    v = mirror_intrinsics(K, (480, 640), "vertical")
    assert torch.equal(h[:, [0, 1, 3]], K[:, [0, 1, 3]]) and torch.equal(h[:, 2], 639 - K[:, 2])
    assert torch.equal(v[:, [0, 1, 2]], K[:, [0, 1, 2]]) and torch.equal(v[:, 3], 479 - K[:, 3])
    assert torch.equal(mirror_intrinsics(h, (480, 640), "horizontal"), K)
    with pytest.raises(UserError, match=r"\(B,4\)"):
        mirror_intrinsics(K[0], (480, 640), "horizontal")


def test_mirror_projects_consistently():
    """A point projected by the mirrored camera lands on the mirrored pixel."""
    K = torch.tensor([[300.0, 280.0, 310.2, 190.7]], dtype=torch.float64)
    X = torch.tensor([[0.7, -0.4, 3.0]], dtype=torch.float64)
    H, W = 400, 640
    fx, fy, cx, cy = K[0]
    u, v = fx * X[0, 0] / X[0, 2] + cx, fy * X[0, 1] / X[0, 2] + cy
    for axis, Xm, expected in (
        ("horizontal", X * torch.tensor([-1.0, 1, 1], dtype=torch.float64), (W - 1 - u, v)),
        ("vertical", X * torch.tensor([1.0, -1, 1], dtype=torch.float64), (u, H - 1 - v)),
    ):
        Km = mirror_intrinsics(K, (H, W), axis)[0]
        um = Km[0] * Xm[0, 0] / Xm[0, 2] + Km[2]
        vm = Km[1] * Xm[0, 1] / Xm[0, 2] + Km[3]
        assert abs(float(um - expected[0])) < 1e-9 and abs(float(vm - expected[1])) < 1e-9


def test_mirror_intrinsics_layer_flips_and_negates():
    layer = torch.randn(1, 2, 4, 6)
    h = fn.mirror_intrinsics_layer(layer, "horizontal")
    assert torch.equal(h[:, 0], -layer[:, 0].flip(-1)) and torch.equal(h[:, 1], layer[:, 1].flip(-1))
    v = fn.mirror_intrinsics_layer(layer, "vertical")
    assert torch.equal(v[:, 0], layer[:, 0].flip(-2)) and torch.equal(v[:, 1], -layer[:, 1].flip(-2))


def test_tartanvo_layer_matches_pose_inputs():
    from cuvo.models.pose.inputs import intrinsics_layer

    K = torch.tensor([[320.0, 320.0, 320.0, 224.0], [250.0, 250.0, 301.3, 210.9]], dtype=torch.float64)
    ours = fn.tartanvo_layer(K, (448, 640), (112, 160))
    assert torch.allclose(ours, intrinsics_layer(K, (448, 640)), atol=1e-6)


def test_affine_intrinsics_rejects_non_square_pixels():
    A = torch.tensor([[[0.0, 1.0, 0.0], [-1.0, 0.0, 100.0]]], dtype=torch.float64)  # a quarter turn
    with pytest.raises(UserError, match="square pixels"):
        fn.affine_intrinsics(torch.tensor([[300.0, 200.0, 50.0, 50.0]], dtype=torch.float64), A)
    K = fn.affine_intrinsics(torch.tensor([[300.0, 300.0, 50.0, 40.0]], dtype=torch.float64), A)
    assert torch.allclose(K, torch.tensor([[300.0, 300.0, 40.0, 50.0]], dtype=torch.float64))
    with pytest.raises(UserError, match="reflects"):
        fn.affine_intrinsics(torch.tensor([[300.0, 300.0, 50.0, 40.0]], dtype=torch.float64),
                             torch.tensor([[[-1.0, 0, 99], [0, 1.0, 0]]], dtype=torch.float64))


def test_affine_roll_recovers_theta():
    from cuvo.augment.rotation import rotation_affine

    K = torch.tensor([[200.0, 200.0, 150.0, 100.0]], dtype=torch.float64)
    for theta in (0.2, -2.0, 3.0):
        A = rotation_affine((200, 300), theta, (100, 160)).A[None]
        assert abs(float(fn.affine_roll(K, A)[0]) - theta) < 1e-12


def test_warp_field_identity_and_validity():
    g = torch.Generator().manual_seed(3)
    field = torch.randn(1, 2, 9, 11, generator=g)
    valid = torch.rand(1, 9, 11, generator=g) > 0.2
    A = torch.tensor([[1.0, 0, 0], [0, 1.0, 0]], dtype=torch.float64)
    out, ok = fn.warp_field(field, A, (9, 11), valid)
    assert torch.equal(ok, valid)
    assert torch.allclose(out[ok.unsqueeze(1).expand_as(out)], field[valid.unsqueeze(1).expand_as(field)])
    # a half-pixel shift: interpolation needs both neighbours valid
    A = torch.tensor([[1.0, 0, -0.5], [0, 1.0, 0]], dtype=torch.float64)
    out, ok = fn.warp_field(field, A, (9, 10), valid)
    both = valid[..., :-1] & valid[..., 1:]
    assert torch.equal(ok, both)
    mean = 0.5 * (field[..., :-1] + field[..., 1:])
    assert torch.allclose(out[..., :10][ok.unsqueeze(1).expand(1, 2, 9, 10)], mean[both.unsqueeze(1).expand(1, 2, 9, 10)],
                          atol=1e-5)  # float32 sampling grid


def test_motion_boundaries_are_flagged_and_not_smeared():
    """A step in the flow: bilinear would blend the two sides; the edge blocks take the nearest value."""
    H, W = 12, 16
    flow = torch.zeros(1, 2, H, W)
    flow[:, 0, :, 8:] = 5.0
    flow[:, 0] += 0.01 * torch.arange(W)  # gentle slope elsewhere: not an edge
    edges = fn.motion_boundary_blocks(flow)
    # the block straddling the step and (conservatively) its direct neighbours; nothing else
    assert edges[0, :, 6:9].all() and not edges[0, :, :5].any() and not edges[0, :, 10:].any()
    A = torch.tensor([[1.0, 0, -0.5], [0, 1.0, 0]], dtype=torch.float64)  # sample half-way between pixels
    out, ok = fn.warp_field(flow, A, (H, W - 1), None, edges, edge_policy="nearest")
    u = out[0, 0]
    assert ok.all()
    # no output value lies strictly between the two sides of the step
    assert not ((u > 0.2) & (u < 4.9)).any()
    _, ok_inv = fn.warp_field(flow, A, (H, W - 1), None, edges, edge_policy="invalid")
    assert not ok_inv[0, :, 7].any() and ok_inv[0, :, :5].all()


def test_smooth_curvature_is_not_an_edge_but_creases_are():
    H, W = 10, 40
    x = torch.arange(W, dtype=torch.float64)
    quadratic = (0.02 * (x - 5) ** 2).expand(H, W)  # strongly curved, bilinear errs by 0.0025 only
    crease = torch.where(x < 20.4, 0.1 * x, 2.04 + 0.6 * (x - 20.4)).expand(H, W)  # slope 0.1 -> 0.6
    assert not fn.motion_boundary_blocks(torch.stack([quadratic, quadratic])[None]).any()
    flagged = fn.motion_boundary_blocks(torch.stack([crease, crease])[None])[0]
    assert flagged[:, 20].all() and not flagged[:, :17].any() and not flagged[:, 24:].any()
