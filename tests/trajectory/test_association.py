"""Timestamp association (evo's nearest-timestamp rule, max diff, offset, error with both time ranges)."""

import numpy as np
import pytest

from cuvo.errors import UserError
from cuvo.trajectory import Trajectory, associate, match_by_index, matched_pair
from cuvo.trajectory.associate import AssociationError, evo_matches, nearest_matches


def traj_at(times):
    n = len(times)
    T = np.repeat(np.eye(4)[None], n, axis=0)
    T[:, 0, 3] = np.arange(n)
    return Trajectory(np.asarray(times, dtype=float), T)


def brute_force_evo(short, long, max_diff):
    """evo's matching_time_indices, written as a loop."""
    out = []
    for i, s in enumerate(short):
        d = np.abs(long - s)
        j = int(np.argmin(d))
        if d[j] <= max_diff:
            out.append((i, j))
    return out


def test_nearest_matches_equals_brute_force():
    rng = np.random.default_rng(1)
    for _ in range(20):
        long = np.sort(rng.uniform(0, 10, 200))
        short = np.sort(rng.uniform(-1, 11, 50))
        i, j = nearest_matches(short, long, 0.03)
        assert list(zip(i.tolist(), j.tolist())) == brute_force_evo(short, long, 0.03)


def test_tie_goes_to_earlier_pose():
    i, j = nearest_matches(np.array([1.5]), np.array([1.0, 2.0]), 0.5)
    assert j.tolist() == [0]


def test_max_diff_is_inclusive_and_offset_applies_to_estimate():
    gt = traj_at([0.0, 1.0, 2.0, 3.0])
    est = traj_at([0.5, 1.5, 2.5])
    a = associate(est, gt, max_diff=0.5)
    assert a.num_matches == 3
    np.testing.assert_array_equal(a.gt_indices, [0, 1, 2])  # ties -> earlier
    b = associate(est, gt, max_diff=0.01, offset=0.5)  # est + 0.5 = 1, 2, 3
    np.testing.assert_array_equal(b.est_indices, [0, 1, 2])
    np.testing.assert_array_equal(b.gt_indices, [1, 2, 3])
    with pytest.raises(AssociationError):
        associate(est, gt, max_diff=0.4)


def test_shorter_trajectory_searches_in_longer_and_pairs_repeat_as_in_evo():
    gt = traj_at([0.0, 1.0, 2.0])
    est = traj_at([0.98, 0.999, 1.01, 1.995, 2.2, 3.0])  # est is longer: gt poses search in est
    a = associate(est, gt, max_diff=0.05)
    np.testing.assert_array_equal(a.gt_indices, [1, 2])
    np.testing.assert_array_equal(a.est_indices, [1, 3])
    # est shorter than gt, two est poses nearest to the same gt pose: evo keeps both pairs
    gt2 = traj_at(np.arange(0, 10, 1.0))
    est2 = traj_at([4.99, 5.004, 7.0])
    b = associate(est2, gt2, max_diff=0.02)
    np.testing.assert_array_equal(b.est_indices, [0, 1, 2])
    np.testing.assert_array_equal(b.gt_indices, [5, 5, 7])
    e, g = matched_pair(est2, gt2, b)
    assert e.num_poses == g.num_poses == 3
    np.testing.assert_array_equal(g.timestamps, [5.0, 5.0, 7.0])  # never decreasing, repeat kept


def _evo_rule_loop(short, long, max_diff):
    """evo 1.38.1's matching rule written out pose by pose (the definition `evo_matches` vectorises)."""
    out_1, out_2 = [], []
    for i, s in enumerate(short):
        if s < long[0] - max_diff or s > long[-1] + max_diff:
            continue
        k = min(int(np.searchsorted(long, s, side="right")), len(long) - 1)
        ub = long[k] - s
        lb = s - long[k - 1] if k > 0 else np.inf
        if ub <= max_diff and ub < lb:
            out_1.append(i)
            out_2.append(k)
        elif lb <= max_diff and lb <= ub:
            out_1.append(i)
            out_2.append(k - 1)
    return np.array(out_1, dtype=np.int64), np.array(out_2, dtype=np.int64)


def test_evo_matches_with_repeated_stamps_equals_the_rule_loop():
    rng = np.random.default_rng(3)
    for _ in range(50):
        long = np.sort(np.round(rng.uniform(0, 2, 40), 2))  # 2 decimals: many repeats and exact ties
        short = np.sort(np.round(rng.uniform(-0.1, 2.1, 25), 2))
        for md in (0.0, 0.01, 0.03):
            i, j = evo_matches(short, long, md)
            ri, rj = _evo_rule_loop(short, long, md)
            np.testing.assert_array_equal(i, ri)
            np.testing.assert_array_equal(j, rj)
    # an exact repeat goes to the last of the run (the one before it at the very end)
    i, j = evo_matches(np.array([1.0, 3.0]), np.array([0.0, 1.0, 1.0, 2.0, 3.0, 3.0]), 0.01)
    np.testing.assert_array_equal(j, [2, 4])


def test_no_match_error_shows_both_ranges():
    gt = traj_at([100.0, 101.0, 102.0])
    est = traj_at([0.0, 1.0])
    with pytest.raises(UserError) as info:
        associate(est, gt, est_name="est.txt", gt_name="gt.txt")
    msg = str(info.value)
    assert "no matching timestamps" in msg
    assert "est.txt [0.000000 .. 1.000000] s" in msg
    assert "gt.txt [100.000000 .. 102.000000] s" in msg
    assert "0.01 s" in msg and "\n" not in msg
    with pytest.raises(UserError, match="offset 5"):
        associate(est, gt, offset=5.0)
    with pytest.raises(UserError, match="only 1 matching"):
        associate(traj_at([0.0, 5.0]), traj_at([0.0, 1.0, 2.0]), min_matches=2)
    with pytest.raises(UserError, match="max time difference"):
        associate(est, gt, max_diff=-1)


def test_match_by_index_needs_equal_lengths():
    a = match_by_index(traj_at([0.0, 1.0]), traj_at([0.0, 1.0]))
    assert a.num_matches == 2
    with pytest.raises(UserError, match="has 2 poses but .* has 3"):
        match_by_index(traj_at([0.0, 1.0]), traj_at([0.0, 1.0, 2.0]))
