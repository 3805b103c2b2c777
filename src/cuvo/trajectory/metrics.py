"""Trajectory error metrics: ATE, RPE (by frame delta or travelled distance) and the KITTI odometry
t_rel / r_rel, each written to reproduce a reference tool's definition exactly.

All functions take matched trajectories `(est, gt)` (same length; the k-th poses belong together), already
aligned as the protocol wants (see `cuvo.trajectory.protocols`). Everything is vectorised over poses, pairs
and segments.

Definitions
-----------
* ATE: per pose `|p_gt - p_est|` (m), summarised by `ErrorStats` (rmse, mean, median, std, min, max).
* RPE (`formula="evo"`): for a pair (i, j), `E = inv(inv(G_i) G_j) @ (inv(E_i) E_j)`; translation error
  `|t(E)|`, rotation error the angle of `R(E)`. evo inverts with the transpose (`se3_inverse`) and takes
  the angle from the rotation vector (`angle="log"`); kitti-odom-eval uses the same E with `np.linalg.inv`
  and `arccos((tr R - 1)/2)` (`angle="trace"`, `inverse="general"`).
* RPE (`formula="tartanvo"`): TartanVO's `evaluate_rpe`: `E = inv(inv(E_j) E_i) @ (inv(G_j) G_i)`,
  general inverses, trace angle, over all ordered pairs (i, j) (including i = j) when N < 100, else a random
  sample of 10,000 pairs (seeded here, unseeded in TartanVO).
* KITTI: segments from a start frame to the first frame whose ground-truth path length from the start
  exceeds L (L = 100..800 m); error `inv(inv(E_a) E_b) @ (inv(G_a) G_b)`, rotation `arccos(clip((tr-1)/2))`
  and translation norm, each divided by L. `variant="devkit"`: starts every 10 frames, mean over all
  segments (KITTI devkit, kitti-odom-eval). `variant="tartanvo"`: starts at every frame, the mean over the
  lengths of the per-length means (TartanVO's `evaluate_kitti`). Reported as t_rel in % and r_rel in
  deg/100 m.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from cuvo.geometry import rotation_angle, se3_inverse
from cuvo.trajectory.trajectory import Trajectory

KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
KITTI_VARIANTS = ("devkit", "tartanvo")
KITTI_DEVKIT_STEP = 10
TARTANVO_MAX_PAIRS = 10000


# ---------------------------------------------------------------------------------------------- helpers
@dataclass(frozen=True)
class ErrorStats:
    """Summary of an error array: rmse, mean, median, std (population, as numpy/evo), min, max."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    num: int

    @classmethod
    def from_errors(cls, errors) -> "ErrorStats":
        e = np.asarray(errors, dtype=np.float64).ravel()
        if e.size == 0:
            nan = float("nan")
            return cls(nan, nan, nan, nan, nan, nan, 0)
        return cls(
            rmse=float(np.sqrt(np.mean(e * e))),
            mean=float(np.mean(e)),
            median=float(np.median(e)),
            std=float(np.std(e)),
            min=float(np.min(e)),
            max=float(np.max(e)),
            num=int(e.size),
        )

    def to_dict(self) -> dict:
        """The six statistics (the `--json` layout)."""
        return {k: getattr(self, k) for k in ("rmse", "mean", "median", "std", "min", "max")}


def _rigid_inverse(T: np.ndarray) -> np.ndarray:
    return se3_inverse(torch.from_numpy(np.array(T, dtype=np.float64))).numpy()


def _inverse(T: np.ndarray, inverse: str) -> np.ndarray:
    if inverse == "rigid":
        return _rigid_inverse(T)
    if inverse == "general":
        return np.linalg.inv(T)
    raise ValueError(f"inverse must be 'rigid' or 'general', got {inverse!r}")


def angle_trace(R: np.ndarray) -> np.ndarray:
    """(...,3,3) -> angle `arccos(clip((R00 + R11 + R22 - 1) / 2, -1, 1))` in radians (KITTI devkit, TUM,
    TartanVO). Loses precision for angles below ~1e-4 rad; kept because the reference tools use it."""
    d = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    return np.arccos(np.clip(d, -1.0, 1.0))


def angle_log(R: np.ndarray) -> np.ndarray:
    """(...,3,3) -> angle of the rotation vector (so(3) log through the quaternion, as evo/scipy)."""
    return rotation_angle(torch.from_numpy(np.array(R, dtype=np.float64))).numpy()


def _angle(R: np.ndarray, angle: str) -> np.ndarray:
    if angle == "log":
        return angle_log(R)
    if angle == "trace":
        return angle_trace(R)
    raise ValueError(f"angle must be 'log' or 'trace', got {angle!r}")


def _check_matched(est: Trajectory, gt: Trajectory) -> None:
    if est.num_poses != gt.num_poses:
        raise ValueError(f"metrics need matched trajectories, got {est.num_poses} and {gt.num_poses} poses")


# ---------------------------------------------------------------------------------------------- ATE
@dataclass(frozen=True)
class AteResult:
    stats: ErrorStats
    errors: np.ndarray = field(repr=False)


def ate(est: Trajectory, gt: Trajectory) -> AteResult:
    """Absolute trajectory error: per pose `|p_gt - p_est|` of the (already aligned) estimate, metres."""
    _check_matched(est, gt)
    e = np.linalg.norm(gt.positions - est.positions, axis=1)
    return AteResult(ErrorStats.from_errors(e), e)


# ---------------------------------------------------------------------------------------------- RPE
@dataclass(frozen=True)
class RpeResult:
    """RPE over `pairs` (K,2) of pose indices; `delta` is the frame delta, the distance (m) or a pair mode."""

    delta: int | float | str
    unit: str  # "frames", "m" or "pairs"
    trans: ErrorStats
    rot_deg: ErrorStats
    pairs: np.ndarray = field(repr=False)
    trans_errors: np.ndarray = field(repr=False)
    rot_errors_deg: np.ndarray = field(repr=False)

    def to_dict(self) -> dict:
        return {
            "delta": self.delta,
            "unit": self.unit,
            "trans": self.trans.to_dict(),
            "rot_deg": self.rot_deg.to_dict(),
        }


def pairs_by_index(num_poses: int, delta: int, all_pairs: bool = False) -> np.ndarray:
    """Pose-index pairs `delta` frames apart (evo's `filter_pairs_by_index`).

    `all_pairs=False`: consecutive non-overlapping pairs (0, d), (d, 2d), ... (evo's default);
    `all_pairs=True`: every (i, i + d). For d = 1 both are the consecutive pairs.
    """
    delta = int(delta)
    if delta < 1:
        raise ValueError(f"RPE frame delta must be >= 1, got {delta}")
    if all_pairs:
        i = np.arange(max(num_poses - delta, 0))
        return np.stack([i, i + delta], axis=1)
    ids = np.arange(0, num_poses, delta)
    return np.stack([ids[:-1], ids[1:]], axis=1)


def pairs_by_path(traj: Trajectory, delta_m: float, all_pairs: bool = False, tol: float = 0.0) -> np.ndarray:
    """Pose-index pairs by the distance travelled along `traj` (evo 1.38's `filter_pairs_by_path`).

    `all_pairs=False` (evo's default, "consecutive pairs"): starting at pose 0, the path is accumulated
    step by step and every pose where it reaches `delta_m` is kept (the sum restarts there); consecutive kept
    poses form the pairs. `all_pairs=True`: for every i the pose j > i whose path distance from i is closest
    to `delta_m`, kept when within `tol`. evo measures the path on the estimate (its RPE default
    `pairs_from_reference=False`); `rpe` does the same unless told otherwise.
    """
    delta_m = float(delta_m)
    if not delta_m > 0:
        raise ValueError(f"RPE distance must be > 0, got {delta_m}")
    steps = traj.step_lengths
    if all_pairs:
        dist = np.concatenate([[0.0], np.cumsum(steps)])
        n = dist.size
        if n < 2:
            return np.zeros((0, 2), dtype=np.int64)
        i = np.arange(n - 1)
        k = np.searchsorted(dist, dist[i] + delta_m)  # the closest j is k - 1 or k, and j > i
        lo = np.maximum(k - 1, i + 1)
        hi = np.clip(k, i + 1, n - 1)
        d_lo = np.abs(dist[lo] - dist[i] - delta_m)
        d_hi = np.abs(dist[hi] - dist[i] - delta_m)
        j = np.where(d_lo <= d_hi, lo, hi)
        keep = np.minimum(d_lo, d_hi) <= tol
        return np.stack([i[keep], j[keep]], axis=1)
    ids = [0]
    current = 0.0
    for idx, step in enumerate(steps.tolist(), start=1):  # O(N) scalar loop: the sum restarts, as in evo
        current += step
        if current >= delta_m:
            ids.append(idx)
            current = 0.0
    ids_a = np.asarray(ids, dtype=np.int64)
    return np.stack([ids_a[:-1], ids_a[1:]], axis=1)


def relative_errors(
    est: Trajectory,
    gt: Trajectory,
    pairs: np.ndarray,
    *,
    formula: str = "evo",
    angle: str = "log",
    inverse: str = "rigid",
) -> tuple[np.ndarray, np.ndarray]:
    """(translation errors m, rotation errors rad) of the relative-relative pose error for each pair."""
    _check_matched(est, gt)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if pairs.shape[0] == 0:
        return np.zeros(0), np.zeros(0)
    E, G = est.T_w_c, gt.T_w_c
    i, j = pairs[:, 0], pairs[:, 1]
    if formula == "evo":
        inv_E = _inverse(E, inverse)
        inv_G = _inverse(G, inverse)
        rel_gt = inv_G[i] @ G[j]
        rel_est = inv_E[i] @ E[j]
        err = _inverse(rel_gt, inverse) @ rel_est
    elif formula == "tartanvo":
        inv_E = _inverse(E, inverse)
        inv_G = _inverse(G, inverse)
        a = inv_E[j] @ E[i]
        b = inv_G[j] @ G[i]
        err = _inverse(a, inverse) @ b
    else:
        raise ValueError(f"formula must be 'evo' or 'tartanvo', got {formula!r}")
    trans = np.linalg.norm(err[:, :3, 3], axis=1)
    rot = _angle(err[:, :3, :3], angle)
    return trans, rot


def _rpe_result(delta, unit, pairs, trans, rot) -> RpeResult:
    rot_deg = np.degrees(rot)
    return RpeResult(delta, unit, ErrorStats.from_errors(trans), ErrorStats.from_errors(rot_deg), pairs, trans, rot_deg)


def rpe(
    est: Trajectory,
    gt: Trajectory,
    delta: float = 1,
    unit: str = "frames",
    *,
    all_pairs: bool = False,
    angle: str = "log",
    inverse: str | None = None,
    pairs_from: str = "est",
) -> RpeResult:
    """Relative pose error by frame delta (`unit="frames"`) or travelled ground-truth distance (`unit="m"`).

    Defaults are evo's `evo_rpe` (delta 1 frame, consecutive pairs, transpose inverse, rotation-vector
    angle, distance pairs measured on the estimate). `angle="trace"` switches to the convention of the TUM
    benchmark scripts and kitti-odom-eval: `np.linalg.inv` and `arccos((tr R - 1)/2)` (`inverse` follows the
    angle unless given); kitti-odom-eval's reported RPE figures are the means. A trajectory too short for
    any pair gives NaN statistics.
    """
    _check_matched(est, gt)
    if inverse is None:
        inverse = "general" if angle == "trace" else "rigid"
    if unit == "frames":
        pairs = pairs_by_index(est.num_poses, int(delta), all_pairs)
        delta_out: int | float = int(delta)
    elif unit == "m":
        if pairs_from not in ("est", "gt"):
            raise ValueError(f"pairs_from must be 'est' or 'gt', got {pairs_from!r}")
        pairs = pairs_by_path(est if pairs_from == "est" else gt, float(delta), all_pairs)
        delta_out = float(delta)
    else:
        raise ValueError(f"RPE unit must be 'frames' or 'm', got {unit!r}")
    trans, rot = relative_errors(est, gt, pairs, formula="evo", angle=angle, inverse=inverse)
    return _rpe_result(delta_out, unit, pairs, trans, rot)


def tartanvo_pairs(num_poses: int, max_pairs: int = TARTANVO_MAX_PAIRS, seed: int = 0) -> tuple[np.ndarray, str]:
    """TartanVO's RPE pairs: all ordered (i, j) when N < sqrt(max_pairs), else `max_pairs` random pairs.

    Returns (pairs, mode) with mode "all" or "sampled". TartanVO draws its sample without a seed, so its
    figure for N >= 100 is not reproducible; here the draw is seeded.
    """
    n = int(num_poses)
    if max_pairs == 0 or n < np.sqrt(max_pairs):
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        return np.stack([i.ravel(), j.ravel()], axis=1), "all"
    rng = np.random.default_rng(seed)
    return rng.integers(0, n, size=(int(max_pairs), 2)), "sampled"


def rpe_tartanvo(
    est: Trajectory, gt: Trajectory, *, delta: int | None = None, max_pairs: int = TARTANVO_MAX_PAIRS, seed: int = 0
) -> RpeResult:
    """TartanVO's RPE (`evaluator/evaluate_rpe.py`, as its evaluator calls it). TartanVO reports the means.

    With `delta`, the pairs are (i, i + delta) for every i (its `param_fixed_delta=True`, without the random
    subsampling above `max_pairs`).
    """
    _check_matched(est, gt)
    if delta is None:
        pairs, mode = tartanvo_pairs(est.num_poses, max_pairs, seed)
        label: int | str = mode
        unit = "pairs"
    else:
        pairs = pairs_by_index(est.num_poses, int(delta), all_pairs=True)
        label, unit = int(delta), "frames"
    trans, rot = relative_errors(est, gt, pairs, formula="tartanvo", angle="trace", inverse="general")
    return _rpe_result(label, unit, pairs, trans, rot)


# ---------------------------------------------------------------------------------------------- KITTI
@dataclass(frozen=True)
class KittiResult:
    """KITTI odometry metrics: t_rel (%) and r_rel (deg/100 m), with the per-segment errors behind them."""

    variant: str
    t_rel_pct: float
    r_rel_deg_per_100m: float
    num_segments: int
    lengths: tuple
    segments: dict = field(repr=False, default_factory=dict)

    def to_dict(self) -> dict:
        return {"variant": self.variant, "t_rel_pct": self.t_rel_pct, "r_rel_deg_per_100m": self.r_rel_deg_per_100m}

    @property
    def t_rel(self) -> float:
        """Translation error as a ratio (t_rel_pct / 100)."""
        return self.t_rel_pct / 100.0

    @property
    def r_rel_deg_per_m(self) -> float:
        return self.r_rel_deg_per_100m / 100.0


def kitti_segments(
    gt: Trajectory, lengths=KITTI_LENGTHS, step: int = 1, frame_ids=None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """KITTI sub-sequences: (first, last, length) index arrays.

    Starts are the poses whose frame id is a multiple of `step` (frame ids default to 0..N-1; give the
    ground truth's frame numbers when the matched poses do not start at frame 0, as kitti-odom-eval counts
    from the file's frame 0). For each start and length L the last pose is the first one whose ground-truth
    path distance from the start is > L; starts without one are dropped. Distances are the running sum of
    the ground-truth step lengths (as the devkit), so gaps in the matched poses shorten the path.
    """
    dist = gt.distances
    n = dist.size
    ids = np.arange(n) if frame_ids is None else np.asarray(frame_ids).astype(np.int64)
    if ids.shape != (n,):
        raise ValueError(f"frame_ids must have shape ({n},), got {ids.shape}")
    starts = np.nonzero(ids % int(step) == 0)[0]
    L = np.asarray(lengths, dtype=np.float64)
    first = np.repeat(starts, L.size)
    length = np.tile(L, starts.size)
    last = np.searchsorted(dist, dist[first] + length, side="right")  # first index with dist > d0 + L
    ok = last < n
    return first[ok], last[ok], length[ok]


def kitti_metrics(
    est: Trajectory,
    gt: Trajectory,
    variant: str = "devkit",
    lengths=KITTI_LENGTHS,
    frame_ids=None,
    *,
    step: int | None = None,
    inverse: str = "general",
) -> KittiResult:
    """KITTI odometry t_rel / r_rel of an (aligned) estimate against the ground truth.

    `variant="devkit"`: segment starts every 10 frames, t_rel and r_rel averaged over all segments (KITTI
    devkit `evaluate_odometry.cpp`, kitti-odom-eval). `variant="tartanvo"`: starts at every frame, the
    errors averaged per length and then over the lengths that have segments (TartanVO's
    `evaluate_kitti.evaluate`). NaN results when no segment fits (the ground truth is shorter than the
    shortest length).
    """
    _check_matched(est, gt)
    if variant not in KITTI_VARIANTS:
        raise ValueError(f"KITTI variant must be one of {KITTI_VARIANTS}, got {variant!r}")
    if step is None:
        step = KITTI_DEVKIT_STEP if variant == "devkit" else 1
    lengths = tuple(float(x) for x in lengths)
    first, last, length = kitti_segments(gt, lengths, step, frame_ids)
    if first.size == 0:
        nan = float("nan")
        return KittiResult(variant, nan, nan, 0, lengths, {})
    E, G = est.T_w_c, gt.T_w_c
    inv_E = _inverse(E, inverse)
    inv_G = _inverse(G, inverse)
    d_gt = inv_G[first] @ G[last]
    d_est = inv_E[first] @ E[last]
    err = _inverse(d_est, inverse) @ d_gt
    r_err = angle_trace(err[:, :3, :3]) / length
    t_err = np.linalg.norm(err[:, :3, 3], axis=1) / length
    if variant == "devkit":
        r = float(np.mean(r_err))
        t = float(np.mean(t_err))
    else:
        r_means, t_means = [], []
        for L in lengths:  # 8 lengths, not segments
            sel = np.abs(length - L) < 0.1
            if sel.any():
                r_means.append(np.sum(r_err[sel]) / sel.sum())
                t_means.append(np.sum(t_err[sel]) / sel.sum())
        r = float(np.mean(r_means))
        t = float(np.mean(t_means))
    segments = {"first": first, "last": last, "length": length, "r_err_rad_per_m": r_err, "t_err_per_m": t_err}
    return KittiResult(variant, 100.0 * t, float(np.degrees(r)) * 100.0, int(first.size), lengths, segments)
