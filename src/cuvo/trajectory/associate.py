"""Timestamp association of an estimate with its ground truth (evo's nearest-timestamp rule).

For every pose of the trajectory with fewer poses, the pose of the other one with the nearest timestamp
(after adding `offset` to the estimate's timestamps) is taken when the difference is at most `max_diff`
seconds; ties go to the earlier pose. This is `evo.core.sync.associate_trajectories` (max diff 0.01 s by
default). evo may pair one pose of the longer trajectory twice; here such a pose keeps only its closest
partner (the first one on a tie), so that both matched trajectories stay strictly increasing in time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cuvo.errors import UserError
from cuvo.trajectory.trajectory import Trajectory

DEFAULT_MAX_DIFF = 0.01


class AssociationError(UserError):
    """No (or too few) timestamps match."""


@dataclass(frozen=True)
class Association:
    """Matched index pairs: `est_indices[k]` of the estimate goes with `gt_indices[k]` of the ground truth."""

    est_indices: np.ndarray
    gt_indices: np.ndarray
    max_diff: float
    offset: float

    @property
    def num_matches(self) -> int:
        return int(self.est_indices.shape[0])


def nearest_matches(stamps_1: np.ndarray, stamps_2: np.ndarray, max_diff: float) -> tuple[np.ndarray, np.ndarray]:
    """For each of `stamps_1`, the index of the nearest of `stamps_2` (sorted) if within `max_diff`.

    Returns (indices into stamps_1, indices into stamps_2), vectorised with `searchsorted`; a tie between two
    neighbours picks the earlier one (as `np.argmin`).
    """
    s1 = np.asarray(stamps_1, dtype=np.float64)
    s2 = np.asarray(stamps_2, dtype=np.float64)
    right = np.searchsorted(s2, s1, side="left").clip(0, len(s2) - 1)
    left = (right - 1).clip(0, len(s2) - 1)
    d_left = np.abs(s2[left] - s1)
    d_right = np.abs(s2[right] - s1)
    best = np.where(d_left <= d_right, left, right)
    diff = np.minimum(d_left, d_right)
    ok = diff <= max_diff
    return np.nonzero(ok)[0], best[ok]


def _range(t: np.ndarray) -> str:
    return f"[{t[0]:.6f} .. {t[-1]:.6f}] s"


def associate(
    est: Trajectory,
    gt: Trajectory,
    max_diff: float = DEFAULT_MAX_DIFF,
    offset: float = 0.0,
    *,
    est_name: str = "estimate",
    gt_name: str = "ground truth",
    min_matches: int = 1,
) -> Association:
    """Match the poses of `est` and `gt` by timestamp (`est` times + `offset` vs `gt` times).

    Raises `AssociationError` (a `UserError`) with both time ranges when fewer than `min_matches` match.
    """
    max_diff = float(max_diff)
    offset = float(offset)
    if not (max_diff >= 0 and np.isfinite(max_diff)):
        raise UserError(f"max time difference must be a finite number >= 0, got {max_diff}")
    t_est = est.timestamps + offset
    t_gt = gt.timestamps
    if est.num_poses <= gt.num_poses:  # the shorter one searches in the longer one, as evo does
        i_est, i_gt = nearest_matches(t_est, t_gt, max_diff)
        diffs = np.abs(t_gt[i_gt] - t_est[i_est])
        i_gt_u, i_est_u = _unique_closest(i_gt, i_est, diffs)
    else:
        i_gt, i_est = nearest_matches(t_gt, t_est, max_diff)
        diffs = np.abs(t_gt[i_gt] - t_est[i_est])
        i_est_u, i_gt_u = _unique_closest(i_est, i_gt, diffs)
    order = np.argsort(i_est_u, kind="stable")
    i_est_u, i_gt_u = i_est_u[order], i_gt_u[order]
    if i_est_u.shape[0] < max(1, min_matches):
        found = "no matching timestamps" if i_est_u.shape[0] == 0 else f"only {i_est_u.shape[0]} matching timestamps"
        raise AssociationError(
            f"{found} between {est_name} {_range(est.timestamps)}"
            + (f" (+ offset {offset:g} s)" if offset else "")
            + f" and {gt_name} {_range(gt.timestamps)} with max. time difference {max_diff:g} s"
        )
    return Association(i_est_u, i_gt_u, max_diff, offset)


def _unique_closest(target: np.ndarray, source: np.ndarray, diffs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep, for each repeated `target` index, the pair with the smallest diff (the first one on a tie)."""
    if target.size == 0 or np.all(np.diff(target) > 0):
        return target, source
    order = np.lexsort((np.arange(target.size), diffs, target))  # by target, then diff, then position
    t_sorted = target[order]
    first = np.ones(t_sorted.size, dtype=bool)
    first[1:] = t_sorted[1:] != t_sorted[:-1]
    keep = np.sort(order[first])
    return target[keep], source[keep]


def matched_pair(est: Trajectory, gt: Trajectory, association: Association) -> tuple[Trajectory, Trajectory]:
    """The two trajectories reduced to their matched poses (same length, k-th poses belong together)."""
    return est[association.est_indices], gt[association.gt_indices]


def match_by_index(est: Trajectory, gt: Trajectory, *, est_name: str = "estimate", gt_name: str = "ground truth"):
    """Pose-by-pose pairing for formats without time (KITTI, TartanAir): both must have the same length."""
    if est.num_poses != gt.num_poses:
        raise UserError(
            f"{est_name} has {est.num_poses} poses but {gt_name} has {gt.num_poses}; files without timestamps "
            "are matched pose by pose and must have the same number of poses"
        )
    idx = np.arange(est.num_poses)
    return Association(idx, idx.copy(), 0.0, 0.0)
