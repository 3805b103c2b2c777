"""cuvo's evo options against evo 1.38.1 on real and constructed trajectories.

The expected figures are evo's own full-precision results (`stats.json` of `--save_results` zips), made by
`evo_expected/make_expected.py` (its command line is stored with every figure). Each statistic must agree
to evo's 6 printed decimals (|diff| <= 5e-7) and, beyond that, to 1e-9 relative; rotation angles to 1e-7
relative: the KITTI files store rotations with 7 significant digits, not exactly orthonormal, and evo takes
the angle through scipy's rotation vector, cuvo through the quaternion (measured <= 4.8e-8 relative on KITTI
00, <= 1e-13 on the TUM files; translations <= 2e-12).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from cuvo.trajectory import io
from cuvo.trajectory.protocols import evaluate_files, evaluate_pair

HERE = Path(__file__).resolve().parent / "evo_expected"
REPEATS = HERE / "repeats"
STATS = ("rmse", "mean", "median", "std", "min", "max")


@pytest.fixture(scope="module")
def expected():
    return json.loads((HERE / "expected_evo_1.38.1.json").read_text())


def assert_evo(stats, errors, exp: dict):
    """`stats`: an ErrorStats; `errors`: its error array; `exp`: evo's stats with `num` and `command`."""
    assert errors.size == exp["num"], exp["command"]
    rel = 1e-7 if "angle_deg" in exp["command"] else 1e-9
    for key in STATS:
        ours, theirs = getattr(stats, key), exp[key]
        assert abs(ours - theirs) <= 5e-7, (exp["command"], key, ours, theirs)
        assert ours == pytest.approx(theirs, rel=rel, abs=1e-15), (exp["command"], key, ours, theirs)
    assert float(np.sum(errors**2)) == pytest.approx(exp["sse"], rel=rel), exp["command"]


# ---------------------------------------------------------------------------------------------- KITTI 00
@pytest.fixture(scope="module")
def kitti_files(evo_testdata):
    return evo_testdata / "KITTI_00_ORB.txt", evo_testdata / "KITTI_00_gt.txt"


@pytest.mark.parametrize("protocol, n, key", [
    ("se3", None, "se3"), ("sim3", None, "sim3"), ("se3", 100, "se3_n100"), ("sim3", 500, "sim3_n500"),
])
def test_kitti00_ape_and_rotation_ape(expected, kitti_files, protocol, n, key):
    x = expected["kitti00"]
    res = evaluate_files(*kitti_files, fmt="kitti", protocol=protocol, n_to_align=n)
    assert_evo(res.ate, res.ate_errors, x[f"ape_{key}"])
    if f"ape_rot_deg_{key}" in x:
        assert_evo(res.ate_rot, res.ate_rot_errors_deg, x[f"ape_rot_deg_{key}"])
    assert res.alignment.num_aligned == n


@pytest.mark.parametrize("delta", [100, 10])
def test_kitti00_rpe_by_distance(expected, kitti_files, delta):
    x = expected["kitti00"]
    res = evaluate_files(*kitti_files, fmt="kitti", protocol="none", rpe_delta=float(delta), rpe_unit="m")
    assert res.rpe.unit == "m" and res.rpe.delta == float(delta)
    assert_evo(res.rpe.trans, res.rpe.trans_errors, x[f"rpe_trans_{delta}m"])
    if f"rpe_rot_deg_{delta}m" in x:
        assert_evo(res.rpe.rot_deg, res.rpe.rot_errors_deg, x[f"rpe_rot_deg_{delta}m"])


# ---------------------------------------------------------------------------------------------- TUM fr1_xyz
def test_fr1_xyz_rgbdslam(expected, evo_testdata):
    x = expected["fr1_xyz_rgbdslam"]
    est, gt = evo_testdata / "freiburg1_xyz-rgbdslam.txt", evo_testdata / "freiburg1_xyz-groundtruth.txt"
    se3 = evaluate_files(est, gt, fmt="tum", protocol="se3")
    assert_evo(se3.ate, se3.ate_errors, x["ape_se3"])
    assert_evo(se3.ate_rot, se3.ate_rot_errors_deg, x["ape_rot_deg_se3"])
    sim3 = evaluate_files(est, gt, fmt="tum", protocol="sim3")
    assert_evo(sim3.ate, sim3.ate_errors, x["ape_sim3"])
    n200 = evaluate_files(est, gt, fmt="tum", protocol="se3", n_to_align=200)
    assert_evo(n200.ate, n200.ate_errors, x["ape_se3_n200"])
    assert_evo(n200.ate_rot, n200.ate_rot_errors_deg, x["ape_rot_deg_se3_n200"])
    d = evaluate_files(est, gt, fmt="tum", protocol="none", rpe_delta=0.1, rpe_unit="m")
    assert_evo(d.rpe.trans, d.rpe.trans_errors, x["rpe_trans_0.1m"])
    assert_evo(d.rpe.rot_deg, d.rpe.rot_errors_deg, x["rpe_rot_deg_0.1m"])


def test_fr1_xyz_orb_mono(expected, evo_testdata):
    x = expected["fr1_xyz_orb_mono"]
    est, gt = evo_testdata / "freiburg1_xyz-ORB_kf_mono.txt", evo_testdata / "freiburg1_xyz-groundtruth.txt"
    sim3 = evaluate_files(est, gt, fmt="tum", protocol="sim3")
    assert_evo(sim3.ate, sim3.ate_errors, x["ape_sim3"])
    assert_evo(sim3.ate_rot, sim3.ate_rot_errors_deg, x["ape_rot_deg_sim3"])
    n10 = evaluate_files(est, gt, fmt="tum", protocol="sim3", n_to_align=10)
    assert_evo(n10.ate, n10.ate_errors, x["ape_sim3_n10"])
    # evo_rpe -as: pairs by distance along the Sim(3)-aligned (scaled) estimate
    d = evaluate_files(est, gt, fmt="tum", protocol="sim3", rpe_delta=0.5, rpe_unit="m")
    assert_evo(d.rpe.trans, d.rpe.trans_errors, x["rpe_trans_0.5m_sim3"])


# ---------------------------------------------------------------------------------------------- repeated stamps
def repeat_stamps(src: Path, dst: Path, lines: list[int]) -> Path:
    """The rule of make_expected.py: data line k gets the timestamp text of data line k-1."""
    out, data = [], []
    for raw in src.read_text().splitlines():
        if raw.strip() and not raw.lstrip().startswith("#"):
            data.append(len(out))
        out.append(raw)
    for k in lines:
        fields = out[data[k]].split()
        out[data[k]] = " ".join([out[data[k - 1]].split()[0]] + fields[1:])
    dst.write_text("\n".join(out) + "\n")
    return dst


@pytest.fixture(scope="module")
def repeat_files(expected, shared_dir, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("repeats")
    files = {name: REPEATS / f"{name}.txt" for name in ("gt_clean", "gt_repeats", "est_clean", "est_repeats")}
    for key, spec in expected["derived"].items():
        files[key] = repeat_stamps(shared_dir / spec["source"], tmp / f"{key}.txt", spec["lines"])
    evo = shared_dir / "data" / "evo_testdata"
    files["fr1_gt"] = evo / "freiburg1_xyz-groundtruth.txt"
    files["fr1_est"] = evo / "freiburg1_xyz-rgbdslam.txt"
    return files


REPEAT_CASES = {
    "fr1_xyz_gt_repeats": ("fr1_xyz_gt_repeats", "fr1_est"),
    "fr1_xyz_est_repeats": ("fr1_gt", "fr1_xyz_rgbdslam_repeats"),
    "fr1_xyz_both_repeats": ("fr1_xyz_gt_repeats", "fr1_xyz_rgbdslam_repeats"),
    "synthetic_gt_repeats": ("gt_repeats", "est_clean"),
    "synthetic_est_repeats": ("gt_clean", "est_repeats"),
    "synthetic_both_repeats": ("gt_repeats", "est_repeats"),
}


@pytest.mark.parametrize("case", sorted(REPEAT_CASES))
def test_repeated_timestamps_match_evo(expected, repeat_files, case):
    x = expected[case]
    gt_key, est_key = REPEAT_CASES[case]
    est_path, gt_path = repeat_files[est_key], repeat_files[gt_key]
    se3 = evaluate_files(est_path, gt_path, fmt="tum", protocol="se3")
    assert_evo(se3.ate, se3.ate_errors, x["ape_se3"])
    assert_evo(se3.ate_rot, se3.ate_rot_errors_deg, x["ape_rot_deg_se3"])
    sim3 = evaluate_files(est_path, gt_path, fmt="tum", protocol="sim3")
    assert_evo(sim3.ate, sim3.ate_errors, x["ape_sim3"])
    none = evaluate_files(est_path, gt_path, fmt="tum", protocol="none")
    assert_evo(none.rpe.trans, none.rpe.trans_errors, x["rpe_trans"])
    assert_evo(none.rpe.rot_deg, none.rpe.rot_errors_deg, x["rpe_rot_deg"])
    # one note per file with repeats, counting them
    repeats = {p: io.read_tum(p).num_repeated_timestamps for p in (est_path, gt_path)}
    assert len(se3.notes) == sum(1 for n in repeats.values() if n)
    for path, count in repeats.items():
        if count:
            assert any(note.startswith(f"{path}: {count} repeated timestamp(s)") for note in se3.notes)


def test_repeated_ground_truth_stamps_pair_as_evo(repeat_files):
    """A pose of the ground truth can be paired twice, and an exact repeat picks the last of the run."""
    gt = io.read_tum(repeat_files["gt_repeats"])
    est = io.read_tum(repeat_files["est_repeats"])
    res = evaluate_pair(est, gt, protocol="se3")
    t = res.gt_matched.timestamps
    assert np.all(np.diff(t) >= 0) and np.any(np.diff(t) == 0)
    assert res.matched == est.num_poses == 134
