"""Timestamp association of an estimate with its ground truth (evo's nearest-timestamp rule).

For every pose of the trajectory with fewer poses, the pose of the other one with the nearest timestamp
(after adding `offset` to the estimate's timestamps) is taken when the difference is at most `max_diff`
seconds. This is `evo.core.sync.associate_trajectories` (max diff 0.01 s by default), including its rules
for ties and repeated timestamps (`evo_matches`): a pose of the longer trajectory can be paired twice,
and every pair is kept, so the matched trajectories have timestamps that never decrease (repeats
allowed). On files without repeated stamps and with stamps further apart than `2 max_diff` no pose is
paired twice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cuvo.errors import UserError
from cuvo.trajectory.trajectory import Trajectory

DEFAULT_MAX_DIFF = 0.01


def pose_pairing(est_without_time: bool, gt_without_time: bool, est_poses: int, gt_poses: int) -> str:
    """How an estimate and its ground truth are paired: the one rule of `cuvo eval`, `cuvo report`, the ATE
    of `cuvo run` and the plots. A side "without time" was read from a file that has none (KITTI without a
    times file, TartanAir: `cuvo.trajectory.io.timestamps_are_frame_indices`); a trajectory in memory has its
    timestamps.

    -> "index" (pose by pose, `match_by_index`: the lengths must agree) when both sides are without time, or
    one is and both have the same number of poses; "time" (`associate`) otherwise, a side without time taken
    at its pose numbers."""
    if est_without_time and gt_without_time:
        return "index"
    return "index" if (est_without_time or gt_without_time) and est_poses == gt_poses else "time"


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


def evo_matches(
    stamps_short: np.ndarray, stamps_long: np.ndarray, max_diff: float
) -> tuple[np.ndarray, np.ndarray]:
    """evo 1.38's `matching_time_indices` for never-decreasing `stamps_long`, vectorised.

    For each stamp s of `stamps_short`: k = the insertion index of s after any equal stamps of
    `stamps_long` (clamped to the last index); the upper neighbour k is taken when its difference
    `long[k] - s` is within `max_diff` and strictly smaller than the lower one's `s - long[k-1]`, else the
    lower neighbour k-1 when within `max_diff` and not larger. So ties and exact repeats go to the lower
    neighbour, i.e. the last of a run of equal stamps (the one before it at the very end of the array).
    Stamps outside `[long[0] - max_diff, long[-1] + max_diff]` are skipped. Returns (indices into
    stamps_short, indices into stamps_long); the second never decreases.
    """
    s1 = np.asarray(stamps_short, dtype=np.float64)
    s2 = np.asarray(stamps_long, dtype=np.float64)
    n = s2.shape[0]
    k = np.minimum(np.searchsorted(s2, s1, side="right"), n - 1)
    diff_ub = s2[k] - s1
    diff_lb = np.where(k > 0, s1 - s2[np.maximum(k - 1, 0)], np.inf)
    pick_ub = (diff_ub <= max_diff) & (diff_ub < diff_lb)
    pick_lb = ~pick_ub & (diff_lb <= max_diff) & (diff_lb <= diff_ub)
    in_range = (s1 >= s2[0] - max_diff) & (s1 <= s2[-1] + max_diff)
    ok = in_range & (pick_ub | pick_lb)
    best = np.where(pick_ub, k, k - 1)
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
    # as evo: the shorter trajectory searches in the longer one (the estimate on equal lengths), and the
    # offset shifts the longer one's stamps (added to the estimate's, subtracted from the ground truth's)
    if est.num_poses > gt.num_poses:
        i_gt_u, i_est_u = evo_matches(gt.timestamps, est.timestamps + offset, max_diff)
    else:
        i_est_u, i_gt_u = evo_matches(est.timestamps, gt.timestamps - offset, max_diff)
    if i_est_u.shape[0] < max(1, min_matches):
        found = "no matching timestamps" if i_est_u.shape[0] == 0 else f"only {i_est_u.shape[0]} matching timestamps"
        raise AssociationError(
            f"{found} between {est_name} {_range(est.timestamps)}"
            + (f" (+ offset {offset:g} s)" if offset else "")
            + f" and {gt_name} {_range(gt.timestamps)} with max. time difference {max_diff:g} s"
        )
    return Association(i_est_u, i_gt_u, max_diff, offset)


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
