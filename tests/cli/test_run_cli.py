"""`cuvo run` end to end: real KITTI frames -> trajectory -> `cuvo eval`, and one clear line for bad input."""

import hashlib
import json
import shutil

import numpy as np
import pytest

from cuvo.cli.main import main

pytestmark = pytest.mark.usefixtures("one_thread")



FAST = ["--weights", "random", "--size", "288x544", "--flow-iters", "1", "--no-progress"]


@pytest.fixture(scope="module")
def kitti(shared_dir):
    clip = shared_dir / "data" / "kitti_odom_06_clip"
    P0 = np.loadtxt(clip / "calib.txt")[0].reshape(3, 4)
    intrinsics = f"{P0[0, 0]},{P0[1, 1]},{P0[0, 2]},{P0[1, 2]}"
    return clip, intrinsics


def _error_line(capsys, rc):
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert len(err) == 1 and err[0].startswith("cuvo run: error: "), err
    return err[0]


def test_run_on_kitti_frames_then_eval(kitti, tmp_path, capsys):
    clip, intrinsics = kitti
    out = tmp_path / "out"
    rc = main(["run", "--input", str(clip / "image_0"), "--intrinsics", intrinsics, "--out", str(out),
               "--max-frames", "3", "--gt", str(clip / "poses.txt"), "--precision", "auto", *FAST])
    captured = capsys.readouterr()
    text = captured.out
    assert rc == 0 and "3 poses" in text and "ATE (sim3" in text
    from cuvo.models.flow.accelerate import native_bf16

    picked = "bf16" if native_bf16("cpu") else "fp32"  # auto: bf16 only with native bf16 matrix units
    assert f"precision: {picked} (auto: " in text
    lines = (out / "trajectory.txt").read_text().strip().splitlines()
    assert len(lines) == 3
    meta = json.loads((out / "run.json").read_text())
    assert meta["complete"] and meta["frames"] == 3 and meta["network_size"] == [288, 544]
    assert meta["precision"] == picked
    assert meta["intrinsics"] == pytest.approx([float(v) for v in intrinsics.split(",")])
    assert (out / "trajectory.png").stat().st_size > 10_000
    assert len((out / "uncertainty.txt").read_text().strip().splitlines()) == 1 + 2
    rc = main(["eval", "--est", str(out / "trajectory.txt"), "--gt", str(clip / "poses.txt")])
    assert rc == 0 and "ATE" in capsys.readouterr().out


def test_run_all_51_kitti_frames_with_the_bundled_model(kitti, tmp_path, capsys):
    """The whole pipeline on real frames: the 51 frames of the clip through the bundled model, intrinsics read from the
    clip's calib.txt, KITTI output, `cuvo eval` ATE, a plot with both trajectories."""
    clip, intrinsics = kitti
    out = tmp_path / "run"
    rc = main(["run", "--input", str(clip / "image_0"), "--camera", str(clip / "calib.txt"), "--out", str(out),
               "--format", "kitti", "--gt", str(clip / "poses.txt"), "--no-progress"])
    assert rc == 0 and "51 poses" in capsys.readouterr().out
    meta = json.loads((out / "run.json").read_text())
    assert meta["intrinsics"] == pytest.approx([float(v) for v in intrinsics.split(",")])
    assert meta["network_size"] == [112, 160] and meta["view"] == [448, 640]
    assert len((out / "trajectory.txt").read_text().strip().splitlines()) == 51
    assert len((out / "times.txt").read_text().strip().splitlines()) == 51
    rc = main(["eval", "--est", str(out / "trajectory.txt"), "--gt", str(clip / "poses.txt"),
               "--plot", str(tmp_path / "eval.png")])
    text = capsys.readouterr().out
    assert rc == 0 and "matched 51 of 51" in text and "ATE [m]" in text
    assert (out / "trajectory.png").stat().st_size > 10_000 and (tmp_path / "eval.png").stat().st_size > 10_000


def test_unreadable_frame_stops_with_one_line_and_keeps_the_poses_so_far(kitti, tmp_path, capsys):
    clip, intrinsics = kitti
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(2):
        shutil.copy(clip / "image_0" / f"{i:06d}.png", frames / f"{i:06d}.png")
    (frames / "000002.png").write_bytes(b"\x89PNG truncated")
    out = tmp_path / "out"
    rc = main(["run", "--input", str(frames), "--intrinsics", intrinsics, "--out", str(out), "--batch-size", "1", *FAST])
    line = _error_line(capsys, rc)
    assert "000002.png" in line and "decode" in line
    assert len((out / "trajectory.txt").read_text().strip().splitlines()) == 2
    assert json.loads((out / "run.json").read_text())["complete"] is False


def test_unreadable_first_frame(tmp_path, capsys):
    (tmp_path / "000000.png").write_bytes(b"not an image")
    (tmp_path / "000001.png").write_bytes(b"not an image")
    line = _error_line(capsys, main(["run", "--input", str(tmp_path), "--intrinsics", "1,1,1,1", *FAST]))
    assert "000000.png" in line


@pytest.mark.parametrize("bad", ["700,700,600", "700,abc,600,180", "0,700,600,180"])
def test_malformed_intrinsics(kitti, bad, capsys):
    clip, _ = kitti
    line = _error_line(capsys, main(["run", "--input", str(clip / "image_0"), "--intrinsics", bad, *FAST]))
    assert "--intrinsics" in line or "intrinsics" in line


def test_video_that_cannot_be_opened(tmp_path, capsys):
    video = tmp_path / "clip.mp4"
    video.write_bytes(b"\x00\x01 this is not a video" * 50)
    line = _error_line(capsys, main(["run", "--input", str(video), "--intrinsics", "500,500,320,240", *FAST]))
    assert "clip.mp4" in line and "video" in line


def test_weights_with_wrong_hash(kitti, tmp_path, capsys, monkeypatch):
    clip, intrinsics = kitti
    weights = tmp_path / "w.safetensors"
    weights.write_bytes(b"pretend weights")
    base = ["run", "--input", str(clip / "image_0"), "--intrinsics", intrinsics, "--out", str(tmp_path / "o"),
            "--no-progress"]
    line = _error_line(capsys, main([*base, "--weights", str(weights), "--weights-sha256", "0" * 64]))
    assert "sha256 mismatch" in line and "w.safetensors" in line
    # the bundled registry: a file whose hash is not the registered one is refused
    from cuvo.weights import bundled

    monkeypatch.setenv("CUVO_BUNDLED_DIR", str(tmp_path))
    (tmp_path / "cuvo_synthetic.safetensors").write_bytes(b"replaced file")
    monkeypatch.setitem(bundled.REGISTRY, "cuvo_synthetic",
                        bundled.BundledWeights("cuvo_synthetic", "cuvo_synthetic.safetensors",
                                               hashlib.sha256(b"the real file").hexdigest()))
    line = _error_line(capsys, main([*base, "--weights", "cuvo_synthetic"]))
    assert "sha256 mismatch" in line


def test_output_folder_not_writable(kitti, tmp_path, capsys):
    clip, intrinsics = kitti
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    for out in (blocker, blocker / "sub"):
        line = _error_line(capsys, main(["run", "--input", str(clip / "image_0"), "--intrinsics", intrinsics,
                                         "--out", str(out), *FAST]))
        assert "a_file" in line


def test_other_input_errors(kitti, tmp_path, capsys):
    clip, intrinsics = kitti
    cases = [
        (["--input", str(tmp_path / "missing")], "no such folder"),
        (["--input", "nosuchdataset:06"], "no such folder"),
        (["--input", str(clip / "image_0"), "--intrinsics", intrinsics, "--device", "cuda"], "cuda"),
        (["--input", str(clip / "image_0"), "--intrinsics", intrinsics, "--weights", str(tmp_path / "x.safetensors")],
         "not found"),
        (["--input", str(clip / "image_0"), "--intrinsics", intrinsics, "--scale", "gt"], "ground-truth"),
    ]
    for extra, expect in cases:
        args = ["run", *extra, "--out", str(tmp_path / "o"), "--no-progress"]
        if "--weights" not in extra:
            args += ["--weights", "random"]
        line = _error_line(capsys, main(args))
        assert expect in line, line


def test_run_on_a_video(kitti, tmp_path, capsys):
    import cv2

    clip, intrinsics = kitti
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (1226, 370))
    for i in range(3):
        writer.write(cv2.imread(str(clip / "image_0" / f"{i:06d}.png")))
    writer.release()
    out = tmp_path / "out"
    rc = main(["run", "--input", str(video), "--intrinsics", intrinsics, "--out", str(out), "--max-frames", "2",
               "--no-plot", *FAST])
    assert rc == 0 and "2 poses" in capsys.readouterr().out
    from cuvo.trajectory.io import read_tum

    traj = read_tum(out / "trajectory.txt")
    assert len(traj) == 2 and traj.timestamps[1] == pytest.approx(0.1, abs=1e-3)


def test_demo_quick(tmp_path, capsys):
    """The CI form of the demo on a randomly initialised model of the bundled architecture (112x160)."""
    from cuvo.weights.build_bundled import bundled_config
    from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint

    weights = save_cuvo_checkpoint(load_cuvo("random", config=bundled_config()), tmp_path / "w.safetensors")
    out = tmp_path / "demo"
    rc = main(["demo", "--quick", "--frames", "3", "--weights", str(weights), "--out", str(out), "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 0
    for row in ("CUVO", "constant velocity", "classical (ORB + E)"):
        assert row in text
    assert "sim3" in text and "tartanvo" in text
    from cuvo.trajectory.io import read_tum

    assert len(read_tum(out / "cuvo" / "trajectory.txt")) == 3
    assert len(read_tum(out / "sequence" / "groundtruth.txt")) == 3
    for name in ("trajectory.png", "uncertainty.png", "uncertainty_series.png"):
        assert (out / name).stat().st_size > 10_000
    assert len(list((out / "sequence" / "image_left").glob("*.png"))) == 3
    assert "network 112x160" in text and "frames 224x320" in text


def test_demo_passes_refine_to_the_runner(tmp_path, capsys, monkeypatch):
    """`cuvo demo --refine` refines (it shares the run-time flags of `cuvo run`), and run.json says so."""
    import cuvo.vo.refine as refine_module
    from cuvo.weights.build_bundled import bundled_config
    from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint

    calls = []
    original = refine_module.refine_pose
    monkeypatch.setattr(refine_module, "refine_pose", lambda *a, **k: calls.append(1) or original(*a, **k))
    weights = save_cuvo_checkpoint(load_cuvo("random", config=bundled_config()), tmp_path / "w.safetensors")
    out = tmp_path / "demo"
    rc = main(["demo", "--quick", "--frames", "3", "--weights", str(weights), "--out", str(out), "--no-progress",
               "--refine"])
    capsys.readouterr()
    assert rc == 0 and len(calls) == 2
    assert json.loads((out / "cuvo" / "run.json").read_text())["refine"] is True


def test_demo_refuses_without_the_bundled_weights(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CUVO_BUNDLED_DIR", str(tmp_path / "empty"))
    rc = main(["demo", "--quick", "--out", str(tmp_path / "demo")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1
    assert "bundled weights 'cuvo_synthetic' are not installed" in err[0] and "--weights" in err[0]


@pytest.mark.slow
def test_demo_full_with_a_checkpoint(tmp_path, capsys):
    """The default demo (30 frames at 448x640) end to end, from a checkpoint file standing in for the bundled one."""
    import time

    from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint

    weights = save_cuvo_checkpoint(load_cuvo("random"), tmp_path / "w.safetensors")
    start = time.perf_counter()
    assert main(["demo", "--weights", str(weights), "--out", str(tmp_path / "demo"), "--no-progress"]) == 0
    assert "ATE [m]" in capsys.readouterr().out
    print(f"demo took {time.perf_counter() - start:.0f} s")
