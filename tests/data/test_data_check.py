"""`cuvo data check` lists what it found; for a broken tree what is missing and the layout; exit 1 when broken."""

import json

import pytest

from cuvo.cli.main import main
from cuvo.data.check import check_dataset
from cuvo.data.roots import ENV_VAR, dataset_root
from cuvo.errors import UserError
from test_data_layouts import (
    N,
    write_eth3d,
    write_euroc,
    write_folder,
    write_kitti,
    write_tartanair_test,
    write_tartanair_traj,
    write_tum,
)


def _check(capsys, *args):
    code = main(["data", "check", *args])
    out = capsys.readouterr()
    return code, out.out + out.err


def test_good_trees_pass(tmp_path, capsys):
    trees = {
        "kitti": write_kitti(tmp_path / "kitti"),
        "tum": write_tum(tmp_path / "tum"),
        "euroc": write_euroc(tmp_path / "euroc"),
        "eth3d": write_eth3d(tmp_path / "eth3d"),
        "tartanair_test": write_tartanair_test(tmp_path / "tt"),
        "folder": write_folder(tmp_path / "frames"),
    }
    for name, root in trees.items():
        code, out = _check(capsys, "--dataset", name, "--root", str(root))
        assert code == 0, out
        assert out.rstrip().endswith("OK") and "BROKEN" not in out, out
        if name != "folder":
            assert f"{N}        {N}" in out, out  # frames, frames with ground truth
    code, out = _check(capsys, "--dataset", "kitti", "--root", str(trees["kitti"]))
    assert "03" in out and "700.000 700.000 16.000 12.000" in out
    code, out = _check(capsys, "--dataset", "tum", "--root", str(trees["tum"]), "--json")
    report = json.loads(out)
    assert report["ok"] and report["sequences"][0]["frames"] == N and report["sequences"][0]["undistorted"]


def test_broken_trees_fail_with_what_is_missing(tmp_path, capsys):
    root = write_kitti(tmp_path / "kitti")
    (root / "poses" / "03.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    code, out = _check(capsys, "--dataset", "kitti", "--root", str(root))
    assert code == 1
    assert "BROKEN" in out and "poses/03.txt: has 1 poses but" in out and "expected layout:" in out
    assert "sequences/XX/calib.txt" in out
    # an empty / wrong root
    (tmp_path / "empty").mkdir()
    code, out = _check(capsys, "--dataset", "euroc", "--root", str(tmp_path / "empty"))
    assert code == 1 and "no euroc sequences found" in out and "cam0/data.csv" in out
    code, out = _check(capsys, "--dataset", "kitti", "--root", str(tmp_path / "nowhere"))
    assert code == 1 and "not found" in out
    # a corrupt frame in the middle is found with --deep only
    root = write_tartanair_test(tmp_path / "tt")
    victim = root / "mono" / "ME000" / "000003.png"
    victim.write_bytes(victim.read_bytes()[:20])
    assert _check(capsys, "--dataset", "tartanair_test", "--root", str(root))[0] == 0
    code, out = _check(capsys, "--dataset", "tartanair_test", "--root", str(root), "--deep")
    assert code == 1 and "000003.png: cannot decode image" in out


def test_tartanair_incomplete_flow(tmp_path, capsys):
    traj = write_tartanair_traj(tmp_path / "ta" / "office" / "Hard" / "P002", size=(48, 64))
    (traj / "intrinsics.txt").write_text("32 32 32 24\n")
    code, out = _check(capsys, "--dataset", "tartanair", "--root", str(tmp_path / "ta"))
    assert code == 0 and "office/Hard/P002" in out, out
    (traj / "flow" / "000001_000002_mask.npy").unlink()
    report = check_dataset("tartanair", tmp_path / "ta")
    assert not report.ok
    assert any("1 of 10 flow files missing" in p and "000001_000002_mask.npy" in p for p in report.problems)


def test_unknown_dataset_and_options(tmp_path, capsys):
    code, out = _check(capsys, "--dataset", "nuscenes", "--root", str(tmp_path))
    assert code == 1 and "unknown dataset 'nuscenes'" in out
    frames = write_folder(tmp_path / "frames")
    (frames / "intrinsics.txt").unlink()
    code, out = _check(capsys, "--dataset", "folder", "--root", str(frames))
    assert code == 1 and "intrinsics needed" in out
    code, out = _check(capsys, "--dataset", "folder", "--root", str(frames), "--intrinsics", "30,30,15.5,11.5")
    assert code == 0, out


def test_roots_from_env_and_config(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(ENV_VAR, raising=False)
    with pytest.raises(UserError, match=ENV_VAR):
        dataset_root("kitti")
    assert dataset_root("kitti", config={"data": {"roots": {"kitti": "/x/k"}}}).as_posix() == "/x/k"
    assert dataset_root("kitti", config={"data": {"root": "/x"}}).as_posix() == "/x/kitti"
    assert dataset_root("kitti", root="/y").as_posix() == "/y"
    write_kitti(tmp_path / "kitti")
    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    assert dataset_root("kitti") == tmp_path / "kitti"
    code, out = _check(capsys, "--dataset", "kitti")
    assert code == 0 and "03" in out
    config = tmp_path / "c.yaml"
    config.write_text(f"data:\n  roots:\n    kitti: {tmp_path / 'nowhere'}\n")
    code, out = _check(capsys, "--dataset", "kitti", "--config", str(config))
    assert code == 1
