"""Bad input gives a clear error naming the file; nothing is dropped silently (opt-in skips report counts)."""

import warnings

import numpy as np
import pytest

from cuvo.data import euroc, folder, kitti, tartanair, tartanair_testset, tum
from cuvo.data.cameras import read_intrinsics_file
from cuvo.data.images import decode_image
from cuvo.errors import DataFormatError, UserError
from test_data_layouts import (
    H,
    N,
    W,
    euroc_sensor_yaml,
    write_euroc,
    write_kitti,
    write_tartanair_test,
    write_tartanair_traj,
    write_tum,
)


def _truncate(path, keep=0.5):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def test_missing_files_are_named(tmp_path):
    root = write_kitti(tmp_path / "k")
    (root / "sequences/03/calib.txt").unlink()
    with pytest.raises(UserError, match=r"sequences/03/calib.txt: calibration file not found"):
        kitti.open_sequence(root, "03")
    root = write_kitti(tmp_path / "k2")
    (root / "sequences/03/times.txt").unlink()
    with pytest.raises(UserError, match=r"times.txt: timestamps file not found"):
        kitti.open_sequence(root, "03")
    with pytest.raises(UserError, match=r"image_1: image folder not found \(this sequence has: image_0, image_2\)"):
        kitti.open_sequence(root, "03", camera="image_1")
    traj = write_tartanair_traj(tmp_path / "t" / "env" / "Easy" / "P000", size=(H, W))
    (traj / "pose_left.txt").unlink()
    with pytest.raises(UserError, match=r"P000/pose_left.txt: ground-truth pose file not found"):
        tartanair.TartanAirPairs(tmp_path / "t")
    # a frame listed in rgb.txt that is not there
    root = write_tum(tmp_path / "tum")
    victim = sorted((root / "rgbd_dataset_freiburg1_xyz" / "rgb").iterdir())[2]
    victim.unlink()
    with pytest.raises(UserError, match=f"{victim}: image file not found"):
        tum.open_sequence(root, "rgbd_dataset_freiburg1_xyz")
    # a missing TartanAir flow/depth file at load time
    traj = write_tartanair_traj(tmp_path / "t2" / "env" / "Easy" / "P000", size=(H, W))
    (traj / "depth_left" / "000002_left_depth.npy").unlink()
    cam = tartanair.make_camera(16, 16, 16, 12, W, H)
    pairs = tartanair.TartanAirPairs(tmp_path / "t2", load=("depth",), camera=cam)
    with pytest.raises(UserError, match=r"000002_left_depth.npy: TartanAir depth file not found"):
        pairs[1]


def test_truncated_and_malformed_pose_files(tmp_path):
    root = write_kitti(tmp_path / "a")
    poses = root / "poses" / "03.txt"
    lines = poses.read_text().splitlines()
    lines[3] = " ".join(lines[3].split()[:11])
    poses.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFormatError, match=r"poses/03.txt:4: expected 12 or 13 values"):
        kitti.open_sequence(root, "03")
    traj = write_tartanair_traj(tmp_path / "b" / "env" / "Easy" / "P000", size=(H, W))
    text = (traj / "pose_left.txt").read_text()
    (traj / "pose_left.txt").write_text(text.replace("0 0 0 0 1\n", "0 0 zero 0 1\n", 1))
    with pytest.raises(DataFormatError, match=r"pose_left.txt:1: not a number"):
        tartanair.TartanAirPairs(tmp_path / "b")
    root = write_tum(tmp_path / "c")
    gt = root / "rgbd_dataset_freiburg1_xyz" / "groundtruth.txt"
    _truncate(gt, 0.5)  # cut in the middle of a line
    with pytest.raises(DataFormatError, match=r"groundtruth.txt:\d+: expected 8 values"):
        tum.open_sequence(root, "rgbd_dataset_freiburg1_xyz")
    root = write_tum(tmp_path / "d")
    rgb = root / "rgbd_dataset_freiburg1_xyz" / "rgb.txt"
    rgb.write_text(rgb.read_text() + "12.5\n")
    with pytest.raises(DataFormatError, match=r"rgb.txt:\d+: expected 'timestamp filename'"):
        tum.open_sequence(root, "rgbd_dataset_freiburg1_xyz")


def test_frame_pose_count_mismatch(tmp_path):
    root = write_kitti(tmp_path / "a")
    poses = root / "poses" / "03.txt"
    poses.write_text("".join(poses.read_text().splitlines(keepends=True)[:-1]))
    with pytest.raises(DataFormatError, match=rf"poses/03.txt: has {N - 1} poses but .*image_0 has {N} frames"):
        kitti.open_sequence(root, "03")
    times = root / "sequences/03/times.txt"
    times.write_text(times.read_text() + "9.9\n")
    with pytest.raises(DataFormatError, match=rf"times.txt: has {N + 1} timestamps but .* has {N} frames"):
        kitti.open_sequence(root, "03")
    traj = write_tartanair_traj(tmp_path / "b" / "env" / "Easy" / "P000", size=(H, W))
    (traj / "image_left" / f"{N - 1:06d}_left.png").unlink()
    with pytest.raises(DataFormatError, match=rf"pose_left.txt: has {N} poses but .* has {N - 1} frames"):
        tartanair.TartanAirPairs(tmp_path / "b")
    (traj / "image_left" / "000002_left.png").unlink()
    with pytest.raises(UserError, match=r"frame 000002_left.png is missing"):
        tartanair.TartanAirPairs(tmp_path / "b")
    root = write_tartanair_test(tmp_path / "c")
    gt = root / "mono_gt" / "ME000.txt"
    gt.write_text(gt.read_text() + "1 0 0 0 0 0 1\n")
    with pytest.raises(DataFormatError, match=rf"mono_gt/ME000.txt: has {N + 1} poses but .* has {N} frames"):
        tartanair_testset.open_sequence(root, "ME000")


def test_corrupt_png(tmp_path):
    good = tmp_path / "good.png"
    import cv2

    cv2.imwrite(str(good), np.zeros((8, 8), np.uint8))
    bad = tmp_path / "bad.png"
    bad.write_bytes(good.read_bytes()[:30])
    with pytest.raises(DataFormatError, match=rf"{bad}: cannot decode image"):
        decode_image(bad)
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(DataFormatError, match="image file is empty"):
        decode_image(empty)

    root = write_kitti(tmp_path / "k")
    victim = root / "sequences/03/image_0/000002.png"
    _truncate(victim, 0.4)
    seq = kitti.open_sequence(root, "03")  # opening checks existence only
    with pytest.raises(DataFormatError, match=rf"{victim}: cannot decode image"):
        seq.image(2)
    # opt-in skip: decodes every frame once, leaves the corrupt one out and says so
    with pytest.warns(UserWarning, match=r"skipped 1 frame\(s\) on request"):
        skipped = kitti.open_sequence(root, "03", skip_bad=True)
    assert len(skipped) == N - 1 and skipped.summary()["skipped"] == 1
    assert skipped.skipped[0][0] == str(victim)
    np.testing.assert_allclose(skipped.timestamps, 0.1 * np.array([0, 1, 3, 4, 5]))
    assert skipped.motion(1, 2)[2, 3] == pytest.approx(2 * 0.25)  # frames 1 -> 3: the gap is visible
    # training pairs: the corrupt image fails loudly
    traj = write_tartanair_traj(tmp_path / "t" / "env" / "Easy" / "P000", size=(H, W))
    _truncate(traj / "image_left" / "000003_left.png", 0.3)
    pairs = tartanair.TartanAirPairs(tmp_path / "t", load=("image",), camera=tartanair.make_camera(16, 16, 16, 12, W, H))
    with pytest.raises(DataFormatError, match=r"000003_left.png: cannot decode image"):
        pairs[2]


def test_unknown_camera_model(tmp_path):
    root = write_euroc(tmp_path / "a", sensor=euroc_sensor_yaml(model="omni"))
    with pytest.raises(DataFormatError, match=r"cam0/sensor.yaml: unknown camera model 'omni'"):
        euroc.open_sequence(root, "MH_01_easy")
    root = write_euroc(tmp_path / "b", sensor=euroc_sensor_yaml(distortion="fov"))
    with pytest.raises(DataFormatError, match=r"sensor.yaml: unknown distortion model 'fov'"):
        euroc.open_sequence(root, "MH_01_easy")
    root = write_euroc(tmp_path / "c", sensor=euroc_sensor_yaml(coeffs=(0.1, 0.2, 0.3)))
    with pytest.raises(DataFormatError, match=r"sensor.yaml: radial-tangential distortion needs 4, 5 or 8"):
        euroc.open_sequence(root, "MH_01_easy")
    cam = tmp_path / "cam.yaml"
    cam.write_text("camera_model: double_sphere\nfx: 1\nfy: 1\ncx: 0\ncy: 0\n")
    with pytest.raises(DataFormatError, match=r"cam.yaml: unknown camera model 'double_sphere'"):
        read_intrinsics_file(cam)
    txt = tmp_path / "k.txt"
    txt.write_text("100 100 abc 20\n")
    with pytest.raises(DataFormatError, match=r"k.txt:1: non-numeric value"):
        read_intrinsics_file(txt)


def test_tum_unknown_camera_and_folder_without_intrinsics(tmp_path):
    root = write_tum(tmp_path, name="my_recording")
    with pytest.raises(UserError, match="cannot tell the camera"):
        tum.open_sequence(root, "my_recording")
    assert tum.open_sequence(root, "my_recording", camera="fr2").intrinsics[0] == pytest.approx(520.908620)
    frames = tmp_path / "frames"
    frames.mkdir()
    (root / "my_recording" / "rgb").rename(frames / "rgb")
    with pytest.raises(UserError, match="intrinsics needed"):
        folder.open_sequence(frames / "rgb")
    with pytest.raises(UserError, match="neither an existing file nor numbers"):
        folder.open_sequence(frames / "rgb", camera="nonsense.yaml")


def test_ground_truth_not_extrapolated(tmp_path):
    root = write_tum(tmp_path)
    gt = root / "rgbd_dataset_freiburg1_xyz" / "groundtruth.txt"
    lines = gt.read_text().splitlines()
    gt.write_text("\n".join(lines[:2] + lines[12:]) + "\n")  # ground truth starts after frame 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        seq = tum.open_sequence(root, "rgbd_dataset_freiburg1_xyz")
    assert seq.pose_valid.tolist() == [False, False] + [True] * (N - 2)
    assert seq.summary()["ground_truth"] == N - 2
    assert seq.pair_indices() == [(i, i + 1) for i in range(2, N - 1)]
    with pytest.raises(UserError, match="frame 0 .* has no ground truth"):
        seq.motion(0, 1)


def test_data_size_must_match_the_camera(tmp_path):
    write_tartanair_traj(tmp_path / "env" / "Easy" / "P000", size=(H, W))  # no camera file: TartanAir's 640x480
    pairs = tartanair.TartanAirPairs(tmp_path, load=("flow",))
    with pytest.raises(DataFormatError, match=rf"000000_000001_flow.npy: is {W}x{H} but the camera .* is 640x480"):
        pairs[0]
    from cuvo.data.check import check_dataset

    report = check_dataset("tartanair", tmp_path)
    assert not report.ok and any(f"is {W}x{H} but the camera is 640x480" in p for p in report.problems)


def test_read_intrinsics_file_reads_kitti_calib_with_and_without_labels(tmp_path, shared_dir):
    """The real clip's calib.txt has unlabelled P0/P1 rows; the odometry devkit's has `P0:` labels."""
    real = read_intrinsics_file(shared_dir / "data" / "kitti_odom_06_clip" / "calib.txt")
    assert (real.fx, real.fy, real.cx, real.cy) == (707.0912, 707.0912, 601.8873, 183.1104)
    rows = (shared_dir / "data" / "kitti_odom_06_clip" / "calib.txt").read_text().strip().splitlines()
    labelled = tmp_path / "calib.txt"
    labelled.write_text("".join(f"P{k}: {row}\n" for k, row in enumerate(rows)) + "Tr: " + " ".join(["0"] * 12) + "\n")
    cam = read_intrinsics_file(labelled)
    assert (cam.fx, cam.cx, cam.cy) == (real.fx, real.cx, real.cy)
