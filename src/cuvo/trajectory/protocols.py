"""Named evaluation protocols and the single-pair evaluation that `cuvo eval` (and multi-sequence reports)
build on.

A protocol says how the estimate is brought into the ground truth's frame and scale before the metrics:

| protocol | alignment of the estimate | RPE / KITTI computed on |
|---|---|---|
| `none` | none (the files share a world frame) | the estimate as given |
| `origin` | first matched poses made equal (`G_0 inv(E_0)`) | the aligned estimate |
| `origin-scale` | `origin` + least-squares scale of the positions relative to the first pose (kitti-odom-eval `--align scale`) | the aligned estimate |
| `se3` | Umeyama rigid (evo `-a`, kitti-odom-eval `6dof`) | the aligned estimate |
| `sim3` | Umeyama with scale (evo `-as`, kitti-odom-eval `7dof`) | the aligned estimate |
| `tartanvo` | TartanVO's evaluator: Horn rotation + scale applied to the estimate, for the ATE | the estimate scaled by TartanVO's mean step ratio; RPE over all pose pairs (TartanVO's `evaluate_rpe`); KITTI `tartanvo` variant by default |

Independently, `gt_scale="per-frame"` first gives every estimated step the ground-truth step length
(TartanVO's monocular test script), and `frame="first"` re-expresses both trajectories relative to their
first matched pose before anything else (kitti-odom-eval; the default of the `origin` protocols). Every
`EvalResult` records its protocol, gt-scale option, frame and RPE angle convention.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from cuvo.errors import UserError
from cuvo.trajectory.align import (
    Alignment,
    DegenerateAlignmentError,
    align_horn_tartanvo,
    align_origin,
    align_se3,
    align_sim3,
    identity_alignment,
    rescale_per_frame,
    tartanvo_scale,
)
from cuvo.trajectory.associate import DEFAULT_MAX_DIFF, associate, match_by_index, matched_pair, pose_pairing
from cuvo.trajectory.metrics import (
    KITTI_LENGTHS,
    KITTI_VARIANTS,
    ErrorStats,
    KittiResult,
    RpeResult,
    angle_log,
    ate,
    kitti_metrics,
    rpe,
    rpe_tartanvo,
)
from cuvo.trajectory.trajectory import Trajectory

PROTOCOLS = ("none", "origin", "origin-scale", "se3", "sim3", "tartanvo")
GT_SCALES = ("none", "per-frame")
RPE_ANGLES = ("log", "trace")
RPE_UNITS = ("frames", "m")
FRAMES = ("world", "first")
#: the protocols whose alignment is an Umeyama fit (the ones `n_to_align` applies to, as in evo)
UMEYAMA_PROTOCOLS = ("se3", "sim3")

#: one-line descriptions (table headers, docs)
PROTOCOL_DESCRIPTIONS = {
    "none": "no alignment",
    "origin": "first poses aligned",
    "origin-scale": "first poses aligned + least-squares scale",
    "se3": "Umeyama SE(3) alignment",
    "sim3": "Umeyama Sim(3) alignment (with scale)",
    "tartanvo": "TartanVO evaluator (Horn alignment, scale applied to the estimate)",
}

#: the KITTI metrics are reported when the matched ground truth is at least this long (m)
KITTI_MIN_LENGTH = 100.0


@dataclass(frozen=True)
class EvalResult:
    """The result of evaluating one estimate against its ground truth under a named protocol."""

    protocol: str
    gt_scale: str
    num_poses: int  # poses in the estimate
    num_gt_poses: int
    matched: int
    ate: ErrorStats
    ate_rot: ErrorStats  # deg: angle of inv(E_i) G_i after the alignment (evo_ape --pose_relation angle_deg)
    rpe: RpeResult
    kitti: KittiResult | None
    alignment: Alignment
    rpe_angle: str
    frame: str
    est_aligned: Trajectory = field(repr=False)
    gt_matched: Trajectory = field(repr=False)
    ate_errors: np.ndarray = field(repr=False)
    ate_rot_errors_deg: np.ndarray = field(repr=False)
    notes: tuple[str, ...] = ()  # warnings about the input (e.g. repeated timestamps), one line each
    match: str = "matched"  # how the poses were paired: "time", "index", or "matched" (given matched)

    @property
    def degenerate(self) -> bool:
        """True when the alignment was computed on degenerate positions (`allow_degenerate`)."""
        return bool(self.alignment.degenerate)

    @property
    def ill_conditioned(self) -> bool:
        """True when the positions lie nearly on a line (`cuvo.trajectory.align.alignment_condition`)."""
        return bool(self.alignment.ill_conditioned)

    @property
    def alignment_warning(self) -> str | None:
        """The alignment's one-line warning (degenerate or ill-conditioned), None when the fit is sound."""
        return self.alignment.warning

    def to_dict(self) -> dict:
        """The `--json` record: `protocol, gt_scale, num_poses, matched, ate, ate_rot_deg, rpe[, kitti],
        degenerate` (`num_aligned` too when the alignment used only the first poses)."""
        out = {
            "protocol": self.protocol,
            "gt_scale": self.gt_scale,
            "num_poses": self.num_poses,
            "matched": self.matched,
            "ate": self.ate.to_dict(),
            "ate_rot_deg": self.ate_rot.to_dict(),
            "rpe": self.rpe.to_dict(),
        }
        if self.kitti is not None:
            out["kitti"] = self.kitti.to_dict()
        out["degenerate"] = self.degenerate
        out["ill_conditioned"] = self.ill_conditioned
        if self.alignment.num_aligned is not None:
            out["num_aligned"] = int(self.alignment.num_aligned)
        return json_safe(out)


def json_safe(obj):
    """`obj` with numpy scalars as Python numbers and non-finite floats as None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return None if not np.isfinite(obj) else float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def check_options(protocol: str, gt_scale: str = "none", kitti: str | None = None, rpe_angle: str | None = None):
    if protocol not in PROTOCOLS:
        raise UserError(f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")
    if gt_scale not in GT_SCALES:
        raise UserError(f"unknown gt-scale option {gt_scale!r}; choose one of {', '.join(GT_SCALES)}")
    if kitti is not None and kitti not in KITTI_VARIANTS:
        raise UserError(f"unknown KITTI variant {kitti!r}; choose one of {', '.join(KITTI_VARIANTS)}")
    if rpe_angle is not None and rpe_angle not in RPE_ANGLES:
        raise UserError(f"unknown RPE angle {rpe_angle!r}; choose one of {', '.join(RPE_ANGLES)}")


def align_for_protocol(
    est: Trajectory, gt: Trajectory, protocol: str, *, n_to_align: int | None = None, allow_degenerate: bool = False
) -> Alignment:
    """The alignment a protocol applies to the (matched) estimate before its ATE.

    `n_to_align`: the Umeyama protocols (se3, sim3) fit on the first N matched poses only (evo
    `--n_to_align`). `allow_degenerate`: compute an Umeyama/Horn fit on positions that lie on a line instead
    of refusing it (the result is marked degenerate).
    """
    if n_to_align is not None and protocol not in UMEYAMA_PROTOCOLS:
        raise UserError(
            f"--n-to-align applies to the Umeyama protocols ({', '.join(UMEYAMA_PROTOCOLS)}), not {protocol}"
        )
    if protocol == "none":
        return identity_alignment("none")
    if protocol == "origin":
        return align_origin(est, gt, with_scale=False)
    if protocol == "origin-scale":
        return align_origin(est, gt, with_scale=True)
    if n_to_align is not None and not 2 <= int(n_to_align) <= est.num_poses:
        raise UserError(f"--n-to-align {n_to_align}: needs 2 to {est.num_poses} (the matched poses)")
    if protocol == "se3":
        return align_se3(est, gt, n=n_to_align, allow_degenerate=allow_degenerate)
    if protocol == "sim3":
        return align_sim3(est, gt, n=n_to_align, allow_degenerate=allow_degenerate)
    if protocol == "tartanvo":
        return align_horn_tartanvo(est, gt, allow_degenerate=allow_degenerate)
    raise UserError(f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")


def _auto_frame_ids(gt: Trajectory):
    """Ground-truth frame numbers for the KITTI devkit starts, when the timestamps are frame indices."""
    t = gt.timestamps
    if np.all(t >= 0) and np.all(t == np.round(t)):
        return t.astype(np.int64)
    return None


def evaluate_matched(
    est: Trajectory,
    gt: Trajectory,
    *,
    protocol: str = "sim3",
    gt_scale: str = "none",
    rpe_delta: float | None = None,
    rpe_unit: str = "frames",
    kitti: str | None = None,
    rpe_angle: str | None = None,
    frame: str | None = None,
    n_to_align: int | None = None,
    allow_degenerate: bool = True,
    kitti_lengths=KITTI_LENGTHS,
    kitti_frame_ids="auto",
    num_poses: int | None = None,
    num_gt_poses: int | None = None,
) -> EvalResult:
    """Evaluate matched trajectories (same length, k-th poses belong together).

    `rpe_delta`: frame delta (default 1; under `tartanvo` the default is TartanVO's all-pairs RPE), or with
    `rpe_unit="m"` the travelled distance in metres (evo's `--delta_unit m`: consecutive pairs along the
    estimate's path). A delta too long for any pair is refused. `n_to_align`, `allow_degenerate`: see
    `align_for_protocol`; the library default evaluates a degenerate alignment and marks the result
    (`EvalResult.degenerate`), `cuvo eval` refuses it unless `--allow-degenerate`.
    `kitti`: `devkit` or `tartanvo` (default: `tartanvo` under the `tartanvo` protocol, else `devkit`);
    reported only when the matched ground truth is at least 100 m long. `rpe_angle`: `log` (evo, default)
    or `trace` (kitti-odom-eval / TUM scripts; always used by `tartanvo`). `kitti_frame_ids`: frame numbers
    for the devkit's "every 10 frames" starts; "auto" uses the ground-truth timestamps when they are frame
    indices (KITTI files), else the matched order. `frame`: `world` evaluates in the ground truth's world
    frame; `first` first re-expresses both trajectories relative to their first matched pose
    (`np.linalg.inv(T_0) @ T_i`, as kitti-odom-eval does before every alignment); default `first` for the
    `origin` protocols, `world` otherwise.
    """
    check_options(protocol, gt_scale, kitti, rpe_angle)
    if rpe_unit not in RPE_UNITS:
        raise UserError(f"unknown RPE unit {rpe_unit!r}; choose one of {', '.join(RPE_UNITS)}")
    if rpe_unit == "m" and rpe_delta is None:
        raise UserError("--rpe-unit m needs --rpe-delta (a distance in metres)")
    if rpe_unit == "m" and protocol == "tartanvo":
        raise UserError("the tartanvo protocol uses TartanVO's RPE over frame pairs; --rpe-unit m does not apply")
    if rpe_delta is not None and not (np.isfinite(rpe_delta) and rpe_delta > 0):
        raise UserError(f"--rpe-delta must be a positive number, got {rpe_delta}")
    if rpe_unit == "frames" and rpe_delta is not None and rpe_delta != int(rpe_delta):
        raise UserError(f"--rpe-delta in frames must be a whole number, got {rpe_delta}")
    if protocol == "tartanvo" and rpe_angle == "log":
        raise UserError("the tartanvo protocol uses TartanVO's RPE, whose rotation angle is the trace formula")
    if est.num_poses != gt.num_poses:
        raise ValueError(f"evaluate_matched needs matched trajectories, got {est.num_poses} and {gt.num_poses}")
    if est.num_poses < 2:
        raise UserError(f"only {est.num_poses} matched pose(s); at least 2 are needed for an evaluation")
    if frame is None:
        frame = "first" if protocol in ("origin", "origin-scale") else "world"
    if frame not in FRAMES:
        raise UserError(f"unknown frame {frame!r}; choose one of {', '.join(FRAMES)}")
    if frame == "first":
        est = est.relative_to_first("general")
        gt = gt.relative_to_first("general")
    if gt_scale == "per-frame":
        est = rescale_per_frame(est, gt)
    alignment = align_for_protocol(est, gt, protocol, n_to_align=n_to_align, allow_degenerate=allow_degenerate)
    est_aligned = alignment.apply(est)
    ate_res = ate(est_aligned, gt)
    ate_rot_deg = ate_rotation_deg(est_aligned, gt)
    if protocol == "tartanvo":
        est_rel = est.scaled(tartanvo_scale(est, gt))  # RPE/KITTI: TartanVO's step-ratio scale, no alignment
        rpe_res = rpe_tartanvo(est_rel, gt, delta=rpe_delta)
        angle = "trace"
        kitti_variant = kitti or "tartanvo"
    else:
        est_rel = est_aligned
        angle = rpe_angle or "log"
        if rpe_unit == "m":
            rpe_res = rpe(est_rel, gt, float(rpe_delta), "m", angle=angle)
        else:
            rpe_res = rpe(est_rel, gt, 1 if rpe_delta is None else int(rpe_delta), "frames", angle=angle)
        kitti_variant = kitti or "devkit"
    if rpe_res.trans.num == 0:
        if rpe_unit == "m":
            raise UserError(
                f"--rpe-delta {rpe_delta:g} m is longer than the estimate's matched path "
                f"({est_rel.length_m:.3f} m): no RPE pair"
            )
        raise UserError(
            f"--rpe-delta {int(rpe_delta)} frames needs more than {int(rpe_delta)} matched poses, "
            f"got {est.num_poses}: no RPE pair"
        )
    kitti_res = None
    if gt.length_m >= min(float(x) for x in kitti_lengths):
        auto = isinstance(kitti_frame_ids, str) and kitti_frame_ids == "auto"
        frame_ids = _auto_frame_ids(gt) if auto else kitti_frame_ids
        kitti_res = kitti_metrics(est_rel, gt, kitti_variant, kitti_lengths, frame_ids)
    return EvalResult(
        protocol=protocol,
        gt_scale=gt_scale,
        num_poses=int(est.num_poses if num_poses is None else num_poses),
        num_gt_poses=int(gt.num_poses if num_gt_poses is None else num_gt_poses),
        matched=int(est.num_poses),
        ate=ate_res.stats,
        ate_rot=ErrorStats.from_errors(ate_rot_deg),
        rpe=rpe_res,
        kitti=kitti_res,
        alignment=alignment,
        rpe_angle=angle,
        frame=frame,
        est_aligned=est_aligned,
        gt_matched=gt,
        ate_errors=ate_res.errors,
        ate_rot_errors_deg=ate_rot_deg,
    )


def ate_rotation_deg(est_aligned: Trajectory, gt: Trajectory) -> np.ndarray:
    """(N,) degrees: the angle of `inv(E_i) G_i` of matched poses (evo's APE "rotation angle in degrees",
    rotation-vector angle)."""
    R_err = np.einsum("nji,njk->nik", est_aligned.rotations, gt.rotations)  # R_est^T R_gt
    return np.degrees(angle_log(R_err))


def evaluate_pair(
    est: Trajectory,
    gt: Trajectory,
    *,
    protocol: str = "sim3",
    gt_scale: str = "none",
    max_diff: float = DEFAULT_MAX_DIFF,
    offset: float = 0.0,
    match: str = "time",
    rpe_delta: float | None = None,
    kitti: str | None = None,
    rpe_angle: str | None = None,
    est_name: str = "estimate",
    gt_name: str = "ground truth",
    **kwargs,
) -> EvalResult:
    """Associate `est` with `gt` and evaluate under `protocol` (see `evaluate_matched`).

    `match="time"`: nearest timestamps within `max_diff` s after adding `offset` to the estimate's
    (evo's association); `match="index"`: pose by pose, for files without time (both must have the same
    number of poses).
    """
    check_options(protocol, gt_scale, kitti, rpe_angle)
    if match == "index":
        if offset:
            raise UserError(
                f"{est_name} and {gt_name} have no timestamps (matched pose by pose); a time offset cannot apply"
            )
        assoc = match_by_index(est, gt, est_name=est_name, gt_name=gt_name)
    elif match == "time":
        assoc = associate(est, gt, max_diff, offset, est_name=est_name, gt_name=gt_name, min_matches=2)
    else:
        raise ValueError(f"match must be 'time' or 'index', got {match!r}")
    e, g = matched_pair(est, gt, assoc)
    try:
        result = evaluate_matched(
            e,
            g,
            protocol=protocol,
            gt_scale=gt_scale,
            rpe_delta=rpe_delta,
            kitti=kitti,
            rpe_angle=rpe_angle,
            num_poses=est.num_poses,
            num_gt_poses=gt.num_poses,
            **kwargs,
        )
    except DegenerateAlignmentError as exc:
        raise DegenerateAlignmentError(f"{est_name}: {exc}") from None
    return replace(result, match=match)


def format_table(result: EvalResult, est_name: str | None = None, gt_name: str | None = None) -> str:
    """A short text table of one result, with the protocol in its header."""
    lines = [
        f"protocol: {result.protocol} ({PROTOCOL_DESCRIPTIONS[result.protocol]}), gt-scale: {result.gt_scale}",
    ]
    if est_name or gt_name:
        lines.append(f"estimate: {est_name}  ground truth: {gt_name}")
    lines.append(
        f"matched {result.matched} of {result.num_poses} estimated poses "
        f"(ground truth: {result.num_gt_poses} poses, {result.gt_matched.length_m:.2f} m matched)"
    )
    if result.alignment.method != "none":
        where = "first-pose frames" if result.frame == "first" else "world frame"
        on = "" if result.alignment.num_aligned is None else f" on the first {result.alignment.num_aligned} poses"
        lines.append(
            f"alignment: {result.alignment.method} in the {where}{on}, scale {result.alignment.scale:.6g}"
            + (" (DEGENERATE: positions on a line, the rotation is not determined)" if result.degenerate else "")
        )
    rp = result.rpe
    if rp.unit == "pairs":
        rpe_label = f"{rp.delta} pose pairs"
    elif rp.unit == "m":
        rpe_label = f"delta {rp.delta:g} m ({rp.trans.num} pairs along the estimate's path)"
    else:
        rpe_label = f"delta {rp.delta} {'frame' if rp.delta == 1 else 'frames'}"
    header = f"{'metric':<22}" + "".join(f"{k:>11}" for k in ("rmse", "mean", "median", "std", "min", "max"))
    lines.append(header)
    for label, st in (
        ("ATE [m]", result.ate),
        ("ATE rot [deg]", result.ate_rot),
        ("RPE trans [m]", rp.trans),
        ("RPE rot [deg]", rp.rot_deg),
    ):
        lines.append(f"{label:<22}" + "".join(f"{v:>11.6f}" for v in st.to_dict().values()))
    lines.append(f"RPE over {rpe_label}, rotation angle: {result.rpe_angle}")
    if result.kitti is not None:
        k = result.kitti
        lines.append(
            f"KITTI ({k.variant}, {k.num_segments} segments of {min(k.lengths):g}-{max(k.lengths):g} m): "
            f"t_rel {k.t_rel_pct:.4f} %  r_rel {k.r_rel_deg_per_100m:.4f} deg/100m"
        )
    else:
        lines.append(f"KITTI: not computed (matched ground truth shorter than {KITTI_MIN_LENGTH:g} m)")
    return "\n".join(lines)


def load_trajectory(path, fmt: str | None = None, *, times_path=None) -> tuple[Trajectory, str, bool]:
    """Read `path` (format guessed from its content when `fmt` is None).

    Returns (trajectory, format name, timestamps_are_frame_indices).
    """
    from cuvo.trajectory import io

    name = fmt or io.detect_format(path)
    kwargs = {"times_path": times_path} if times_path is not None and name == "kitti" else {}
    if times_path is not None and name != "kitti":
        raise UserError(f"a times file is only used with the kitti format, not {name}")
    traj = io.read_trajectory(path, name, **kwargs)
    implicit = times_path is None and io.timestamps_are_frame_indices(path, name)
    return traj, name, implicit


def repeated_timestamps_note(traj: Trajectory, name: str) -> str | None:
    """The one-line warning for a trajectory with repeated timestamps (None without repeats)."""
    count = traj.num_repeated_timestamps
    if count == 0:
        return None
    i = int(np.argmax(np.diff(traj.timestamps) == 0)) + 1
    return (
        f"{name}: {count} repeated timestamp(s) (first: pose {i} at t={float(traj.timestamps[i])!r}); "
        "kept and associated by nearest timestamp, as evo does"
    )


def evaluate_files(
    est_path,
    gt_path,
    *,
    fmt: str | None = None,
    est_fmt: str | None = None,
    est_times=None,
    gt_times=None,
    **options,
) -> EvalResult:
    """Read an estimate and its ground truth and evaluate them (`evaluate_pair` options in `options`).

    `fmt` is the ground truth's format and, unless `est_fmt` is given, the estimate's; None guesses each
    from its content. The poses are paired by `cuvo.trajectory.associate.pose_pairing`: pose by pose when a
    file has no time (KITTI without times file, TartanAir) and both have the same length, else by timestamp. Repeated
    timestamps give one note each in `EvalResult.notes`.
    """
    est, _, est_implicit = load_trajectory(est_path, est_fmt or fmt, times_path=est_times)
    gt, _, gt_implicit = load_trajectory(gt_path, fmt, times_path=gt_times)
    match = pose_pairing(est_implicit, gt_implicit, est.num_poses, gt.num_poses)
    result = evaluate_pair(est, gt, match=match, est_name=str(est_path), gt_name=str(gt_path), **options)
    notes = tuple(n for n in (repeated_timestamps_note(est, str(est_path)),
                              repeated_timestamps_note(gt, str(gt_path))) if n)
    return replace(result, notes=result.notes + notes)
