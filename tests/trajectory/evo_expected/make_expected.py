"""Make the evo 1.38.1 figures that tests/trajectory/test_evo_options.py compares with.

Run from the repository root with evo 1.38.1 in a scratch environment (evo is GPL: it is only ever run,
never imported by cuvo):

    python3 -m venv /tmp/evo-venv && /tmp/evo-venv/bin/pip install evo==1.38.1
    /tmp/evo-venv/bin/python tests/trajectory/evo_expected/make_expected.py [--shared ../shared]

It (1) writes the synthetic TUM files with repeated timestamps in tests/trajectory/evo_expected/repeats/
(seeded, so re-running gives the same bytes), (2) builds the repeated-stamp variants of the shared TUM
files in a temporary folder (rule: for each listed data line k, the stamp of line k is replaced by the
stamp of line k-1; the tests apply the same rule), and (3) runs evo_ape / evo_rpe with --save_results on
every case and stores each result's stats.json (plus the number of errors) with its command line in
expected_evo_1.38.1.json. This script uses only numpy and the evo command-line tools.
"""

import argparse
import json
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]
EVO_BIN = Path(sys.executable).parent

#: derived from the shared TUM files: data lines (0-based, comments excluded) whose stamp becomes the
#: previous line's stamp
DERIVED = {
    "fr1_xyz_gt_repeats": ("data/evo_testdata/freiburg1_xyz-groundtruth.txt", [100, 101, 700, 1500, 2999]),
    "fr1_xyz_rgbdslam_repeats": ("data/evo_testdata/freiburg1_xyz-rgbdslam.txt", [50, 51, 400, 787]),
}


def repeat_stamps(src: Path, dst: Path, lines: list[int]) -> None:
    """Copy `src` to `dst`, giving data line k the timestamp text of data line k-1 for k in `lines`."""
    out, data = [], []
    for raw in src.read_text().splitlines():
        if raw.strip() and not raw.lstrip().startswith("#"):
            data.append(len(out))
        out.append(raw)
    for k in lines:
        prev = out[data[k - 1]].split()[0]
        fields = out[data[k]].split()
        out[data[k]] = " ".join([prev] + fields[1:])
    dst.write_text("\n".join(out) + "\n")


def _quat_xyzw(angles):
    """(N,3) roll/pitch/yaw -> (N,4) quaternions x y z w (z-y-x order)."""
    r, p, y = angles[:, 0] / 2, angles[:, 1] / 2, angles[:, 2] / 2
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy], axis=1)


def _write_tum(path: Path, t, p, q) -> None:
    rows = [f"{ti:.6f} " + " ".join(f"{v:.6f}" for v in (*pi, *qi)) for ti, pi, qi in zip(t, p, q)]
    path.write_text("# timestamp tx ty tz qx qy qz qw (synthetic, see make_expected.py)\n" + "\n".join(rows) + "\n")


def make_synthetic(folder: Path) -> None:
    """gt: 100 Hz, 400 poses on a 3-D curve; est: every 3rd gt stamp (some exactly on the grid, some
    jittered by up to 4 ms), noisy poses, scale 0.5. Repeats: mocap-like (same stamp, slightly moved pose)
    in gt_repeats, and repeated stamps in est_repeats, including exact ties with repeated gt stamps."""
    rng = np.random.default_rng(20261219)
    folder.mkdir(parents=True, exist_ok=True)
    n = 400
    t = 1311868229.0 + 0.01 * np.arange(n)
    s = np.linspace(0, 4 * np.pi, n)
    p = np.stack([np.cos(s) * 1.5, np.sin(s) * 1.0, 0.3 * s + 0.2 * np.sin(3 * s)], axis=1)
    ang = np.stack([0.2 * np.sin(s), 0.1 * np.cos(2 * s), s / 2], axis=1)
    q = _quat_xyzw(ang)
    _write_tum(folder / "gt_clean.txt", t, p, q)
    t_rep, p_rep = t.copy(), p.copy()
    for k in (30, 31, 90, 150, 151, 152, 240, 399):  # runs of 2 and 3 equal stamps, one at the end
        t_rep[k] = t_rep[k - 1]
        p_rep[k] = p_rep[k] + rng.normal(0, 0.002, 3)
    _write_tum(folder / "gt_repeats.txt", t_rep, p_rep, q)
    idx = np.arange(0, n, 3)
    jitter = np.where(rng.random(idx.size) < 0.5, 0.0, rng.uniform(-0.004, 0.004, idx.size))
    te = t[idx] + jitter
    pe = 0.5 * (p[idx] + rng.normal(0, 0.01, (idx.size, 3)))
    qe = _quat_xyzw(ang[idx] + rng.normal(0, 0.01, (idx.size, 3)))
    _write_tum(folder / "est_clean.txt", te, pe, qe)
    te_rep = te.copy()
    for j in (10, 30, 31, 50, 80, 132):  # est stamp 30 lands on gt's repeated run 30/31 (t index 90)
        te_rep[j] = te_rep[j - 1]
    _write_tum(folder / "est_repeats.txt", te_rep, pe, qe)


def run_evo(tool: str, fmt: str, ref: Path, est: Path, args: list[str], work: Path, shown: dict) -> dict:
    zip_path = work / f"r{len(list(work.iterdir()))}.zip"
    cmd = [str(EVO_BIN / tool), fmt, str(ref), str(est), *args, "--save_results", str(zip_path), "--no_warnings"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    with zipfile.ZipFile(zip_path) as archive:
        stats = json.loads(archive.read("stats.json"))
        names = archive.namelist()
        import io

        errors = np.load(io.BytesIO(archive.read(next(n for n in names if n.startswith("error_array")))))
    shown_cmd = " ".join([tool, fmt, shown[ref], shown[est], *args])
    return {"command": shown_cmd, "num": int(errors.size), **{k: float(v) for k, v in stats.items()}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(REPO.parent / "shared"))
    opts = ap.parse_args()
    shared = Path(opts.shared)
    evo = shared / "data" / "evo_testdata"
    make_synthetic(HERE / "repeats")
    expected: dict = {"evo_version": "1.38.1", "derived": {k: {"source": v[0], "lines": v[1]} for k, v in DERIVED.items()}}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        work = tmp / "zips"
        work.mkdir()
        shown = {}
        files = {}
        for name in ("KITTI_00_gt.txt", "KITTI_00_ORB.txt", "freiburg1_xyz-groundtruth.txt",
                     "freiburg1_xyz-rgbdslam.txt", "freiburg1_xyz-ORB_kf_mono.txt"):
            files[name] = evo / name
            shown[evo / name] = f"$SHARED/data/evo_testdata/{name}"
        for key, (src, lines) in DERIVED.items():
            dst = tmp / f"{key}.txt"
            repeat_stamps(shared / src, dst, lines)
            files[key] = dst
            shown[dst] = f"<{key}: {src} with repeated stamps at data lines {lines}>"
        for name in ("gt_clean", "gt_repeats", "est_clean", "est_repeats"):
            path = HERE / "repeats" / f"{name}.txt"
            files[name] = path
            shown[path] = str(path.relative_to(REPO))

        def ape(fmt, ref, est, *args):
            return run_evo("evo_ape", fmt, files[ref], files[est], list(args), work, shown)

        def rpe(fmt, ref, est, *args):
            return run_evo("evo_rpe", fmt, files[ref], files[est], list(args), work, shown)

        k = ("KITTI_00_gt.txt", "KITTI_00_ORB.txt")
        expected["kitti00"] = {
            "ape_se3": ape("kitti", *k, "-a"),
            "ape_rot_deg_se3": ape("kitti", *k, "-a", "-r", "angle_deg"),
            "ape_sim3": ape("kitti", *k, "-as"),
            "ape_rot_deg_sim3": ape("kitti", *k, "-as", "-r", "angle_deg"),
            "ape_se3_n100": ape("kitti", *k, "-a", "--n_to_align", "100"),
            "ape_sim3_n500": ape("kitti", *k, "-as", "--n_to_align", "500"),
            "ape_rot_deg_sim3_n500": ape("kitti", *k, "-as", "--n_to_align", "500", "-r", "angle_deg"),
            "rpe_trans_100m": rpe("kitti", *k, "--delta", "100", "--delta_unit", "m"),
            "rpe_rot_deg_100m": rpe("kitti", *k, "--delta", "100", "--delta_unit", "m", "-r", "angle_deg"),
            "rpe_trans_10m": rpe("kitti", *k, "--delta", "10", "--delta_unit", "m"),
        }
        f = ("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt")
        o = ("freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt")
        expected["fr1_xyz_rgbdslam"] = {
            "ape_se3": ape("tum", *f, "-a"),
            "ape_rot_deg_se3": ape("tum", *f, "-a", "-r", "angle_deg"),
            "ape_sim3": ape("tum", *f, "-as"),
            "ape_se3_n200": ape("tum", *f, "-a", "--n_to_align", "200"),
            "ape_rot_deg_se3_n200": ape("tum", *f, "-a", "--n_to_align", "200", "-r", "angle_deg"),
            "rpe_trans_0.1m": rpe("tum", *f, "--delta", "0.1", "--delta_unit", "m"),
            "rpe_rot_deg_0.1m": rpe("tum", *f, "--delta", "0.1", "--delta_unit", "m", "-r", "angle_deg"),
        }
        expected["fr1_xyz_orb_mono"] = {
            "ape_sim3": ape("tum", *o, "-as"),
            "ape_rot_deg_sim3": ape("tum", *o, "-as", "-r", "angle_deg"),
            "ape_sim3_n10": ape("tum", *o, "-as", "--n_to_align", "10"),
            "rpe_trans_0.5m_sim3": rpe("tum", *o, "-as", "--delta", "0.5", "--delta_unit", "m"),
        }
        cases = {
            "fr1_xyz_gt_repeats": ("fr1_xyz_gt_repeats", "freiburg1_xyz-rgbdslam.txt"),
            "fr1_xyz_est_repeats": ("freiburg1_xyz-groundtruth.txt", "fr1_xyz_rgbdslam_repeats"),
            "fr1_xyz_both_repeats": ("fr1_xyz_gt_repeats", "fr1_xyz_rgbdslam_repeats"),
            "synthetic_gt_repeats": ("gt_repeats", "est_clean"),
            "synthetic_est_repeats": ("gt_clean", "est_repeats"),
            "synthetic_both_repeats": ("gt_repeats", "est_repeats"),
        }
        for name, (ref, est) in cases.items():
            expected[name] = {
                "ape_se3": ape("tum", ref, est, "-a"),
                "ape_sim3": ape("tum", ref, est, "-as"),
                "ape_rot_deg_se3": ape("tum", ref, est, "-a", "-r", "angle_deg"),
                "rpe_trans": rpe("tum", ref, est),
                "rpe_rot_deg": rpe("tum", ref, est, "-r", "angle_deg"),
            }
    out = HERE / "expected_evo_1.38.1.json"
    out.write_text(json.dumps(expected, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
