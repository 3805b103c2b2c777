"""The one rule for degenerate and ill-conditioned alignments (cuvo.trajectory.align.alignment_condition)."""

from __future__ import annotations

import numpy as np
import pytest

from cuvo.trajectory.align import ILL_CONDITIONED_SPREAD, align_sim3, alignment_condition
from cuvo.trajectory.protocols import evaluate_pair
from cuvo.trajectory.trajectory import Trajectory


def _line(lateral: float, n: int = 50) -> Trajectory:
    T = np.tile(np.eye(4), (n, 1, 1))
    s = np.linspace(0.0, 50.0, n)
    T[:, 0, 3] = s
    T[:, 1, 3] = lateral * np.sin(s / 8.0)  # a wiggle of amplitude `lateral` across the main direction
    return Trajectory(np.arange(n, dtype=np.float64), T)


@pytest.mark.parametrize("lateral, degenerate, ill", [(0.0, True, False), (0.05, False, True), (5.0, False, False)])
def test_condition_of_straight_and_curved_paths(lateral, degenerate, ill):
    traj = _line(lateral)
    condition = alignment_condition(traj, traj)
    assert (condition.degenerate, condition.ill_conditioned) == (degenerate, ill)
    if not degenerate:
        # est == gt: the cross-covariance is the positions' covariance, and the spread ratio is the std across
        # the main direction over the std along it (principal components)
        eig = np.linalg.eigvalsh(np.cov(traj.positions.T, bias=True))[::-1]
        assert condition.spread_ratio == pytest.approx(np.sqrt(eig[1] / eig[0]), rel=1e-6)
        assert (condition.spread_ratio < ILL_CONDITIONED_SPREAD) == ill


def test_every_protocol_carries_the_mark(kitti_clip):
    from cuvo.trajectory.io import read_kitti

    gt = read_kitti(kitti_clip / "poses.txt")
    gt = Trajectory(np.arange(gt.num_poses, dtype=np.float64), gt.T_w_c)
    rng = np.random.default_rng(0)
    est_T = gt.T_w_c.copy()
    est_T[:, :3, 3] += rng.normal(0, 0.05, (gt.num_poses, 3))
    est = Trajectory(gt.timestamps, est_T)
    assert align_sim3(est, gt).ill_conditioned  # the straight KITTI 06 clip
    for protocol in ("sim3", "se3", "tartanvo"):
        result = evaluate_pair(est, gt, protocol=protocol, match="index")
        assert result.ill_conditioned and "ill-conditioned" in result.alignment_warning
        assert result.to_dict()["ill_conditioned"] is True
    curved = _line(5.0)
    assert evaluate_pair(curved, curved, protocol="sim3", match="index").alignment_warning is None
