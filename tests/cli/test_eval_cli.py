"""`cuvo eval`: output table, --json keys, --plot, and one-line errors (exit 1, no traceback)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cuvo.cli.main import main

STAT_KEYS = ["rmse", "mean", "median", "std", "min", "max"]


def run_cli(capsys, *argv):
    code = main(["eval", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_tum_pair_table_and_json(tmp_path, capsys, evo_testdata):
    out_json = tmp_path / "r.json"
    code, out, err = run_cli(capsys, "--est", evo_testdata / "freiburg1_xyz-rgbdslam.txt", "--gt",
                             evo_testdata / "freiburg1_xyz-groundtruth.txt", "--format", "tum", "--protocol", "se3",
                             "--json", out_json)
    assert code == 0 and err == ""
    assert out.splitlines()[0].startswith("protocol: se3")
    assert "ATE [m]" in out and "RPE rot [deg]" in out
    record = json.loads(out_json.read_text())
    # < 100 m: no kitti
    assert list(record) == ["protocol", "gt_scale", "num_poses", "matched", "ate", "ate_rot_deg", "rpe", "degenerate",
                            "ill_conditioned"]
    assert record["degenerate"] is False and record["ill_conditioned"] is False
    assert list(record["ate_rot_deg"]) == STAT_KEYS
    assert record["protocol"] == "se3" and record["gt_scale"] == "none"
    assert record["num_poses"] == 788 and record["matched"] == 785
    assert list(record["ate"]) == STAT_KEYS
    assert list(record["rpe"]) == ["delta", "unit", "trans", "rot_deg"] and record["rpe"]["unit"] == "frames"
    assert record["rpe"]["delta"] == 1
    assert list(record["rpe"]["trans"]) == STAT_KEYS and list(record["rpe"]["rot_deg"]) == STAT_KEYS
    assert round(record["ate"]["rmse"], 6) == 0.01347


def test_kitti_pair_json_has_kitti_and_plot(tmp_path, capsys, shared_data):
    out_json = tmp_path / "r.json"
    out_png = tmp_path / "r.png"
    code, out, err = run_cli(capsys, "--est", shared_data / "kitti_odom_eval_examples" / "example_0" / "10.txt",
                             "--gt", shared_data / "kitti_odom_gt_poses" / "10.txt", "--protocol", "sim3",
                             "--rpe-angle", "trace", "--json", out_json, "--plot", out_png)
    assert code == 0, err
    record = json.loads(out_json.read_text())
    assert list(record) == ["protocol", "gt_scale", "num_poses", "matched", "ate", "ate_rot_deg", "rpe", "kitti",
                            "degenerate", "ill_conditioned"]
    assert list(record["kitti"]) == ["variant", "t_rel_pct", "r_rel_deg_per_100m"]
    assert record["kitti"]["variant"] == "devkit"
    assert record["kitti"]["t_rel_pct"] == pytest.approx(3.297839536933298, rel=1e-6)  # kitti-odom-eval 7dof
    assert record["matched"] == 1197
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "KITTI (devkit" in out


def test_tartanvo_protocol_and_gt_scale(tmp_path, capsys, shared_data):
    folder = shared_data / "tartanvo_results"
    out_json = tmp_path / "r.json"
    code, out, _ = run_cli(capsys, "--est", folder / "tartanair_example_pose_est.txt", "--gt",
                           folder / "tartanair_example_pose_gt.txt", "--format", "tartanair",
                           "--protocol", "tartanvo", "--json", out_json)
    assert code == 0
    record = json.loads(out_json.read_text())
    assert record["protocol"] == "tartanvo" and round(record["ate"]["rmse"], 6) == 0.834498
    assert record["kitti"]["variant"] == "tartanvo" and record["rpe"]["delta"] == "sampled"
    code, out, _ = run_cli(capsys, "--est", folder / "tartanair_example_pose_est.txt", "--gt",
                           folder / "tartanair_example_pose_gt.txt", "--protocol", "tartanvo",
                           "--gt-scale", "per-frame", "--rpe-delta", "1", "--kitti", "devkit", "--json", out_json,
                           "--overwrite")
    assert code == 0
    record = json.loads(out_json.read_text())
    assert record["gt_scale"] == "per-frame" and record["rpe"]["delta"] == 1
    assert record["kitti"]["variant"] == "devkit"
    assert "gt-scale: per-frame" in out.splitlines()[0]


def test_offset_and_max_diff(tmp_path, capsys, evo_testdata):
    gt = evo_testdata / "freiburg1_xyz-groundtruth.txt"
    est = evo_testdata / "freiburg1_xyz-rgbdslam.txt"
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--offset", "100")
    assert code == 1 and "no matching timestamps" in err and "offset 100" in err
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--max-diff", "0.0001")
    assert code == 0 and "matched" in out
    n_small = int(out.split("matched ")[1].split()[0])
    assert n_small < 785


# ---------------------------------------------------------------------------------------------- user errors
def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


GT_LINES = "".join(f"{i * 0.1:.1f} {i * 0.1} 0 0 0 0 0 1\n" for i in range(20))


@pytest.mark.parametrize(
    "est_text, fragment, line",
    [
        ("0.0 0 0 0 0 0 0 1\n0.1 x 0 0 0 0 0 1\n", "not a number: 'x'", 2),
        ("0.0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 1\n", "expected 8 values", 2),
        ("0.0 0 0 0 0 0 0 1\n0.1 nan 0 0 0 0 0 1\n", "non-finite value 'nan'", 2),
        ("0.0 0 0 0 0 0 0 1\n0.1 0 inf 0 0 0 0 1\n", "non-finite value 'inf'", 2),
        ("0.2 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 1\n", "never decrease: 0.1 follows 0.2", 2),
        ("", "empty file", None),
    ],
)
def test_bad_estimate_file(tmp_path, capsys, est_text, fragment, line):
    est = _write(tmp_path, "est.txt", est_text)
    gt = _write(tmp_path, "gt.txt", GT_LINES)
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--format", "tum")
    assert code == 1
    assert err.count("\n") == 1 and "Traceback" not in err
    assert fragment in err and str(est) in err
    if line is not None:
        assert f"{est}:{line}:" in err


def test_kitti_files_of_different_lengths(tmp_path, capsys):
    row = "1 0 0 {x} 0 1 0 0 0 0 1 0\n"
    est = _write(tmp_path, "est.txt", "".join(row.format(x=i) for i in range(5)))
    gt = _write(tmp_path, "gt.txt", "".join(row.format(x=i) for i in range(6)))
    code, _, err = run_cli(capsys, "--est", est, "--gt", gt, "--format", "kitti")
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err
    assert "has 5 poses but" in err and "has 6" in err and str(est) in err and str(gt) in err


def test_no_matching_timestamps_shows_both_ranges(tmp_path, capsys):
    est = _write(tmp_path, "est.txt", "".join(f"{50 + i}.0 {i} 0 0 0 0 0 1\n" for i in range(5)))
    gt = _write(tmp_path, "gt.txt", GT_LINES)
    code, _, err = run_cli(capsys, "--est", est, "--gt", gt)
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err
    assert "no matching timestamps" in err
    assert "[50.000000 .. 54.000000] s" in err and "[0.000000 .. 1.900000] s" in err


@pytest.mark.parametrize(
    "case", ["missing", "gt_bad", "negative_diff", "bad_times", "one_match", "unknown", "offset_index", "tartanvo_log"]
)
def test_other_user_errors(tmp_path, capsys, case):
    est = _write(tmp_path, "est.txt", GT_LINES)
    gt = _write(tmp_path, "gt.txt", GT_LINES)
    args = ["--est", est, "--gt", gt]
    if case == "missing":
        args = ["--est", tmp_path / "nope.txt", "--gt", gt]
        fragment = "file not found"
    elif case == "gt_bad":
        gt.write_text(GT_LINES + "2.0 0 0 0 0 0 0 0\n")
        fragment = "not unit length"
    elif case == "negative_diff":
        args += ["--max-diff", "-1"]
        fragment = "--max-diff"
    elif case == "bad_times":
        args += ["--est-times", est]
        fragment = "times file is only used with the kitti format"
    elif case == "one_match":
        est.write_text("0.0 0 0 0 0 0 0 1\n9.0 1 0 0 0 0 0 1\n")
        fragment = "only 1 matching"
    elif case == "unknown":
        est.write_text("1 2 3 4 5\n")
        fragment = "cannot tell the trajectory format"
    elif case == "offset_index":
        est.write_text("0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n")
        gt.write_text("0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n")
        args += ["--offset", "0.5"]
        fragment = "a time offset cannot apply"
    else:
        args += ["--protocol", "tartanvo", "--rpe-angle", "log"]
        fragment = "trace formula"
    code, _, err = run_cli(capsys, *args)
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("cuvo eval: error: ") and fragment in err


def test_subprocess_error_has_no_traceback(tmp_path):
    """The installed entry point: exit status 1, a single stderr line, no traceback."""
    est = _write(tmp_path, "est.txt", "0.0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0\n")
    gt = _write(tmp_path, "gt.txt", GT_LINES)
    proc = subprocess.run([sys.executable, "-m", "cuvo", "eval", "--est", str(est), "--gt", str(gt)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert f"{est}:2:" in lines[0] and "expected 8 values" in lines[0]


# ---------------------------------------------------------------------------------------------- evo options
EXPECTED = Path(__file__).resolve().parents[1] / "trajectory" / "evo_expected" / "expected_evo_1.38.1.json"


@pytest.fixture(scope="module")
def evo_expected():
    return json.loads(EXPECTED.read_text())


def _assert_six_decimals(stats: dict, exp: dict):
    for key in STAT_KEYS:
        assert abs(stats[key] - exp[key]) <= 5e-7, (key, stats[key], exp[key])


def test_rpe_by_distance_and_n_to_align_options(tmp_path, capsys, evo_expected, evo_testdata):
    x = evo_expected["fr1_xyz_rgbdslam"]
    out_json = tmp_path / "r.json"
    code, out, err = run_cli(capsys, "--est", evo_testdata / "freiburg1_xyz-rgbdslam.txt", "--gt",
                             evo_testdata / "freiburg1_xyz-groundtruth.txt", "--protocol", "se3", "--n-to-align", "200",
                             "--rpe-unit", "m", "--rpe-delta", "0.1", "--json", out_json)
    assert code == 0, err
    record = json.loads(out_json.read_text())
    assert record["num_aligned"] == 200 and record["rpe"]["unit"] == "m" and record["rpe"]["delta"] == 0.1
    _assert_six_decimals(record["ate"], x["ape_se3_n200"])
    _assert_six_decimals(record["ate_rot_deg"], x["ape_rot_deg_se3_n200"])
    _assert_six_decimals(record["rpe"]["trans"], x["rpe_trans_0.1m"])  # RPE does not depend on a rigid alignment
    _assert_six_decimals(record["rpe"]["rot_deg"], x["rpe_rot_deg_0.1m"])
    assert "on the first 200 poses" in out and "delta 0.1 m (80 pairs" in out
    assert f"{x['ape_rot_deg_se3_n200']['rmse']:11.6f}" in out  # the table prints evo's 6 decimals


def test_n_to_align_needs_an_umeyama_protocol(capsys, evo_testdata):
    code, _, err = run_cli(capsys, "--est", evo_testdata / "freiburg1_xyz-rgbdslam.txt", "--gt",
                           evo_testdata / "freiburg1_xyz-groundtruth.txt", "--protocol", "origin", "--n-to-align", "5")
    assert code == 1 and err.count("\n") == 1 and "--n-to-align applies to the Umeyama protocols" in err


def _line_estimate(tmp_path, evo_testdata):
    """A constant-velocity estimate (a straight line, as the demo's) against the real fr1_xyz timestamps."""
    gt = evo_testdata / "freiburg1_xyz-groundtruth.txt"
    stamps = [ln.split()[0] for ln in gt.read_text().splitlines() if ln.strip() and not ln.startswith("#")][:300:10]
    return _write(tmp_path, "line.txt", "".join(f"{t} 0 0 {0.01 * i} 0 0 0 1\n" for i, t in enumerate(stamps)))


def test_degenerate_alignment_is_refused_unless_allowed(tmp_path, capsys, evo_testdata):
    est = _line_estimate(tmp_path, evo_testdata)
    gt = evo_testdata / "freiburg1_xyz-groundtruth.txt"
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--protocol", "sim3")
    assert code == 1 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert "degenerate alignment" in err and "lie on a line" in err and "--allow-degenerate" in err
    out_json = tmp_path / "r.json"
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--protocol", "sim3", "--allow-degenerate",
                             "--json", out_json)
    assert code == 0, err
    record = json.loads(out_json.read_text())
    assert record["degenerate"] is True and record["matched"] == 30
    assert "DEGENERATE" in out


def _run_evo_res(zip_path):
    """Run evo's evo_res (the dev extra installs evo 1.38.1; CUVO_EVO_RES overrides its path)."""
    import shutil

    exe = os.environ.get("CUVO_EVO_RES") or shutil.which("evo_res", path=str(Path(sys.executable).parent))
    exe = exe or shutil.which("evo_res")
    if exe is None:
        pytest.fail("evo_res not found: install the dev extra (evo==1.38.1) or set CUVO_EVO_RES")
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([exe, str(zip_path), "--no_warnings", "--save_table", str(zip_path.with_suffix(".csv"))],
                          capture_output=True, text=True, timeout=300, env=env)


@pytest.mark.parametrize("case", ["tum_sim3", "kitti_se3"])
def test_save_results_zip_matches_evo_and_loads_in_evo_res(tmp_path, capsys, evo_expected, case, evo_testdata):
    import zipfile

    import numpy as np

    if case == "tum_sim3":
        est, gt, protocol = evo_testdata / "freiburg1_xyz-rgbdslam.txt", evo_testdata / "freiburg1_xyz-groundtruth.txt", "sim3"
        exp, members = evo_expected["fr1_xyz_rgbdslam"]["ape_sim3"], {"freiburg1_xyz-groundtruth.tum"}
        title = "APE w.r.t. translation part (m)\n(with Sim(3) Umeyama alignment)"
    else:
        est, gt, protocol = evo_testdata / "KITTI_00_ORB.txt", evo_testdata / "KITTI_00_gt.txt", "se3"
        exp, members = evo_expected["kitti00"]["ape_se3"], {"KITTI_00_gt.kitti", "KITTI_00_ORB.kitti"}
        title = "APE w.r.t. translation part (m)\n(with SE(3) Umeyama alignment)"
    zip_path = tmp_path / "res.zip"
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--protocol", protocol, "--save-results", zip_path)
    assert code == 0, err
    assert f"wrote {zip_path}" in out
    with zipfile.ZipFile(zip_path) as archive:
        names = set(archive.namelist())
        stats = json.loads(archive.read("stats.json"))
        info = json.loads(archive.read("info.json"))
        errors = np.load(__import__("io").BytesIO(archive.read("error_array.npy")))
    assert {"info.json", "stats.json", "error_array.npy", "alignment_transformation_sim3.npy"} <= names
    assert members <= names and (("timestamps.npy" in names) == (case == "tum_sim3"))
    assert info["title"] == title and info["label"] == "APE (m)"
    assert errors.size == exp["num"]
    for key in [*STAT_KEYS, "sse"]:
        assert abs(stats[key] - exp[key]) <= 5e-7 * max(1.0, abs(exp[key])), (key, stats[key], exp[key])
    proc = _run_evo_res(zip_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    header, row = zip_path.with_suffix(".csv").read_text().splitlines()[:2]  # evo_res's table of our zip
    read_back = dict(zip(header.split(",")[1:], map(float, row.split(",")[1:])))
    assert row.split(",")[0] == Path(est).name
    assert read_back["rmse"] == stats["rmse"] and read_back["sse"] == stats["sse"]
    # an existing results file is never overwritten
    before = zip_path.read_bytes()
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--protocol", protocol, "--save-results", zip_path)
    assert code == 1 and out == "" and "file exists" in err and zip_path.read_bytes() == before


# ---------------------------------------------------------------------------------------------- many sequences
def _three_sequences(tmp_path, shared_data, evo_testdata):
    """Three sequences with different names/roles: fr1_xyz twice (two estimates) and a KITTI-format pair."""
    est_dir, gt_dir = tmp_path / "est", tmp_path / "gt"
    est_dir.mkdir()
    gt_dir.mkdir()
    gt_text = (evo_testdata / "freiburg1_xyz-groundtruth.txt").read_text()
    (gt_dir / "xyz_gt.txt").write_text(gt_text)
    (gt_dir / "xyz2-groundtruth.txt").write_text(gt_text)
    (est_dir / "xyz_est.txt").write_text((evo_testdata / "freiburg1_xyz-rgbdslam.txt").read_text())
    (est_dir / "xyz2.txt").write_text((evo_testdata / "freiburg1_xyz-ORB_kf_mono.txt").read_text())
    koe = shared_data / "kitti_odom_eval_examples" / "example_0" / "10.txt"
    (est_dir / "10.txt").write_text(koe.read_text())
    (gt_dir / "10.txt").write_text((shared_data / "kitti_odom_gt_poses" / "10.txt").read_text())
    (gt_dir / "times.txt").write_text("0\n")  # a KITTI times file is not a sequence
    (gt_dir / "09.txt").write_text((shared_data / "kitti_odom_gt_poses" / "10.txt").read_text())  # no estimate
    return est_dir, gt_dir


def test_est_dir_gt_dir_three_sequences(tmp_path, capsys, evo_expected, shared_data, evo_testdata):
    est_dir, gt_dir = _three_sequences(tmp_path, shared_data, evo_testdata)
    out_json = tmp_path / "all.json"
    code, out, err = run_cli(capsys, "--est-dir", est_dir, "--gt-dir", gt_dir, "--json", out_json)
    assert code == 0, err
    assert "[1/3] 10" in err and "[3/3] xyz2" in err  # progress, in sequence-name order
    record = json.loads(out_json.read_text())
    assert record["num_sequences"] == 3 and list(record["sequences"]) == ["10", "xyz", "xyz2"]
    seqs = record["sequences"]
    # each sequence is exactly the single-pair evaluation
    _assert_six_decimals(seqs["xyz"]["ate"], evo_expected["fr1_xyz_rgbdslam"]["ape_sim3"])
    _assert_six_decimals(seqs["xyz2"]["ate"], evo_expected["fr1_xyz_orb_mono"]["ape_sim3"])
    assert seqs["xyz2"]["matched"] == 32 and seqs["10"]["matched"] == 1197
    assert seqs["10"]["kitti"]["t_rel_pct"] == pytest.approx(3.297839536933298, rel=1e-6)  # kitti-odom-eval 7dof
    assert "kitti" in seqs["10"] and "kitti" not in seqs["xyz"]
    mean = record["mean"]
    rmses = [seqs[n]["ate"]["rmse"] for n in ("10", "xyz", "xyz2")]
    assert mean["ate_rmse"] == pytest.approx(sum(rmses) / 3, rel=1e-12)
    assert mean["t_rel_pct"] is None  # not every sequence has KITTI figures
    lines = out.splitlines()
    table = lines[lines.index(next(ln for ln in lines if ln.startswith("sequence"))):]
    assert [ln.split()[0] for ln in table[1:5]] == ["10", "xyz", "xyz2", "mean"]
    assert f"{mean['ate_rmse']:.6f}" in table[4]
    assert "ground truth without an estimate (not evaluated): 09" in out


def test_est_dir_without_ground_truth_is_one_line(tmp_path, capsys, shared_data, evo_testdata):
    est_dir, gt_dir = _three_sequences(tmp_path, shared_data, evo_testdata)
    (est_dir / "11.txt").write_text("0 0 0\n")
    code, out, err = run_cli(capsys, "--est-dir", est_dir, "--gt-dir", gt_dir)
    assert code == 1 and out == "" and err.count("\n") == 1
    assert "no ground truth for sequence(s) 11" in err
    code, out, err = run_cli(capsys, "--est-dir", est_dir, "--gt", gt_dir / "10.txt")
    assert code == 1 and "give either --est FILE and --gt FILE, or --est-dir DIR and --gt-dir DIR" in err


# ------------------------------------------------------------------------------ formats and ranges refused
def test_euroc_format_on_a_tum_file_is_refused(capsys, evo_testdata):
    """Read as EuRoC, TUM's seconds were taken for nanoseconds and the quaternion reordered (786 matches,
    ATE 0.013394 instead of 785 and 0.013389, exit 0)."""
    code, out, err = run_cli(capsys, "--est", evo_testdata / "freiburg1_xyz-rgbdslam.txt", "--gt",
                             evo_testdata / "freiburg1_xyz-groundtruth.txt", "--format", "euroc")
    assert code == 1 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert "EuRoC timestamps are integer nanoseconds" in err and "--format tum" in err


def test_tum_format_on_a_euroc_file_is_refused(tmp_path, capsys, evo_testdata):
    from cuvo.trajectory import io

    traj = io.read_tum(evo_testdata / "freiburg1_xyz-rgbdslam.txt")
    est, gt = tmp_path / "est.txt", tmp_path / "gt.txt"
    io.write_euroc(est, traj)
    io.write_euroc(gt, traj)
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--format", "tum")
    assert code == 1 and out == "" and err.count("\n") == 1
    assert f"{est}:2: TUM timestamps are seconds, found 1305031102160407" in err and "--format euroc" in err


@pytest.mark.parametrize("unit, delta, fragment", [
    ("frames", "5000", "--rpe-delta 5000 frames needs more than 5000 matched poses, got 785"),
    ("m", "1000", "--rpe-delta 1000 m is longer than the estimate's matched path"),
])
def test_rpe_delta_longer_than_the_trajectory(capsys, unit, delta, fragment, evo_testdata):
    code, out, err = run_cli(capsys, "--est", evo_testdata / "freiburg1_xyz-rgbdslam.txt", "--gt",
                             evo_testdata / "freiburg1_xyz-groundtruth.txt", "--rpe-unit", unit, "--rpe-delta", delta)
    assert code == 1 and "nan" not in out and err.count("\n") == 1 and fragment in err


@pytest.mark.parametrize("what", ["dir", "xyz", "no_parent"])
def test_bad_plot_path_is_refused_before_the_metrics(tmp_path, capsys, what, evo_testdata):
    plot = {"dir": tmp_path / "plots", "xyz": tmp_path / "x.xyz", "no_parent": tmp_path / "nope" / "p.png"}[what]
    if what == "dir":
        plot.mkdir()
    code, out, err = run_cli(capsys, "--est", evo_testdata / "freiburg1_xyz-rgbdslam.txt", "--gt",
                             evo_testdata / "freiburg1_xyz-groundtruth.txt", "--plot", plot)
    assert code == 1 and out == "" and err.count("\n") == 1 and "Traceback" not in err and "--plot" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == (["plots"] if what == "dir" else [])
    if what == "dir":
        assert list(plot.iterdir()) == []


def test_plot_reports_the_path_it_wrote(tmp_path, capsys, evo_testdata):
    plot = tmp_path / "p.svg"
    code, out, err = run_cli(capsys, "--est", evo_testdata / "freiburg1_xyz-rgbdslam.txt", "--gt",
                             evo_testdata / "freiburg1_xyz-groundtruth.txt", "--plot", plot)
    assert code == 0 and f"wrote {plot}" in out and plot.read_text().lstrip().startswith("<?xml")


def test_repeated_timestamps_warn_once_per_file(capsys):
    repeats = Path(__file__).resolve().parents[1] / "trajectory" / "evo_expected" / "repeats"
    est, gt = repeats / "est_repeats.txt", repeats / "gt_repeats.txt"
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--protocol", "se3")
    assert code == 0 and "matched 134 of 134" in out
    lines = err.splitlines()
    assert len(lines) == 2 and all(ln.startswith("cuvo eval: warning: ") for ln in lines)
    assert f"{est}: 6 repeated timestamp(s)" in lines[0] and f"{gt}: 8 repeated timestamp(s)" in lines[1]
    assert "np.float64" not in err


def test_backwards_timestamp_message_has_plain_numbers(tmp_path, capsys):
    gt = _write(tmp_path, "gt.txt", "1311868229.576 0 0 0 0 0 0 1\n1311868229.576 1 0 0 0 0 0 1\n"
                                   "1311868229.5 2 0 0 0 0 0 1\n")
    code, out, err = run_cli(capsys, "--est", gt, "--gt", gt)
    assert code == 1 and err.count("\n") == 1 and "np.float64" not in err
    assert f"{gt}:3: timestamps must never decrease: 1311868229.5 follows 1311868229.576 (line 2)" in err


def test_existing_output_files_are_kept_unless_overwrite(tmp_path, capsys):
    curve = "".join(f"{i * 0.1:.1f} {i * 0.1} {(i * 0.1) ** 2} 0 0 0 0 1\n" for i in range(20))
    est = _write(tmp_path, "est.txt", curve)
    gt = _write(tmp_path, "gt.txt", curve)
    for flag, name in (("--json", "result.json"), ("--plot", "plot.png")):
        target = _write(tmp_path, name, "the user's own file\n")
        code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--format", "tum", flag, target)
        assert code == 1 and out == "" and err.count("\n") == 1
        assert "file exists" in err and str(target) in err and "--overwrite" in err
        assert target.read_text() == "the user's own file\n"
    target = tmp_path / "result.json"
    code, out, err = run_cli(capsys, "--est", est, "--gt", gt, "--format", "tum", "--json", target, "--overwrite")
    assert code == 0, err
    assert json.loads(target.read_text())["ate"]["rmse"] < 1e-12  # estimate = ground truth


def test_ill_conditioned_fit_is_warned(tmp_path, capsys, kitti_clip):
    # the straight 51-frame KITTI 06 clip against a noisy copy of itself: a Sim(3) fit of poorly determined roll
    import numpy as np

    from cuvo.trajectory.io import read_kitti, write_kitti

    gt = read_kitti(kitti_clip / "poses.txt")
    T = gt.T_w_c.copy()
    T[:, :3, 3] += np.random.default_rng(0).normal(0, 0.05, (len(T), 3))
    est = tmp_path / "est.txt"
    write_kitti(est, type(gt)(gt.timestamps, T))
    code, out, err = run_cli(capsys, "--est", est, "--gt", kitti_clip / "poses.txt", "--format", "kitti",
                             "--protocol", "sim3")
    assert code == 0 and "ill-conditioned alignment" in err and len(err.strip().splitlines()) == 1
