"""The validation protocol: every model, recipe and setting is chosen on these clips, never on a test clip.

Validation = the real clips with ground truth in the shared data folder (`VALIDATION_CLIPS`: KITTI odometry
06 frames 0-50, driving; TUM RGB-D fr1/rpy frames 200-259, hand-held and rotation-dominant, read through its
pinhole `calib.txt`, so its lens distortion is ignored) and rendered validation worlds of each motion kind
(`VALIDATION_WORLDS`, seeds that no training and no test table uses). The held-out render worlds of
`synthetic-baselines` (5004-5008) are test worlds and are reported separately.

Per clip, each method of `cuvo.experiments.baselines.run_methods` (pure CUVO, the model on DIS flow, the model on
the full field of view, the classical ORB + E VO, constant velocity) is scored under both protocols (ATE) and by
the per-frame RPE rotation. `pair_errors` gives, per pair, the rotation error next to the ground-truth rotation
and the model's uncertainty: the error analysis of docs/experiments.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

VALIDATION_CLIPS = ("kitti_odom_06_clip", "tum_fr1_rpy_clip")
"""The real validation clips (folders of the shared data folder, `cuvo.experiments.baselines.load_clip` layout)."""
VALIDATION_WORLDS = {"driving": (6001, 6002), "handheld": (6101, 6102)}
"""Rendered validation worlds by motion style: 24 frames of 448x640 (`render_clip`)."""
PURE, CLASSICAL = "{name}", "classical (ORB + E)"
"""The rows the targets compare: the pure CUVO model and the classical VO."""
ATE_KEY = "tartanvo+gt-scale"
"""The protocol of the ATE target: each step rescaled to the ground-truth step length (TartanVO)."""
ROT_KEY = "sim3"
"""The protocol whose RPE rotation is the per-frame one (δ = 1 frame; a rotation RPE does not change under the
global alignment, so this is the rotation error of each pair, as `pair_errors` computes it)."""
ROTATION_BINS_DEG = (0, 0.5, 1, 2, 4, 8)
"""Bins of a pair's true rotation angle for the error analysis (the last bin is open)."""
ROTATION_FACTOR = 2.0
"""Target: the model's per-frame RPE rotation at most this many times the classical VO's."""


@dataclass
class PairErrors:
    """Per consecutive pair of one trajectory against its ground truth."""

    gt_rotation_deg: np.ndarray
    """(N-1,) the ground-truth rotation angle of the pair."""
    rotation_error_deg: np.ndarray
    """(N-1,) the angle of inv(R_est) R_gt."""
    translation_dir_error_deg: np.ndarray
    """(N-1,) the angle between the estimated and true translation directions (NaN for a zero step)."""


def _angle_deg(R: np.ndarray) -> np.ndarray:
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def pair_errors(T_w_c_est: np.ndarray, T_w_c_gt: np.ndarray) -> PairErrors:
    """Per-pair errors of (N,4,4) camera-to-world poses matched by index (scale-free: directions and angles)."""
    est, gt = np.asarray(T_w_c_est, np.float64), np.asarray(T_w_c_gt, np.float64)
    if est.shape != gt.shape or est.ndim != 3 or est.shape[1:] != (4, 4) or len(est) < 2:
        raise ValueError(f"pair_errors: need two (N,4,4) pose arrays with N >= 2, got {est.shape} and {gt.shape}")
    rel_est = np.linalg.inv(est[:-1]) @ est[1:]
    rel_gt = np.linalg.inv(gt[:-1]) @ gt[1:]
    rot_err = _angle_deg(np.swapaxes(rel_est[:, :3, :3], -1, -2) @ rel_gt[:, :3, :3])
    t_est, t_gt = rel_est[:, :3, 3], rel_gt[:, :3, 3]
    norms = np.linalg.norm(t_est, axis=1) * np.linalg.norm(t_gt, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(norms > 0, np.sum(t_est * t_gt, axis=1) / norms, np.nan)
    return PairErrors(_angle_deg(rel_gt[:, :3, :3]), rot_err, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def binned(values: np.ndarray, by: np.ndarray, edges) -> list[dict]:
    """Median and count of `values` in bins of `by` (`edges` ascending; the last bin is open)."""
    rows = []
    edges = list(edges)
    for k, lo in enumerate(edges):
        hi = edges[k + 1] if k + 1 < len(edges) else np.inf
        sel = (by >= lo) & (by < hi)
        rows.append({"lo": float(lo), "hi": float(hi), "pairs": int(sel.sum()),
                     "median": float(np.median(values[sel])) if sel.any() else None})
    return rows


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation of two (N,) arrays (ties ranked by order; NaN pairs dropped)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    keep = np.isfinite(a) & np.isfinite(b)
    if keep.sum() < 3:
        return float("nan")
    ra = np.argsort(np.argsort(a[keep])).astype(np.float64)
    rb = np.argsort(np.argsort(b[keep])).astype(np.float64)
    return float(np.corrcoef(ra, rb)[0, 1])


def targets(clip_tables: dict) -> dict:
    """Whether the pure model meets the targets on each real clip: ATE (`ATE_KEY`) at most the classical VO's,
    and per-frame RPE rotation (`ROT_KEY`) at most `ROTATION_FACTOR` times it. `clip_tables`: {clip: table}, each
    table as `evaluate_methods` returns, with the model's row under `model_row`."""
    out = {}
    for clip, (table, model_row) in clip_tables.items():
        ate, ate_classical = table[model_row][ATE_KEY]["ate_rmse"], table[CLASSICAL][ATE_KEY]["ate_rmse"]
        rot, rot_classical = table[model_row][ROT_KEY]["rpe_rot_deg_rmse"], table[CLASSICAL][ROT_KEY]["rpe_rot_deg_rmse"]
        out[clip] = {"ate": ate, "ate_classical": ate_classical, "ate_met": bool(ate <= ate_classical),
                     "rpe_rot_deg": rot, "rpe_rot_deg_classical": rot_classical,
                     "rot_ratio": rot / max(rot_classical, 1e-12), "rot_met": bool(rot <= ROTATION_FACTOR * rot_classical)}
    return out


def selection_score(tables: dict, model_row: str) -> dict:
    """The rule that chooses between candidate models, to be fixed before the candidates are scored: first the number
    of `targets` met on the real clips (more is better), then the score S = the mean over every validation
    sequence (real clips and rendered worlds) of (ATE / ATE_classical + rot / rot_classical) / 2, with ATE under
    `ATE_KEY` and the per-frame RPE rotation (`ROT_KEY`); lower is better, 1 is the classical VO's level.
    `tables`: {sequence: `evaluate_methods` table}; `model_row`: the candidate's row."""
    per_sequence = {}
    for name, table in tables.items():
        model, classical = table[model_row], table[CLASSICAL]
        per_sequence[name] = 0.5 * (model[ATE_KEY]["ate_rmse"] / max(classical[ATE_KEY]["ate_rmse"], 1e-12)
                                    + model[ROT_KEY]["rpe_rot_deg_rmse"] / max(classical[ROT_KEY]["rpe_rot_deg_rmse"], 1e-12))
    met = targets({n: (t, model_row) for n, t in tables.items() if n in VALIDATION_CLIPS})
    return {"targets_met": sum(int(v["ate_met"]) + int(v["rot_met"]) for v in met.values()),
            "score": float(np.mean(list(per_sequence.values()))), "per_sequence": per_sequence}
