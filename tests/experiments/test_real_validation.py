"""The validation protocol's per-pair errors and targets (cuvo.experiments.real_validation)."""

from __future__ import annotations

import numpy as np
import pytest

from cuvo.experiments import real_validation as rv


def _poses(rotvecs, steps) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = [np.eye(4)]
    for r, t in zip(rotvecs, steps):
        M = np.eye(4)
        M[:3, :3] = Rotation.from_rotvec(r).as_matrix()
        M[:3, 3] = t
        T.append(T[-1] @ M)
    return np.stack(T)


def test_pair_errors_are_the_relative_rotation_and_direction_angles():
    rng = np.random.default_rng(0)
    rot = rng.normal(0, 0.05, (9, 3))
    step = rng.normal(0, 1, (9, 3))
    gt = _poses(rot, step)
    same = rv.pair_errors(gt, gt)
    assert np.allclose(same.rotation_error_deg, 0, atol=1e-5) and np.allclose(same.translation_dir_error_deg, 0, atol=1e-5)
    assert np.allclose(same.gt_rotation_deg, np.degrees(np.linalg.norm(rot, axis=1)), atol=1e-9)
    # an estimate that turns each pair by 1 degree more about y and steps 3x as far in the same direction
    extra = np.radians(1.0)
    est = _poses(rot, 3 * step)
    from scipy.spatial.transform import Rotation

    R_extra = Rotation.from_rotvec([0, extra, 0]).as_matrix()
    rel = np.linalg.inv(est[:-1]) @ est[1:]
    rel[:, :3, :3] = rel[:, :3, :3] @ R_extra
    est2 = [np.eye(4)]
    for M in rel:
        est2.append(est2[-1] @ M)
    errors = rv.pair_errors(np.stack(est2), gt)
    assert np.allclose(errors.rotation_error_deg, 1.0, atol=1e-6)  # scale does not enter
    assert np.allclose(errors.translation_dir_error_deg, 0, atol=1e-5)
    with pytest.raises(ValueError):
        rv.pair_errors(gt[:1], gt[:1])


def test_binned_medians_and_spearman():
    rows = rv.binned(np.array([1.0, 2, 3, 10]), np.array([0.1, 0.2, 1.5, 9]), (0, 1, 4))
    assert [(r["pairs"], r["median"]) for r in rows] == [(2, 1.5), (1, 3.0), (1, 10.0)]
    x = np.arange(10.0)
    assert rv.spearman(x, x ** 3) == pytest.approx(1.0) and rv.spearman(x, -x) == pytest.approx(-1.0)
    assert np.isnan(rv.spearman(x, np.full(10, np.nan)))


def test_targets_compare_the_model_with_the_classical_vo():
    def table(ate_m, rot_m, ate_c, rot_c):
        row = lambda a, r: {rv.ATE_KEY: {"ate_rmse": a, "rpe_rot_deg_rmse": 99.0},
                            rv.ROT_KEY: {"ate_rmse": 99.0, "rpe_rot_deg_rmse": r}}
        return {"CUVO": row(ate_m, rot_m), rv.CLASSICAL: row(ate_c, rot_c)}

    out = rv.targets({"a": (table(0.05, 0.2, 0.08, 0.1), "CUVO"), "b": (table(0.011, 1.9, 0.008, 0.9), "CUVO")})
    assert out["a"]["ate_met"] and out["a"]["rot_met"] and out["a"]["rot_ratio"] == pytest.approx(2.0)
    assert not out["b"]["ate_met"] and not out["b"]["rot_met"]


def test_selection_score_counts_targets_then_averages_the_ratios():
    def row(ate, rot):
        return {rv.ATE_KEY: {"ate_rmse": ate, "rpe_rot_deg_rmse": 0.0}, rv.ROT_KEY: {"ate_rmse": 0.0, "rpe_rot_deg_rmse": rot}}

    tables = {rv.VALIDATION_CLIPS[0]: {"M": row(0.04, 0.1), rv.CLASSICAL: row(0.08, 0.1)},  # S = (0.5 + 1) / 2
              rv.VALIDATION_CLIPS[1]: {"M": row(0.02, 3.0), rv.CLASSICAL: row(0.01, 1.0)},  # S = (2 + 3) / 2
              "world": {"M": row(0.1, 1.0), rv.CLASSICAL: row(0.1, 1.0)}}                   # S = 1
    out = rv.selection_score(tables, "M")
    assert out["targets_met"] == 2  # KITTI's two, none of the second clip's
    assert out["score"] == pytest.approx((0.75 + 2.5 + 1.0) / 3)
