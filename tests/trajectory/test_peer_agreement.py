"""Agreement with the reference tools on real data (`../shared/data`, `../shared/reference`).

* evo 1.38.1 (`expected_metrics_evo_1.38.1.json`, figures rounded to 6 decimals; the `sse` entries carry
  more digits) and evo's own 2018 result files (full precision).
* kitti-odom-eval (`kitti_odom_eval_examples/expected_metrics.json`, full precision): 1e-6 relative.
* TartanVO's evaluator (`tartanvo_eval_ref.pt`, `tartanvo_results/expected_metrics.json`): 1e-9 relative.
"""

import json

import numpy as np
import pytest
import torch

from cuvo.trajectory import io, kitti_metrics, rescale_per_frame, rpe
from cuvo.trajectory.protocols import evaluate_files, evaluate_matched

STATS = ("rmse", "mean", "median", "std", "min", "max")


@pytest.fixture(scope="module")
def koe(shared_data):
    return shared_data / "kitti_odom_eval_examples"


def assert_rounded(stats: dict, expected: dict, n: int):
    """evo's figures are rounded to 6 decimals: agree to half a unit of the 6th decimal. The sse (= n rmse^2,
    also rounded to 6 decimals) has more significant digits for large values: 1e-6 relative there."""
    for key in STATS:
        assert abs(stats[key] - expected[key]) <= 5.0e-7 * (1 + 1e-9), (key, stats[key], expected[key])
    sse = stats["rmse"] ** 2 * n
    assert abs(sse - expected["sse"]) <= max(5.0e-7 * (1 + 1e-9), 1e-6 * expected["sse"]), (sse, expected["sse"])


@pytest.fixture(scope="module")
def evo_expected(evo_testdata):
    return json.loads((evo_testdata / "expected_metrics_evo_1.38.1.json").read_text())


@pytest.fixture(scope="module")
def kitti00(evo_testdata):
    return io.read_kitti(evo_testdata / "KITTI_00_ORB.txt"), io.read_kitti(evo_testdata / "KITTI_00_gt.txt")


# ---------------------------------------------------------------------------------------------- evo
def test_evo_kitti00_ape_se3(evo_expected, evo_testdata):
    res = evaluate_files(evo_testdata / "KITTI_00_ORB.txt", evo_testdata / "KITTI_00_gt.txt", fmt="kitti", protocol="se3")
    assert res.matched == 4541
    assert_rounded(res.ate.to_dict(), evo_expected["KITTI_00_ORB"]["ape_trans_se3_aligned_m"], res.matched)
    # evo's own 2018 result file, full precision
    stored = json.loads((evo_testdata / "expected_metrics_2018_evo_res_files.json").read_text())["orb_ape.zip"]["stats"]
    for key in STATS:
        assert getattr(res.ate, key) == pytest.approx(stored[key], rel=1e-9)


def test_evo_kitti00_rpe_delta1(evo_expected, evo_testdata):
    res = evaluate_files(evo_testdata / "KITTI_00_ORB.txt", evo_testdata / "KITTI_00_gt.txt", fmt="kitti", protocol="none")
    n = res.rpe.trans.num
    assert res.rpe.delta == 1 and n == 4540
    assert_rounded(res.rpe.trans.to_dict(), evo_expected["KITTI_00_ORB"]["rpe_trans_delta1frame_m"], n)
    assert_rounded(res.rpe.rot_deg.to_dict(), evo_expected["KITTI_00_ORB"]["rpe_rot_delta1frame_deg"], n)
    # aligning rigidly first does not change the RPE beyond rounding
    se3 = evaluate_files(evo_testdata / "KITTI_00_ORB.txt", evo_testdata / "KITTI_00_gt.txt", fmt="kitti", protocol="se3")
    assert se3.rpe.trans.rmse == pytest.approx(res.rpe.trans.rmse, rel=1e-9)


def test_evo_kitti00_rpe_10m_consecutive(evo_expected, kitti00):
    est, gt = kitti00
    res = rpe(est, gt, 10.0, "m")  # evo 1.38.1: pairs on the estimate's path, starting at pose 0
    assert_rounded(res.trans.to_dict(), evo_expected["KITTI_00_ORB"]["rpe_trans_delta10m_consecutive_m"],
                   res.trans.num)


def test_evo_fr1_xyz_rgbdslam_se3(evo_expected, evo_testdata):
    x = evo_expected["freiburg1_xyz-rgbdslam.txt"]
    res = evaluate_files(evo_testdata / "freiburg1_xyz-rgbdslam.txt", evo_testdata / "freiburg1_xyz-groundtruth.txt", fmt="tum",
                         protocol="se3", max_diff=0.01)
    assert res.matched == x["n_matched"] == 785
    assert_rounded(res.ate.to_dict(), x["ape_trans_m"], res.matched)
    n = res.rpe.trans.num
    assert_rounded(res.rpe.trans.to_dict(), x["rpe_trans_delta1frame_m"], n)
    assert_rounded(res.rpe.rot_deg.to_dict(), x["rpe_rot_delta1frame_deg"], n)


def test_evo_fr1_xyz_orb_mono_sim3(evo_expected, evo_testdata):
    x = evo_expected["freiburg1_xyz-ORB_kf_mono.txt"]
    res = evaluate_files(evo_testdata / "freiburg1_xyz-ORB_kf_mono.txt", evo_testdata / "freiburg1_xyz-groundtruth.txt",
                         fmt="tum", protocol="sim3")
    assert res.matched == x["n_matched"] == 32
    assert_rounded(res.ate.to_dict(), x["ape_trans_m"], res.matched)


# ---------------------------------------------------------------------------------------------- kitti-odom-eval
KOE_PROTOCOL = {"7dof": "sim3", "scale": "origin-scale", "none": "origin"}


@pytest.fixture(scope="module")
def koe_expected(koe):
    return json.loads((koe / "expected_metrics.json").read_text())["example_0"]


def _koe_figures(res):
    return {
        "t_err": res.kitti.t_rel_pct,
        "r_err": res.kitti.r_rel_deg_per_100m,
        "ATE": res.ate.rmse,
        "RPE_m": res.rpe.trans.mean,
        "RPE_deg": res.rpe.rot_deg.mean,
    }


@pytest.mark.parametrize("seq", ["09", "10"])
@pytest.mark.parametrize("alignment", ["7dof", "scale", "none"])
def test_kitti_odom_eval(koe_expected, seq, alignment, shared_data, koe):
    """kitti-odom-eval re-expresses both trajectories relative to their first pose (np.linalg.inv) before any
    alignment: `--frame first` (the default of the origin protocols) reproduces it to ~1e-11."""
    res = evaluate_files(koe / "example_0" / f"{seq}.txt", shared_data / "kitti_odom_gt_poses" / f"{seq}.txt",
                         fmt="kitti", protocol=KOE_PROTOCOL[alignment], kitti="devkit", rpe_angle="trace",
                         frame="first")
    x = koe_expected[alignment][seq]
    for key, value in _koe_figures(res).items():
        assert value == pytest.approx(x[key], rel=1e-9), (key, value, x[key])


@pytest.mark.parametrize("seq", ["09", "10"])
@pytest.mark.parametrize("alignment", ["7dof", "scale", "none"])
def test_kitti_odom_eval_in_world_frame(koe_expected, seq, alignment, shared_data, koe):
    """In the world frame the figures differ only by the precision of the KITTI ground-truth files (7
    significant digits: inv(G_0) G_i is not exactly rigid): within 1e-6 (measured <= 4.5e-7)."""
    res = evaluate_files(koe / "example_0" / f"{seq}.txt", shared_data / "kitti_odom_gt_poses" / f"{seq}.txt",
                         fmt="kitti", protocol=KOE_PROTOCOL[alignment], kitti="devkit", rpe_angle="trace",
                         frame="world")
    x = koe_expected[alignment][seq]
    for key, value in _koe_figures(res).items():
        assert value == pytest.approx(x[key], rel=1e-6), (key, value, x[key])


# ---------------------------------------------------------------------------------------------- TartanVO
@pytest.fixture(scope="module")
def tv_ref(shared_dir):
    return torch.load(shared_dir / "reference" / "tartanvo_eval_ref.pt", weights_only=True)


def _t7(a):
    return io.tartanair_array_to_trajectory(a.numpy())


def test_tartanvo_per_frame_gt_scale(tv_ref):
    gt, est = _t7(tv_ref["gt_poses"]), _t7(tv_ref["est_poses"])
    ours = rescale_per_frame(est, gt)
    np.testing.assert_allclose(ours.T_w_c, _t7(tv_ref["est_poses_gtscale"]).T_w_c, rtol=0, atol=1e-9)


@pytest.mark.parametrize("case, gt_scale", [("est_global_scale_kittitype_false", "none"),
                                             ("est_gtscale_kittitype_false", "per-frame")])
def test_tartanvo_evaluator(tv_ref, case, gt_scale):
    ref = tv_ref["results"][case]
    gt, est = _t7(tv_ref["gt_poses"]), _t7(tv_ref["est_poses"])
    res = evaluate_matched(est, gt, protocol="tartanvo", gt_scale=gt_scale, kitti_lengths=range(5, 45, 5))
    assert res.protocol == "tartanvo" and res.gt_scale == gt_scale and res.rpe.delta == "all"
    assert res.ate.rmse == pytest.approx(float(ref["ate"]), rel=1e-9)
    assert np.radians(res.rpe.rot_deg.mean) == pytest.approx(float(ref["rpe_rot_rad_mean"]), rel=1e-9)
    assert res.rpe.trans.mean == pytest.approx(float(ref["rpe_trans_mean"]), rel=1e-9)
    assert res.kitti.variant == "tartanvo"
    assert res.kitti.r_rel_deg_per_m == pytest.approx(float(ref["kitti_rot_deg_per_m"]), rel=1e-9)
    assert res.kitti.t_rel == pytest.approx(float(ref["kitti_trans_ratio"]), rel=1e-9)
    aligned = io.trajectory_to_tartanair_array(res.est_aligned)
    np.testing.assert_allclose(aligned[:, :3], ref["est_aligned"].numpy()[:, :3], rtol=0, atol=1e-9)


def test_tartanvo_kitti_long_direct(tv_ref):
    ref = tv_ref["results"]["kitti_long_direct"]
    gt, est = _t7(ref["gt_poses"]), _t7(ref["est_poses"])
    res = kitti_metrics(est, gt, "tartanvo")  # lengths 100..800 m, starts at every frame
    assert res.r_rel_deg_per_m == pytest.approx(float(ref["kitti_rot_deg_per_m"]), rel=1e-9)
    assert res.t_rel == pytest.approx(float(ref["kitti_trans_ratio"]), rel=1e-9)


def test_tartanvo_example_pair(shared_data):
    folder = shared_data / "tartanvo_results"
    expected = json.loads((folder / "expected_metrics.json").read_text())["tartanair_example"]
    res = evaluate_files(folder / "tartanair_example_pose_est.txt", folder / "tartanair_example_pose_gt.txt",
                         fmt="tartanair", protocol="tartanvo")
    assert res.matched == 734
    assert res.ate.rmse == pytest.approx(expected["recomputed_ATE_m_scale_true"], rel=1e-9)
    assert round(res.ate.rmse, 6) == 0.834498
    rot, trans = expected["recomputed_kitti_score_rot_trans"]  # TartanVO default kittitype=True
    assert res.kitti.r_rel_deg_per_m == pytest.approx(rot, rel=1e-9)
    assert res.kitti.t_rel == pytest.approx(trans, rel=1e-9)
