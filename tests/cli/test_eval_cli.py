"""`cuvo eval`: output table, --json keys, --plot, and one-line errors (exit 1, no traceback)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cuvo.cli.main import main

SHARED = Path(os.environ.get("CUVO_SHARED", Path(__file__).resolve().parents[2].parent / "shared"))
DATA = SHARED / "data"
EVO = DATA / "evo_testdata"
STAT_KEYS = ["rmse", "mean", "median", "std", "min", "max"]


def run_cli(capsys, *argv):
    code = main(["eval", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_tum_pair_table_and_json(tmp_path, capsys):
    out_json = tmp_path / "r.json"
    code, out, err = run_cli(capsys, "--est", EVO / "freiburg1_xyz-rgbdslam.txt", "--gt",
                             EVO / "freiburg1_xyz-groundtruth.txt", "--format", "tum", "--protocol", "se3",
                             "--json", out_json)
    assert code == 0 and err == ""
    assert out.splitlines()[0].startswith("protocol: se3")
    assert "ATE [m]" in out and "RPE rot [deg]" in out
    record = json.loads(out_json.read_text())
    # < 100 m: no kitti; every key of the earlier layout is kept, ate_rot_deg and degenerate are new
    assert list(record) == ["protocol", "gt_scale", "num_poses", "matched", "ate", "ate_rot_deg", "rpe", "degenerate"]
    assert record["degenerate"] is False and list(record["ate_rot_deg"]) == STAT_KEYS
    assert record["protocol"] == "se3" and record["gt_scale"] == "none"
    assert record["num_poses"] == 788 and record["matched"] == 785
    assert list(record["ate"]) == STAT_KEYS
    assert list(record["rpe"]) == ["delta", "unit", "trans", "rot_deg"] and record["rpe"]["unit"] == "frames"
    assert record["rpe"]["delta"] == 1
    assert list(record["rpe"]["trans"]) == STAT_KEYS and list(record["rpe"]["rot_deg"]) == STAT_KEYS
    assert round(record["ate"]["rmse"], 6) == 0.01347


def test_kitti_pair_json_has_kitti_and_plot(tmp_path, capsys):
    out_json = tmp_path / "r.json"
    out_png = tmp_path / "r.png"
    code, out, err = run_cli(capsys, "--est", DATA / "kitti_odom_eval_examples" / "example_0" / "10.txt",
                             "--gt", DATA / "kitti_odom_gt_poses" / "10.txt", "--protocol", "sim3",
                             "--rpe-angle", "trace", "--json", out_json, "--plot", out_png)
    assert code == 0, err
    record = json.loads(out_json.read_text())
    assert list(record) == ["protocol", "gt_scale", "num_poses", "matched", "ate", "ate_rot_deg", "rpe", "kitti",
                            "degenerate"]
    assert list(record["kitti"]) == ["variant", "t_rel_pct", "r_rel_deg_per_100m"]
    assert record["kitti"]["variant"] == "devkit"
    assert record["kitti"]["t_rel_pct"] == pytest.approx(3.297839536933298, rel=1e-6)  # kitti-odom-eval 7dof
    assert record["matched"] == 1197
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "KITTI (devkit" in out


def test_tartanvo_protocol_and_gt_scale(tmp_path, capsys):
    folder = DATA / "tartanvo_results"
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
                           "--gt-scale", "per-frame", "--rpe-delta", "1", "--kitti", "devkit", "--json", out_json)
    assert code == 0
    record = json.loads(out_json.read_text())
    assert record["gt_scale"] == "per-frame" and record["rpe"]["delta"] == 1
    assert record["kitti"]["variant"] == "devkit"
    assert "gt-scale: per-frame" in out.splitlines()[0]


def test_offset_and_max_diff(tmp_path, capsys):
    gt = EVO / "freiburg1_xyz-groundtruth.txt"
    est = EVO / "freiburg1_xyz-rgbdslam.txt"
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
