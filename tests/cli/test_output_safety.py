"""`run`, `demo` and `synth` never clobber: a non-empty --out is refused unless --overwrite, which replaces only
the command's own files (removing its stale ones) and keeps the user's."""

import json

import numpy as np
import pytest

from cuvo.cli.main import main

pytestmark = pytest.mark.usefixtures("one_thread")

FAST = ["--weights", "random", "--size", "288x544", "--flow-iters", "1", "--no-progress", "--max-frames", "2"]


@pytest.fixture(scope="module")
def kitti(shared_dir):
    clip = shared_dir / "data" / "kitti_odom_06_clip"
    P0 = np.loadtxt(clip / "calib.txt")[0].reshape(3, 4)
    return clip / "image_0", f"{P0[0, 0]},{P0[1, 1]},{P0[0, 2]},{P0[1, 2]}"


def _run(kitti, out, *extra):
    frames, intrinsics = kitti
    return main(["run", "--input", str(frames), "--intrinsics", intrinsics, "--out", str(out), *FAST, *extra])


def test_run_refuses_a_folder_with_a_users_file_and_overwrite_keeps_it(kitti, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "trajectory.txt").write_text("my own trajectory\n")
    assert _run(kitti, out) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not empty" in err[0] and "--overwrite" in err[0], err
    assert (out / "trajectory.txt").read_text() == "my own trajectory\n"  # nothing touched
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "trajectory.txt"]

    assert _run(kitti, out, "--overwrite") == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert len((out / "trajectory.txt").read_text().splitlines()) == 2
    assert json.loads((out / "run.json").read_text())["complete"] is True


def test_run_overwrite_removes_its_own_stale_files(kitti, tmp_path, capsys):
    out = tmp_path / "out"
    assert _run(kitti, out, "--format", "kitti") == 0
    assert (out / "times.txt").is_file() and (out / "trajectory.png").is_file()
    assert _run(kitti, out, "--no-plot") == 1  # an earlier run's output is not replaced silently either
    assert "not empty" in capsys.readouterr().err
    assert _run(kitti, out, "--no-plot", "--overwrite") == 0
    # a TUM run without a plot: the KITTI run's times.txt and the old plot are gone
    assert sorted(p.name for p in out.iterdir()) == ["run.json", "trajectory.txt", "uncertainty.txt"]
    assert json.loads((out / "run.json").read_text())["format"] == "tum"


def test_demo_refuses_a_non_empty_folder_before_any_work(tmp_path, capsys):
    out = tmp_path / "demo"
    out.mkdir()
    (out / "trajectory.png").write_bytes(b"my picture")
    assert main(["demo", "--quick", "--weights", "random", "--out", str(out), "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cuvo demo: error:" in err[0] and "--overwrite" in err[0]
    assert (out / "trajectory.png").read_bytes() == b"my picture"


def test_one_policy_for_every_command(tmp_path):
    from cuvo.output_folder import prepare_output_dir

    out = tmp_path / "o"
    out.mkdir()
    (out / "mine.txt").write_text("x")
    (out / "stale").mkdir()
    (out / "stale" / "f").write_text("y")
    (out / "run.json").write_text("{}")
    from cuvo.errors import UserError

    with pytest.raises(UserError, match="not empty"):
        prepare_output_dir(out, ("run.json", "stale"), overwrite=False, command="cuvo x")
    prepare_output_dir(out, ("run.json", "stale", "absent.txt"), overwrite=True, command="cuvo x")
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(UserError, match="is a file"):
        prepare_output_dir(blocker / "a" / "b", (), overwrite=True, command="cuvo x")
    assert blocker.read_text() == "x"
