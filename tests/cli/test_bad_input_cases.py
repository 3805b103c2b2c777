"""What the CLI must never do, one test each: silently wrong results, tracebacks and misleading messages.

Output-folder safety is in test_output_safety.py, resume and progress in tests/train/test_resume_reporting.py.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from cuvo.cli.main import main
from cuvo.errors import UserError

pytestmark = pytest.mark.usefixtures("one_thread")

REPO = Path(__file__).resolve().parents[2]
NOT_UTF8 = b"\xff\xfe fx: 1\n\xe9\xe9\n"


def _one_error_line(capsys, rc, command):
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1, err
    assert len(err) == 1 and err[0].startswith(f"cuvo {command}: error: "), err
    assert "Traceback" not in err[0]
    return err[0]


def _frames(folder: Path, kitti_clip: Path, count: int = 3) -> Path:
    folder.mkdir(parents=True)
    for i in range(count):
        shutil.copy(kitti_clip / "image_0" / f"{i:06d}.png", folder / f"{i:06d}.png")
    return folder


# -- silently wrong -----------------------------------------------------------------------------------


def test_mixed_frame_sizes_are_refused_by_run_and_data_check(kitti_clip, tmp_path, capsys):
    from cuvo.data import folder

    frames = _frames(tmp_path / "frames", kitti_clip)
    image = cv2.imread(str(frames / "000001.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(frames / "000001.png"), image[:300, :1000])
    seq = folder.open_sequence(frames, camera="707,707,601,183")
    seq.image(0)
    with pytest.raises(UserError, match=r"000001.png: is 1000x300 but the camera is 1226x370"):
        seq.image(1)
    # a KITTI tree with one frame of another size: `data check --deep` says so and exits 1
    seq_dir = tmp_path / "kitti" / "sequences" / "06"
    shutil.copytree(frames, seq_dir / "image_0")
    shutil.copy(kitti_clip / "calib.txt", seq_dir / "calib.txt")
    (seq_dir / "times.txt").write_text("".join(f"{0.1 * i:.6f}\n" for i in range(3)))
    rc = main(["data", "check", "--dataset", "kitti", "--root", str(tmp_path / "kitti"), "--deep"])
    out = capsys.readouterr().out
    assert rc == 1 and "is 1000x300 but the camera is 1226x370" in out


@pytest.mark.parametrize("intrinsics,message", [
    ("707,707,5000,183", r"principal point \(cx=5000, cy=183\) lies outside the 1226x370 image"),
    ("707,707,601,-20", r"principal point .* lies outside"),
    ("1e-9,707,601,183", r"focal length fx=1e-09 px gives a 180-degree field of view"),
    ("707,1e9,601,183", r"focal length fy=1e\+09 px gives a 2.12e-05-degree field of view"),
])
def test_intrinsics_that_cannot_fit_the_frames_are_refused(kitti_clip, tmp_path, capsys, intrinsics, message):
    out = tmp_path / "out"
    rc = main(["run", "--input", str(kitti_clip / "image_0"), "--intrinsics", intrinsics, "--out", str(out),
               "--weights", "random", "--size", "288x544", "--flow-iters", "1", "--max-frames", "2", "--no-progress"])
    assert re.search(message, _one_error_line(capsys, rc, "run"))
    assert not out.exists()


def _video(path: Path, frames: int, keep: float = 1.0) -> Path:
    writer = cv2.VideoWriter(str(path.with_suffix(".full.avi")), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    for i in range(frames):
        writer.write(np.random.default_rng(i).integers(0, 255, (48, 64, 3), dtype=np.uint8))
    writer.release()
    data = path.with_suffix(".full.avi").read_bytes()
    path.write_bytes(data[:int(len(data) * keep)])
    return path


def test_a_video_that_decodes_short_warns_and_is_marked_incomplete(tmp_path):
    from cuvo.data import video

    whole = video.open_sequence(_video(tmp_path / "whole.avi", 12), camera="50,50,32,24")
    assert len(whole) == 12 and "incomplete" not in whole.meta
    with pytest.warns(UserWarning, match=r"promises 12 frames but only 7 decode"):
        short = video.open_sequence(_video(tmp_path / "short.avi", 12, keep=0.6), camera="50,50,32,24")
    assert len(short) == 7 and "promises 12 frames" in short.meta["incomplete"]
    limited = video.open_sequence(tmp_path / "whole.avi", camera="50,50,32,24", max_frames=5)
    assert len(limited) == 5 and "incomplete" not in limited.meta  # the user's limit is not a short file


def test_run_over_a_short_video_says_complete_false(tmp_path, capsys):
    path = _video(tmp_path / "short.avi", 4, keep=0.55)
    out = tmp_path / "out"
    rc = main(["run", "--input", str(path), "--intrinsics", "50,50,32,24", "--out", str(out), "--weights", "random",
               "--size", "288x544", "--flow-iters", "1", "--no-progress", "--no-plot"])
    err = capsys.readouterr().err
    assert rc == 0
    warning = [line for line in err.splitlines() if "warning" in line]
    assert len(warning) == 1 and warning[0].startswith("cuvo run: warning: ") and "promises 4 frames" in warning[0]
    meta = json.loads((out / "run.json").read_text())
    assert meta["complete"] is False and "promises 4 frames" in meta["incomplete"]
    assert meta["frames"] == len((out / "trajectory.txt").read_text().splitlines()) < 4


def test_the_sha256_pin_holds_for_bundled_and_random_weights():
    from cuvo.weights.bundled import REGISTRY
    from cuvo.weights.checkpoint import load_cuvo
    from cuvo.weights.safe_load import WeightsError

    with pytest.raises(WeightsError, match="sha256 mismatch"):
        load_cuvo("cuvo_synthetic", expected_sha256="0" * 64)
    with pytest.raises(WeightsError, match="random weights have no file"):
        load_cuvo("random", expected_sha256="0" * 64)
    model = load_cuvo("cuvo_synthetic", expected_sha256=REGISTRY["cuvo_synthetic"].sha256.upper())
    assert model.weights_record.sha256 == REGISTRY["cuvo_synthetic"].sha256


def test_weights_with_nan_are_refused(tmp_path):
    import torch

    from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint
    from cuvo.weights.safe_load import WeightsError

    model = load_cuvo("random")
    with torch.no_grad():
        next(model.pose_net.parameters()).view(-1)[3] = float("nan")
    path = tmp_path / "nan.safetensors"
    save_cuvo_checkpoint(model, path)
    with pytest.raises(WeightsError, match=r"nan.safetensors: .*NaN or infinite values in 1 tensor"):
        load_cuvo(path)


@pytest.mark.parametrize("override,message", [
    ("optim.grad_clip=-5", "optim.grad_clip must be a finite positive norm or null"),
    ("optim.grad_clip=0", "optim.grad_clip must be a finite positive norm or null"),
    ("optim.lr=.nan", "optim.lr must be a finite positive number, got nan"),
    ("optim.lr=.inf", "optim.lr must be a finite positive number, got inf"),
    ("trainer.threads=0", "trainer.threads must be >= 1"),
])
def test_numeric_config_ranges(override, message, capsys):
    rc = main(["train", "--config", str(REPO / "configs" / "smoke" / "stage1.yaml"), override, "--print-config"])
    line = _one_error_line(capsys, rc, "train")
    assert message in line
    assert f"override '{override}'" in line and "stage1.yaml" not in line  # the override is at fault, not the file


def test_grad_clip_null_is_still_allowed():
    from cuvo.train.config import load_config

    assert load_config(REPO / "configs" / "smoke" / "stage1.yaml", ["optim.grad_clip=null"]).optim.grad_clip is None


@pytest.mark.parametrize("argv", [["--repeats", "0"], ["--threads", "0"], ["--repeats", "-1"]])
def test_profile_counts_must_be_positive(argv, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["profile", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and len(err) == 1 and "must be >= 1" in err[0]


def test_profile_library_refuses_zero_repeats():
    from cuvo.report.profile import profile_model

    with pytest.raises(UserError, match="repeats must be >= 1"):
        profile_model(object(), repeats=0)


# -- tracebacks ---------------------------------------------------------------------------------------


def test_non_utf8_files_are_one_line_naming_the_file(kitti_clip, tmp_path, capsys):
    bad = tmp_path / "bad.txt"
    bad.write_bytes(NOT_UTF8)
    frames = str(kitti_clip / "image_0")
    cases = [
        ("run", ["run", "--input", frames, "--camera", str(bad), "--out", str(tmp_path / "o1")]),
        ("run", ["run", "--input", frames, "--intrinsics", "707,707,601,183", "--timestamps", str(bad),
                 "--out", str(tmp_path / "o2")]),
        ("train", ["train", "--config", str(bad)]),
        ("experiment", ["experiment", "stage1-augmentation", "--merge", str(bad), "--report-only",
                        "--out", str(tmp_path / "grid")]),
    ]
    for command, argv in cases:
        line = _one_error_line(capsys, main(argv), command)
        assert "bad.txt" in line and "not UTF-8 text" in line, line


def test_output_paths_under_a_regular_file(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc = main(["train", "--config", str(REPO / "configs" / "smoke" / "stage1.yaml"), "--run-dir",
               str(blocker / "run"), "trainer.max_steps=1"])
    assert _one_error_line(capsys, rc, "train").endswith(f"{blocker / 'run'}: Not a directory")
    rc = main(["synth", "--out", str(blocker / "seq"), "--frames", "2", "--quiet"])
    assert "is a file" in _one_error_line(capsys, rc, "synth")
    assert blocker.read_text() == "x"


def test_a_closed_stdout_ends_quietly(tmp_path):
    script = "import sys; from cuvo.cli.main import main; sys.exit(main(['data', 'list']))"
    proc = subprocess.run(f"{sys.executable} -c \"{script}\" | head -1", shell=True, capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)
    assert proc.stdout.count("\n") == 1 and proc.stdout.startswith("tartanair")
    assert proc.stderr == ""


# -- misleading messages ------------------------------------------------------------------------------


def test_random_bytes_as_weights_are_not_called_a_code_carrying_pickle(tmp_path):
    from cuvo.weights.checkpoint import load_cuvo
    from cuvo.weights.safe_load import WeightsError

    path = tmp_path / "random.pth"
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(WeightsError) as error:
        load_cuvo(path)
    assert "not a weights file" in str(error.value) and "run code" not in str(error.value)
    broken = tmp_path / "broken.pth"
    broken.write_bytes(b"\x80\x02" + bytes(range(200, 256)))
    with pytest.raises(WeightsError) as error:
        load_cuvo(broken)
    assert "corrupt pickle" in str(error.value) and "run code" not in str(error.value)


def test_a_code_carrying_pickle_is_still_called_one(tmp_path):
    import os

    import torch

    from cuvo.weights.safe_load import WeightsError, read_tensor_file

    class Evil:
        def __reduce__(self):
            return (os.system, ("true",))

    path = tmp_path / "evil.pth"
    torch.save({"x": Evil()}, path)
    with pytest.raises(WeightsError, match="loading it would run code"):
        read_tensor_file(path)


def test_negative_intrinsics_reach_the_value_check(kitti_clip, tmp_path, capsys):
    rc = main(["run", "--input", str(kitti_clip / "image_0"), "--intrinsics", "-707,707,601,183", "--out",
               str(tmp_path / "o")])
    line = _one_error_line(capsys, rc, "run")
    assert "focal lengths must be positive" in line and "expected one argument" not in line


def test_the_readme_synth_example_parses():
    from cuvo.cli.main import build_parser

    lines = [ln.strip() for ln in (REPO / "README.md").read_text().splitlines() if ln.strip().startswith("cuvo synth")]
    assert lines
    for line in lines:
        args = build_parser().parse_args(line.split("#")[0].split()[1:])
        assert args.command == "synth"
        if "--contact-sheet" in line:
            assert args.contact_sheet.endswith(".png")


def test_profile_shows_progress(monkeypatch, capsys):
    import cuvo.weights.checkpoint

    def tiny(*args, **kwargs):
        import torch

        from cuvo.models.cuvo import CUVO, CUVOConfig
        from cuvo.models.flow import SEARAFT, SEARAFTConfig
        from cuvo.models.pose.config import PoseNetConfig

        torch.manual_seed(0)
        flow = SEARAFT(SEARAFTConfig(name="tiny", blocks_per_stage=(1, 1, 1), initial_dim=16, block_dims=(16, 24, 32),
                                     dim=32, radius=2, iters=1))
        pose = PoseNetConfig.for_variant("full", context_channels=32, decoder_channels=(32, 32, 16, 16, 8))
        return CUVO(CUVOConfig(variant="full", pose=pose, flow_iters=1), flow_net=flow)

    monkeypatch.setattr(cuvo.weights.checkpoint, "load_cuvo", tiny)
    assert main(["profile", "--size", "288x544", "--warmup", "0", "--repeats", "1", "--no-memory"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("cuvo profile: full model at 288x544")
    assert [line.split(":")[1].strip().split(" ")[0] for line in err[1:]] == ["[1/4]", "[2/4]", "[3/4]", "[4/4]"]
