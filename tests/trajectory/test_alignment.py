"""Alignment: Umeyama SE(3)/Sim(3), origin (+ scale), TartanVO's Horn variant, per-frame GT scale."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuvo.geometry import so3_exp
from cuvo.trajectory import (
    AlignmentError,
    Trajectory,
    align_horn_tartanvo,
    align_origin,
    align_se3,
    align_sim3,
    rescale_per_frame,
    tartanvo_scale,
    umeyama,
)


def rot(v):
    return so3_exp(torch.tensor(v, dtype=torch.float64)).numpy()


def random_traj(n=50, seed=0):
    rng = np.random.default_rng(seed)
    R = so3_exp(torch.from_numpy(rng.normal(scale=0.3, size=(n, 3)))).numpy()
    p = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    return Trajectory.from_positions_rotations(np.arange(n, dtype=float), p, R)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    st.lists(st.floats(-100, 100), min_size=3, max_size=3),
    st.floats(0.01, 100),
    st.integers(0, 1000),
)
def test_umeyama_recovers_an_exact_similarity(rv, t, s, seed):
    gt = random_traj(30, seed)
    R = rot(rv)
    # est = inverse similarity of gt, so that aligning est recovers gt
    est = gt.sim3_transformed(R.T, -R.T @ np.asarray(t) / s, 1.0 / s)
    al = align_sim3(est, gt)
    assert al.scale == pytest.approx(s, rel=1e-9)
    np.testing.assert_allclose(al.apply(est).T_w_c, gt.T_w_c, atol=1e-7 * max(1.0, s))
    rigid = gt.transformed(np.block([[R, np.asarray(t)[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    al2 = align_se3(rigid, gt)
    assert al2.scale == 1.0
    np.testing.assert_allclose(al2.apply(rigid).positions, gt.positions, atol=1e-7)


def test_umeyama_handles_reflection_case():
    x = np.random.default_rng(3).normal(size=(20, 3))
    y = x * np.array([1.0, 1.0, -1.0])  # a mirror image: best proper rotation, det = +1
    R, _, _ = umeyama(x, y)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_origin_alignment():
    gt = random_traj(20, 1)
    M = np.eye(4)
    M[:3, :3] = rot([0.3, 0.2, -1.0])
    M[:3, 3] = [5, -2, 1]
    est = gt.transformed(M).scaled(0.5)
    al = align_origin(est, gt)
    out = al.apply(est)
    np.testing.assert_allclose(out.T_w_c[0], gt.T_w_c[0], atol=1e-12)
    scaled = align_origin(est, gt, with_scale=True)
    assert scaled.scale == pytest.approx(2.0, rel=1e-12)
    np.testing.assert_allclose(scaled.apply(est).T_w_c, gt.T_w_c, atol=1e-9)


def test_horn_tartanvo_scale_differs_from_umeyama_on_noisy_data():
    gt = random_traj(60, 2)
    noisy = gt.scaled(0.37)
    rng = np.random.default_rng(5)
    T = noisy.T_w_c.copy()
    T[:, :3, 3] += rng.normal(scale=0.2, size=(60, 3))
    est = Trajectory(noisy.timestamps, T)
    horn = align_horn_tartanvo(est, gt)
    sim = align_sim3(est, gt)
    np.testing.assert_allclose(horn.rotation, sim.rotation, atol=1e-12)
    ec = est.positions - est.positions.mean(0)
    gc = gt.positions - gt.positions.mean(0)
    expected = (gc * gc).sum() / (ec * (gc @ horn.rotation)).sum()
    assert horn.scale == pytest.approx(expected, rel=1e-12)
    assert horn.scale > sim.scale  # least squares of gt onto est, inverted: larger than Umeyama's
    # exact data: both scales coincide
    assert align_horn_tartanvo(gt.scaled(0.5), gt).scale == pytest.approx(2.0, rel=1e-9)


def test_rescale_per_frame_gives_gt_step_lengths():
    gt = random_traj(30, 4)
    est = random_traj(30, 7).scaled(0.1)
    out = rescale_per_frame(est, gt)
    m_out = out.relative_motions()
    m_est = est.relative_motions()
    np.testing.assert_allclose(np.linalg.norm(m_out[:, :3, 3], axis=1),
                               np.linalg.norm(gt.relative_motions()[:, :3, 3], axis=1), rtol=1e-10)
    np.testing.assert_allclose(m_out[:, :3, :3], m_est[:, :3, :3], atol=1e-10)  # rotations unchanged
    cos = (m_out[:, :3, 3] * m_est[:, :3, 3]).sum(1) / (
        np.linalg.norm(m_out[:, :3, 3], axis=1) * np.linalg.norm(m_est[:, :3, 3], axis=1))
    np.testing.assert_allclose(cos, 1.0, atol=1e-10)  # directions unchanged
    np.testing.assert_array_equal(out.T_w_c[0], est.T_w_c[0])


def test_tartanvo_scale_is_mean_step_ratio():
    gt = random_traj(30, 4)
    est = gt.scaled(0.25)
    assert tartanvo_scale(est, gt) == pytest.approx(4.0, rel=1e-12)


def test_degenerate_inputs():
    still = Trajectory(np.arange(5.0), np.repeat(np.eye(4)[None], 5, axis=0))
    moving = random_traj(5)
    with pytest.raises(AlignmentError, match="identical"):
        align_sim3(still, moving)
    with pytest.raises(AlignmentError):
        tartanvo_scale(moving, still)
    with pytest.raises(ValueError, match="matched"):
        align_se3(moving, random_traj(6))
