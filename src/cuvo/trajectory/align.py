"""Aligning an estimate to its ground truth: Umeyama SE(3)/Sim(3), origin alignment, TartanVO's Horn
variant, and the per-frame ground-truth scale of TartanVO's monocular test script.

Every function takes two trajectories of matched poses (same length, k-th poses belong together, see
`cuvo.trajectory.associate`) and returns an `Alignment` (a similarity x -> s R x + t of the estimate's world)
or a new trajectory. Nothing is changed in place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from cuvo.errors import UserError
from cuvo.geometry import se3_inverse
from cuvo.trajectory.trajectory import Trajectory

#: TartanVO ignores ground-truth steps shorter than this (m) when it estimates its RPE/KITTI scale
TARTANVO_MIN_STEP = 1e-4


#: a singular value of the Umeyama cross-covariance counts as zero below this fraction of the largest
#: (evo counts those below machine epsilon; the relative bound also catches a line that rounding bent)
DEGENERATE_RTOL = 1e-10


class AlignmentError(UserError):
    """The trajectories cannot be aligned (too few or degenerate positions)."""


class DegenerateAlignmentError(AlignmentError):
    """The positions lie on a line or a point: the Umeyama rotation is not determined (evo refuses this)."""


@dataclass(frozen=True)
class Alignment:
    """A similarity applied to the estimate: positions `s R p + t`, rotations `R @ R_i`."""

    method: str
    rotation: np.ndarray
    translation: np.ndarray
    scale: float = 1.0
    degenerate: bool = False  # computed although the positions were degenerate (allow_degenerate=True)
    num_aligned: int | None = None  # Umeyama on the first num_aligned matched poses only (evo --n_to_align)
    ill_conditioned: bool = False  # positions nearly on a line: the rotation about it is poorly determined

    @property
    def warning(self) -> str | None:
        """One line for the user when the fit is degenerate or ill-conditioned (`alignment_condition`), else None."""
        if self.degenerate:
            return "degenerate alignment: the positions lie on a line, the rotation about it is arbitrary"
        if self.ill_conditioned:
            return ("ill-conditioned alignment: the positions lie nearly on a line (spread across it below "
                    f"{ILL_CONDITIONED_SPREAD:.0%} of the spread along it), so the fitted rotation about that line "
                    "and the ATE rotation are unreliable")
        return None

    def apply(self, traj: Trajectory) -> Trajectory:
        """The aligned copy of `traj` (a new trajectory)."""
        return traj.sim3_transformed(self.rotation, self.translation, self.scale)

    @property
    def matrix(self) -> np.ndarray:
        """4x4 similarity matrix [[s R, t], [0, 1]]."""
        M = np.eye(4)
        M[:3, :3] = self.scale * self.rotation
        M[:3, 3] = self.translation
        return M

    def to_dict(self) -> dict:
        return {
            "method": self.method,
            "rotation": self.rotation.tolist(),
            "translation": self.translation.tolist(),
            "scale": float(self.scale),
        }


def identity_alignment(method: str = "none") -> Alignment:
    return Alignment(method, np.eye(3), np.zeros(3), 1.0)


def _check_pair(est: Trajectory, gt: Trajectory, need: int = 1) -> None:
    if est.num_poses != gt.num_poses:
        raise ValueError(f"alignment needs matched trajectories, got {est.num_poses} and {gt.num_poses} poses")
    if est.num_poses < need:
        raise AlignmentError(f"alignment needs at least {need} matched poses, got {est.num_poses}")


def covariance_rank(D: np.ndarray) -> int:
    """Rank of the Umeyama cross-covariance from its singular values `D` (3,), descending: the count of
    values above machine epsilon (evo's test) and above `DEGENERATE_RTOL` times the largest."""
    D = np.asarray(D, dtype=np.float64)
    bound = max(np.finfo(np.float64).eps, DEGENERATE_RTOL * float(D.max(initial=0.0)))
    return int(np.count_nonzero(D > bound))


def umeyama(
    src: np.ndarray, dst: np.ndarray, with_scale: bool = False, *, allow_degenerate: bool = False
) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares similarity (Umeyama 1991) with `dst ≈ s R src + t`, for (N,3) point sets.

    Same formulas as evo's `umeyama_alignment`: covariance `1/n Σ (y - ȳ)(x - x̄)^T = U D V^T`,
    `R = U S V^T` (S flips the last axis on a reflection), `s = tr(D S) / σ_x²` (1 without scale),
    `t = ȳ - s R x̄`. Like evo, a covariance of rank < 2 (positions on a line or a point: the rotation
    about that line is arbitrary) raises `DegenerateAlignmentError`, unless `allow_degenerate`.
    """
    x = np.asarray(src, dtype=np.float64)
    y = np.asarray(dst, dtype=np.float64)
    n = x.shape[0]
    mean_x = x.mean(axis=0)
    mean_y = y.mean(axis=0)
    xc = x - mean_x
    yc = y - mean_y
    sigma_x = float((xc * xc).sum()) / n
    cov = yc.T @ xc / n
    U, D, Vt = np.linalg.svd(cov)
    rank = covariance_rank(D)
    if rank < 2 and not allow_degenerate:
        raise DegenerateAlignmentError(
            f"degenerate alignment: the {n} matched positions lie on a {'point' if rank == 0 else 'line'} "
            f"(covariance rank {rank} < 2), so the Umeyama rotation is not determined"
        )
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0.0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    if with_scale:
        if sigma_x <= 0.0:
            raise AlignmentError("cannot estimate a scale: all estimated positions are identical")
        s = float(np.trace(np.diag(D) @ S)) / sigma_x
        if not s > 0:
            raise AlignmentError(f"degenerate Sim(3) alignment (scale {s})")
    else:
        s = 1.0
    t = mean_y - s * R @ mean_x
    return R, t, s


def _check_spread(est: Trajectory, gt: Trajectory) -> None:
    for name, traj in (("estimate", est), ("ground truth", gt)):
        if np.ptp(traj.positions, axis=0).max() == 0.0:
            raise AlignmentError(f"cannot align: all matched {name} positions are identical")


def _first(traj: Trajectory, n: int | None) -> Trajectory:
    if n is None:
        return traj
    n = int(n)
    if not 1 <= n <= traj.num_poses:
        raise AlignmentError(f"cannot align on the first {n} poses: {traj.num_poses} poses are matched")
    return traj[:n]


def align_se3(est: Trajectory, gt: Trajectory, *, n: int | None = None, allow_degenerate: bool = False) -> Alignment:
    """Rigid Umeyama alignment of the estimate's positions to the ground truth's (evo `-a`).

    `n`: fit on the first `n` matched poses only (evo `--n_to_align`); the alignment applies to all.
    `allow_degenerate`: see `umeyama`; the result is then marked `degenerate`.
    """
    _check_pair(est, gt, 2)
    e, g = _first(est, n), _first(gt, n)
    _check_spread(e, g)
    condition = alignment_condition(e, g)
    R, t, _ = umeyama(e.positions, g.positions, with_scale=False, allow_degenerate=allow_degenerate)
    return Alignment("se3", R, t, 1.0, condition.degenerate, n, condition.ill_conditioned)


def align_sim3(est: Trajectory, gt: Trajectory, *, n: int | None = None, allow_degenerate: bool = False) -> Alignment:
    """Umeyama alignment with scale (evo `-as`, kitti-odom-eval `--align 7dof`); `n`, `allow_degenerate` as
    `align_se3`."""
    _check_pair(est, gt, 2)
    e, g = _first(est, n), _first(gt, n)
    _check_spread(e, g)
    condition = alignment_condition(e, g)
    R, t, s = umeyama(e.positions, g.positions, with_scale=True, allow_degenerate=allow_degenerate)
    return Alignment("sim3", R, t, s, condition.degenerate, n, condition.ill_conditioned)


ILL_CONDITIONED_SPREAD = 0.02
"""An alignment is ill-conditioned when the matched positions' spread across their main direction is below this
share of the spread along it (square root of the ratio of the second to the first singular value of their
cross-covariance). The 51-frame KITTI 06 clip, a straight road, has 0.0025: there a Sim(3) fit gave an ATE of
0.056 m beside an ATE rotation of 174 deg."""


@dataclass(frozen=True)
class AlignmentCondition:
    """How well matched positions determine a rigid or similarity fit (`alignment_condition`)."""

    degenerate: bool
    """The positions lie on a line or a point (covariance rank < 2): the rotation about the line is arbitrary."""
    ill_conditioned: bool
    """Not degenerate, but the spread across the main direction is below `ILL_CONDITIONED_SPREAD` of the spread
    along it."""
    spread_ratio: float
    """sqrt(d2 / d1) of the cross-covariance's singular values (0 on a line)."""


def alignment_condition(est: Trajectory, gt: Trajectory) -> AlignmentCondition:
    """The one rule for degenerate and ill-conditioned alignments, applied by every fit of this module and so
    by every caller that evaluates (`cuvo eval` refuses what is degenerate; the others mark it)."""
    x, y = est.positions, gt.positions
    cov = (y - y.mean(axis=0)).T @ (x - x.mean(axis=0)) / x.shape[0]
    D = np.linalg.svd(cov, compute_uv=False)
    degenerate = covariance_rank(D) < 2
    ratio = float(np.sqrt(max(D[1], 0.0) / D[0])) if D[0] > 0 else 0.0
    return AlignmentCondition(degenerate, not degenerate and ratio < ILL_CONDITIONED_SPREAD, ratio)



def align_origin(est: Trajectory, gt: Trajectory, with_scale: bool = False, index: int = 0) -> Alignment:
    """Make pose `index` of the estimate coincide with that of the ground truth (`T = G_k inv(E_k)`).

    With `with_scale`, the positions relative to that pose are also scaled by the least-squares factor
    `s = Σ p·q / Σ p·p` (p, q: estimated / true positions in the frame of pose `index`), which is
    kitti-odom-eval's `--align scale`.
    """
    _check_pair(est, gt, 1)
    E = est.T_w_c[index]
    G = gt.T_w_c[index]
    E_inv = se3_inverse(torch.from_numpy(E.copy())).numpy()
    G_inv = se3_inverse(torch.from_numpy(G.copy())).numpy()
    R = G[:3, :3] @ E_inv[:3, :3]
    if with_scale:
        p = est.positions @ E_inv[:3, :3].T + E_inv[:3, 3]
        q = gt.positions @ G_inv[:3, :3].T + G_inv[:3, 3]
        denom = float((p * p).sum())
        if denom <= 0.0:
            raise AlignmentError("cannot estimate a scale: all estimated positions are identical")
        s = float((p * q).sum()) / denom
        if not s > 0:
            raise AlignmentError(f"degenerate scale alignment (scale {s})")
    else:
        s = 1.0
    t = G[:3, 3] - s * R @ E[:3, 3]
    return Alignment("origin-scale" if with_scale else "origin", R, t, s)


def align_horn_tartanvo(est: Trajectory, gt: Trajectory, *, allow_degenerate: bool = False) -> Alignment:
    """TartanVO's ATE alignment (`evaluate_ate_scale.align(gt, est, calc_scale=True)`).

    The rotation is Horn's/Umeyama's; the scale is applied to the estimate and is
    `s = Σ|g̃|² / Σ ẽ·(Rᵀ g̃)` (centred positions g̃, ẽ), the inverse of the least-squares factor that maps the
    ground truth onto the estimate. It differs from Umeyama's Sim(3) scale `Σ g̃·(R ẽ) / Σ|ẽ|²` unless the
    fit is exact. Errors come out in ground-truth units.
    """
    _check_pair(est, gt, 2)
    _check_spread(est, gt)
    condition = alignment_condition(est, gt)
    R, _, _ = umeyama(est.positions, gt.positions, with_scale=False, allow_degenerate=allow_degenerate)
    e = est.positions
    g = gt.positions
    ec = e - e.mean(axis=0)
    gc = g - g.mean(axis=0)
    dots = float((ec * (gc @ R)).sum())  # Σ ẽ · (Rᵀ g̃)
    if not dots > 0:
        raise AlignmentError(f"degenerate TartanVO alignment (Σ e·Rᵀg = {dots})")
    s = float((gc * gc).sum()) / dots
    t = g.mean(axis=0) - s * R @ e.mean(axis=0)
    return Alignment("horn-tartanvo", R, t, s, condition.degenerate, None, condition.ill_conditioned)


def tartanvo_scale(est: Trajectory, gt: Trajectory, min_step: float = TARTANVO_MIN_STEP) -> float:
    """The factor TartanVO applies to the estimate before its RPE and KITTI metrics.

    `1 / mean(|Δp_est| / |Δp_gt|)` over consecutive steps whose ground-truth length exceeds `min_step`
    (`trajectory_transform.rescale`).
    """
    _check_pair(est, gt, 2)
    d_est = est.step_lengths
    d_gt = gt.step_lengths
    mask = d_gt > min_step
    if not mask.any():
        raise AlignmentError(f"cannot estimate a scale: no ground-truth step is longer than {min_step} m")
    ratio = float(np.mean(d_est[mask] / d_gt[mask]))
    if not ratio > 0:
        raise AlignmentError("cannot estimate a scale: the estimate does not move")
    return 1.0 / ratio


def rescale_per_frame(est: Trajectory, gt: Trajectory) -> Trajectory:
    """`--gt-scale per-frame`: give every estimated step the length of the ground-truth step.

    Each consecutive motion `inv(E_i) E_(i+1)` keeps its rotation and translation direction, its translation
    is rescaled to `|t_gt|` (TartanVO's test script for monocular runs), and the motions are recomposed from
    the first estimated pose. A step of zero estimated length stays zero (it has no direction).
    """
    _check_pair(est, gt, 1)
    if est.num_poses == 1:
        return est
    m_est = est.relative_motions(1)
    m_gt = gt.relative_motions(1)
    n_est = np.linalg.norm(m_est[:, :3, 3], axis=1)
    n_gt = np.linalg.norm(m_gt[:, :3, 3], axis=1)
    factor = np.divide(n_gt, n_est, out=np.zeros_like(n_gt), where=n_est > 0)
    m_new = m_est.copy()
    m_new[:, :3, 3] *= factor[:, None]
    return Trajectory.from_motions(m_new, T_w_c0=est.T_w_c[0], timestamps=est.timestamps)
