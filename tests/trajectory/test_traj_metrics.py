"""Metric definitions: ATE, RPE (frame delta, distance, TartanVO pairs) and the KITTI segments, each checked
against a plain loop written from the reference tool's definition."""

import numpy as np
import pytest
import torch

from cuvo.geometry import so3_exp
from cuvo.trajectory import Trajectory, ate, kitti_metrics, rpe, rpe_tartanvo
from cuvo.trajectory.metrics import (
    ErrorStats,
    angle_log,
    angle_trace,
    pairs_by_index,
    pairs_by_path,
    relative_errors,
    tartanvo_pairs,
)


def drive(n=400, seed=0, speed=1.0, noise=0.0):
    """A car-like trajectory: forward steps with slow yaw, plus optional pose noise."""
    rng = np.random.default_rng(seed)
    yaw = np.cumsum(rng.normal(scale=0.02, size=n))
    R = so3_exp(torch.from_numpy(np.stack([np.zeros(n), yaw, np.zeros(n)], 1))).numpy()
    fwd = R[:, :, 2] * speed
    p = np.cumsum(fwd, axis=0)
    if noise:
        p = p + rng.normal(scale=noise, size=p.shape)
        R = R @ so3_exp(torch.from_numpy(rng.normal(scale=noise * 0.01, size=(n, 3)))).numpy()
    return Trajectory.from_positions_rotations(np.arange(n, dtype=float), p, R)


def test_error_stats():
    st = ErrorStats.from_errors([3.0, 4.0])
    assert st.rmse == pytest.approx(np.sqrt(12.5))
    assert (st.mean, st.median, st.std, st.min, st.max, st.num) == (3.5, 3.5, 0.5, 3.0, 4.0, 2)
    assert list(st.to_dict()) == ["rmse", "mean", "median", "std", "min", "max"]
    assert np.isnan(ErrorStats.from_errors([]).rmse)


def test_ate_basic():
    gt = drive(50)
    shifted = gt.transformed(np.block([[np.eye(3), np.array([[0.0], [3.0], [4.0]])], [np.zeros((1, 3)), 1]]))
    res = ate(shifted, gt)
    np.testing.assert_allclose(res.errors, 5.0)
    assert res.stats.rmse == pytest.approx(5.0)
    assert ate(gt, gt).stats.max == 0.0


def test_angles_agree_on_exact_rotations():
    R = so3_exp(torch.from_numpy(np.random.default_rng(0).normal(size=(100, 3)))).numpy()
    np.testing.assert_allclose(angle_trace(R), angle_log(R), atol=1e-7)


def test_pairs_by_index():
    assert pairs_by_index(7, 2).tolist() == [[0, 2], [2, 4], [4, 6]]
    assert pairs_by_index(5, 2, all_pairs=True).tolist() == [[0, 2], [1, 3], [2, 4]]
    assert pairs_by_index(4, 1).tolist() == [[0, 1], [1, 2], [2, 3]]
    with pytest.raises(ValueError):
        pairs_by_index(4, 0)


def evo_path_pairs_loop(traj, delta):
    ids = [0]
    current = 0.0
    prev = traj.positions[0]
    for i, p in enumerate(traj.positions):
        current += float(np.linalg.norm(p - prev))
        prev = p
        if current >= delta and i > 0:
            ids.append(i)
            current = 0.0
    return list(zip(ids, ids[1:]))


def test_pairs_by_path_equals_loop():
    traj = drive(300, 3, noise=0.3)
    for delta in (3.0, 10.0, 25.0):
        assert [tuple(p) for p in pairs_by_path(traj, delta).tolist()] == evo_path_pairs_loop(traj, delta)
    dist = traj.distances
    got = pairs_by_path(traj, 10.0, all_pairs=True, tol=0.6)
    expected = []
    for i in range(dist.size - 1):
        d = dist[i + 1:] - dist[i]
        k = int(np.argmin(np.abs(d - 10.0)))
        if abs(d[k] - 10.0) <= 0.6:
            expected.append((i, k + i + 1))
    assert [tuple(p) for p in got.tolist()] == expected


def test_rpe_definitions_equal_loops():
    gt = drive(60, 1)
    est = drive(60, 2, noise=0.1)
    pairs = pairs_by_index(60, 3, all_pairs=True)
    t, r = relative_errors(est, gt, pairs)
    for k, (i, j) in enumerate(pairs):
        E = np.linalg.inv(np.linalg.inv(gt.T_w_c[i]) @ gt.T_w_c[j]) @ (np.linalg.inv(est.T_w_c[i]) @ est.T_w_c[j])
        assert t[k] == pytest.approx(np.linalg.norm(E[:3, 3]), rel=1e-10)
        assert r[k] == pytest.approx(angle_log(E[None, :3, :3])[0], rel=1e-8, abs=1e-12)
    t2, r2 = relative_errors(est, gt, pairs, formula="tartanvo", angle="trace", inverse="general")
    for k, (i, j) in enumerate(pairs):
        E = np.linalg.inv(np.linalg.inv(est.T_w_c[j]) @ est.T_w_c[i]) @ (np.linalg.inv(gt.T_w_c[j]) @ gt.T_w_c[i])
        assert t2[k] == pytest.approx(np.linalg.norm(E[:3, 3]), rel=1e-10)
        d = np.clip((np.trace(E[:3, :3]) - 1) / 2, -1, 1)
        assert r2[k] == pytest.approx(np.arccos(d), rel=1e-8, abs=1e-12)


def test_rpe_invariances():
    gt = drive(80, 1)
    M = np.eye(4)
    M[:3, :3] = so3_exp(torch.tensor([0.4, -0.1, 0.9], dtype=torch.float64)).numpy()
    M[:3, 3] = [10, 20, 30]
    res = rpe(gt.transformed(M), gt)
    assert res.trans.max < 1e-9 and res.rot_deg.max < 1e-6
    assert res.delta == 1 and res.unit == "frames" and res.pairs.shape == (79, 2)
    half = rpe(gt.scaled(0.5), gt)
    assert half.trans.mean == pytest.approx(0.5, rel=1e-9)  # unit steps, half as long
    by_m = rpe(gt, gt, 10.0, "m")
    assert by_m.unit == "m" and by_m.trans.max < 1e-9
    assert np.isnan(rpe(gt[:1], gt[:1]).trans.rmse)


def test_tartanvo_pairs():
    pairs, mode = tartanvo_pairs(5)
    assert mode == "all" and pairs.shape == (25, 2)
    pairs2, mode2 = tartanvo_pairs(100)
    assert mode2 == "sampled" and pairs2.shape == (10000, 2)
    np.testing.assert_array_equal(pairs2, tartanvo_pairs(100)[0])  # seeded: reproducible
    gt = drive(30)
    res = rpe_tartanvo(gt.scaled(2.0), gt)
    assert res.delta == "all" and res.unit == "pairs" and res.trans.num == 900
    fixed = rpe_tartanvo(gt, gt, delta=2)
    assert fixed.pairs.shape == (28, 2) and fixed.delta == 2


def kitti_loop(est, gt, lengths, step, average, frame_ids=None):
    """The devkit / TartanVO evaluate_kitti definitions as loops."""
    dist = [0.0]
    P = gt.positions
    for i in range(1, gt.num_poses):
        dist.append(dist[-1] + float(np.linalg.norm(P[i - 1] - P[i])))
    ids = list(range(gt.num_poses)) if frame_ids is None else list(frame_ids)
    errs = []
    for first in range(gt.num_poses):
        if ids[first] % step:
            continue
        for L in lengths:
            last = next((i for i in range(first, len(dist)) if dist[i] > dist[first] + L), -1)
            if last == -1:
                continue
            dg = np.linalg.inv(gt.T_w_c[first]) @ gt.T_w_c[last]
            de = np.linalg.inv(est.T_w_c[first]) @ est.T_w_c[last]
            E = np.linalg.inv(de) @ dg
            r = np.arccos(max(min(0.5 * (np.trace(E[:3, :3]) - 1), 1.0), -1.0))
            errs.append((L, r / L, np.linalg.norm(E[:3, 3]) / L))
    if average == "all":
        r = np.mean([e[1] for e in errs])
        t = np.mean([e[2] for e in errs])
    else:
        per = [[e for e in errs if abs(e[0] - L) < 0.1] for L in lengths]
        r = np.mean([np.mean([e[1] for e in p]) for p in per if p])
        t = np.mean([np.mean([e[2] for e in p]) for p in per if p])
    return 100 * t, np.degrees(r) * 100, len(errs)


@pytest.mark.parametrize("variant, step, average", [("devkit", 10, "all"), ("tartanvo", 1, "per-length")])
def test_kitti_equals_loop(variant, step, average):
    gt = drive(300, 5, speed=0.5)
    est = drive(300, 6, speed=0.5, noise=0.05)
    lengths = (10, 20, 40, 80)
    res = kitti_metrics(est, gt, variant, lengths)
    t, r, n = kitti_loop(est, gt, lengths, step, average)
    assert res.num_segments == n > 0
    assert res.t_rel_pct == pytest.approx(t, rel=1e-12)
    assert res.r_rel_deg_per_100m == pytest.approx(r, rel=1e-10)
    assert res.to_dict() == {"variant": variant, "t_rel_pct": res.t_rel_pct,
                             "r_rel_deg_per_100m": res.r_rel_deg_per_100m}


def test_kitti_frame_ids_select_devkit_starts():
    gt = drive(300, 5, speed=0.5)
    est = drive(300, 6, speed=0.5, noise=0.05)
    ids = np.arange(300) + 4  # matched poses start at frame 4: starts at frames 10, 20, ...
    res = kitti_metrics(est, gt, "devkit", (10, 20), frame_ids=ids)
    t, r, n = kitti_loop(est, gt, (10, 20), 10, "all", frame_ids=ids)
    assert res.num_segments == n and res.t_rel_pct == pytest.approx(t, rel=1e-12)
    assert res.segments["first"][0] == 6


def test_kitti_too_short_is_nan():
    gt = drive(20)
    res = kitti_metrics(gt, gt)
    assert res.num_segments == 0 and np.isnan(res.t_rel_pct)
    with pytest.raises(ValueError):
        kitti_metrics(gt, gt, "other")


def test_kitti_zero_for_perfect_estimate():
    gt = drive(300, 5)
    res = kitti_metrics(gt, gt)
    assert res.num_segments > 0 and res.t_rel_pct < 1e-9
