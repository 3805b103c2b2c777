"""Property tests for SO(3)/SE(3), quaternions and frames (docs/design.md §2)."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cuvo.geometry import (
    compose_motions,
    cv_to_ned_transform,
    matrix_to_quaternion_wxyz,
    matrix_to_quaternion_xyzw,
    ned_to_cv_transform,
    pose6_to_transform,
    quaternion_wxyz_to_matrix,
    quaternion_xyzw_to_matrix,
    relative_motions,
    rotation_angle,
    se3_exp,
    se3_inverse,
    se3_log,
    so3_exp,
    so3_log,
    transform_to_pose6,
)

finite = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite)


def _rotvec(axis, angle, dtype=torch.float64):
    a = torch.tensor(axis, dtype=torch.float64)
    n = a.norm()
    if n < 1e-3:
        a, n = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), torch.tensor(1.0, dtype=torch.float64)
    return (a / n * angle).to(dtype)


@settings(max_examples=200, deadline=None)
@given(axis=vec3, angle=st.floats(0.0, math.pi - 1e-6))
def test_so3_log_exp_roundtrip_float64(axis, angle):
    r = _rotvec(axis, angle)
    back = so3_log(so3_exp(r))
    assert torch.allclose(back, r, atol=1e-9, rtol=0)


@settings(max_examples=100, deadline=None)
@given(axis=vec3, angle=st.floats(0.0, math.pi - 1e-3))
def test_so3_roundtrip_float32(axis, angle):
    r = _rotvec(axis, angle, torch.float32)
    back = so3_log(so3_exp(r))
    assert torch.allclose(back, r, atol=2e-5, rtol=0)


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-12), (torch.float32, 1e-6)])
@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 1e-4, 1e-2])
def test_so3_exp_matches_scipy_near_zero(angle, dtype, tol):
    r = torch.tensor([0.3, -0.5, 0.81], dtype=torch.float64)
    r = r / r.norm() * angle
    expected = torch.from_numpy(Rotation.from_rotvec(r.numpy()).as_matrix())
    assert (so3_exp(r.to(dtype)).double() - expected).abs().max() < tol
    assert (so3_log(expected.to(dtype)).double() - r).abs().max() < tol * 10


@pytest.mark.parametrize("eps", [0.0, 1e-9, 1e-6, 1e-3])
def test_so3_log_near_pi(eps):
    axis = torch.tensor([1.0, 2.0, -2.0], dtype=torch.float64) / 3
    r = axis * (math.pi - eps)
    back = so3_log(so3_exp(r))
    if eps == 0.0:  # at exactly pi, r and -r are the same rotation
        assert torch.allclose(back.abs(), r.abs(), atol=1e-7)
    else:
        assert torch.allclose(back, r, atol=1e-7)
    assert abs(rotation_angle(so3_exp(r)).item() - (math.pi - eps)) < 1e-7


def test_rotation_matches_scipy_random():
    rng = np.random.default_rng(0)
    rv = rng.normal(size=(500, 3)) * 1.2
    expected = Rotation.from_rotvec(rv).as_matrix()
    assert np.abs(so3_exp(torch.from_numpy(rv)).numpy() - expected).max() < 1e-12
    q_xyzw = Rotation.from_rotvec(rv).as_quat()
    q_xyzw *= np.sign(q_xyzw[:, 3:])
    ours = matrix_to_quaternion_xyzw(torch.from_numpy(expected)).numpy()
    assert np.abs(ours - q_xyzw).max() < 1e-12
    assert np.abs(quaternion_xyzw_to_matrix(torch.from_numpy(q_xyzw)).numpy() - expected).max() < 1e-12
    q_wxyz = np.concatenate([q_xyzw[:, 3:], q_xyzw[:, :3]], 1)
    assert np.abs(quaternion_wxyz_to_matrix(torch.from_numpy(q_wxyz)).numpy() - expected).max() < 1e-12
    assert np.abs(matrix_to_quaternion_wxyz(torch.from_numpy(expected)).numpy() - q_wxyz).max() < 1e-12


@settings(max_examples=100, deadline=None)
@given(t=vec3, axis=vec3, angle=st.floats(0.0, 3.1))
def test_se3_inverse_and_log(t, axis, angle):
    xi = torch.cat([torch.tensor(t, dtype=torch.float64) * 5, _rotvec(axis, angle)])
    T = se3_exp(xi)
    eye = torch.eye(4, dtype=torch.float64)
    assert torch.allclose(T @ se3_inverse(T), eye, atol=1e-12)
    assert torch.allclose(se3_inverse(T) @ T, eye, atol=1e-12)
    assert torch.allclose(se3_exp(se3_log(T)), T, atol=1e-10)
    assert torch.allclose(se3_log(T), xi, atol=1e-8)


def test_se3_exp_small_angle_float32():
    xi = torch.tensor([[0.1, -0.2, 0.3, 1e-8, 0.0, 0.0]], dtype=torch.float32)
    T = se3_exp(xi)
    assert torch.allclose(T[0, :3, 3], xi[0, :3], atol=1e-6)
    assert torch.allclose(se3_log(T), xi, atol=1e-6)


def test_pose6_roundtrip_and_batched_shapes():
    p = torch.randn(4, 5, 6, dtype=torch.float64) * 0.5
    T = pose6_to_transform(p)
    assert T.shape == (4, 5, 4, 4)
    assert torch.allclose(transform_to_pose6(T), p, atol=1e-12)


def test_relative_and_compose_are_inverse():
    g = torch.Generator().manual_seed(1)
    T_w_c = pose6_to_transform(torch.randn(20, 6, generator=g, dtype=torch.float64))
    motions = relative_motions(T_w_c)
    back = compose_motions(motions, T_w_c[0])
    assert torch.allclose(back, T_w_c, atol=1e-12)
    # T_c0_c1 = inv(T_w_c0) @ T_w_c1
    assert torch.allclose(motions[0], se3_inverse(T_w_c[0]) @ T_w_c[1], atol=1e-14)
    assert relative_motions(T_w_c, delta=3).shape == (17, 4, 4)


@settings(max_examples=50, deadline=None)
@given(t=vec3, axis=vec3, angle=st.floats(0.0, 3.1))
def test_ned_round_trip(t, axis, angle):
    T = se3_exp(torch.cat([torch.tensor(t, dtype=torch.float64), _rotvec(axis, angle)]))
    assert torch.allclose(cv_to_ned_transform(ned_to_cv_transform(T)), T, atol=1e-14)


def test_ned_forward_is_cv_z():
    # moving forward in NED (+x) is moving along +z in OpenCV; NED "down" (+z) is OpenCV +y
    T_ned = torch.eye(4, dtype=torch.float64)
    T_ned[:3, 3] = torch.tensor([2.0, 3.0, 5.0])  # forward 2, right 3, down 5
    T_cv = ned_to_cv_transform(T_ned)
    assert T_cv[:3, 3].tolist() == [3.0, 5.0, 2.0]
    # a yaw to the right (about NED z, down) is a rotation about OpenCV +y
    R_ned = so3_exp(torch.tensor([0.0, 0.0, 0.3], dtype=torch.float64))
    T_ned = torch.eye(4, dtype=torch.float64)
    T_ned[:3, :3] = R_ned
    assert torch.allclose(so3_log(ned_to_cv_transform(T_ned)[:3, :3]), torch.tensor([0.0, 0.3, 0.0], dtype=torch.float64))
