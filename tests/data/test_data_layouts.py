"""Tiny generated trees in every layout load with the right motions (a known forward motion is +z) and
timestamps. The writers here are also used by the error and `cuvo data check` tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from cuvo.data import eth3d, euroc, folder, kitti, tartanair, tartanair_testset, tum, video
from cuvo.data.registry import dataset_names, get_adapter

N = 6
STEP = 0.25  # metres per frame along the optical axis
H, W = 24, 32


def _image(rng, gray=False):
    img = rng.integers(0, 256, size=(H, W) if gray else (H, W, 3), dtype=np.uint8)
    return cv2.GaussianBlur(img, (3, 3), 0)


def _write_png(path: Path, img) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), img)
    return path


# --- writers (one per layout) -------------------------------------------------------------------------

def write_tartanair_traj(folder: Path, n=N, seed=0, with_flow=True, with_depth=True, size=(480, 640)) -> Path:
    """ENV/Easy/P000 folder with forward (NED +x) motion; flow/mask/depth contain recognisable values."""
    rng = np.random.default_rng(seed)
    h, w = size
    for i in range(n):
        _write_png(folder / "image_left" / f"{i:06d}_left.png", rng.integers(0, 256, (h, w, 3), dtype=np.uint8))
        if with_depth:
            (folder / "depth_left").mkdir(exist_ok=True)
            np.save(folder / "depth_left" / f"{i:06d}_left_depth.npy", np.full((h, w), 5.0 + i, np.float32))
        if with_flow and i < n - 1:
            (folder / "flow").mkdir(exist_ok=True)
            np.save(folder / "flow" / f"{i:06d}_{i + 1:06d}_flow.npy", np.full((h, w, 2), [i, -i], np.float32))
            mask = np.zeros((h, w), np.uint8)
            mask[0, :] = 100
            mask[1, :3] = 10
            np.save(folder / "flow" / f"{i:06d}_{i + 1:06d}_mask.npy", mask)
    # NED: x forward; identity orientation
    lines = [f"{STEP * i:.6f} 0 0 0 0 0 1" for i in range(n)]
    (folder / "pose_left.txt").write_text("\n".join(lines) + "\n")
    return folder


def write_tartanair_tree(root: Path, envs=("envA", "envB"), difficulties=("Easy", "Hard"), trajs=2, n=N) -> Path:
    seed = 0
    for env in envs:
        for diff in difficulties:
            for t in range(trajs):
                write_tartanair_traj(root / env / diff / f"P{t:03d}", n=n, seed=seed, size=(H, W))
                seed += 1
    return root


def write_tartanair_test(root: Path, names=("ME000", "MH001"), n=N) -> Path:
    rng = np.random.default_rng(1)
    for name in names:
        for i in range(n):  # TartanAir's 640x480 (smooth content: small files)
            _write_png(root / "mono" / name / f"{i:06d}.png", cv2.resize(_image(rng), (640, 480)))
        (root / "mono_gt").mkdir(exist_ok=True)
        (root / "mono_gt" / f"{name}.txt").write_text("".join(f"{STEP * i} 0 0 0 0 0 1\n" for i in range(n)))
    return root


KITTI_P0 = [[700.0, 0, 16.0, 0], [0, 700.0, 12.0, 0], [0, 0, 1, 0]]
KITTI_P2 = [[700.0, 0, 16.5, 700.0 * 0.06], [0, 700.0, 12.5, 0], [0, 0, 1, 0.003]]


def write_kitti(root: Path, seq="03", n=N, with_poses=True, cameras=("image_0", "image_2")) -> Path:
    rng = np.random.default_rng(2)
    s = root / "sequences" / seq
    for cam in cameras:
        for i in range(n):
            _write_png(s / cam / f"{i:06d}.png", _image(rng, gray=cam in ("image_0", "image_1")))
    P1 = [[700.0, 0, 16.0, -700.0 * 0.54], [0, 700.0, 12.0, 0], [0, 0, 1, 0]]
    rows = {"P0": KITTI_P0, "P1": P1, "P2": KITTI_P2, "P3": KITTI_P2}
    (s / "calib.txt").write_text("".join(f"{k}: " + " ".join(f"{v:.12e}" for v in np.ravel(P)) + "\n"
                                         for k, P in rows.items()))
    (s / "times.txt").write_text("".join(f"{0.1 * i:.6e}\n" for i in range(n)))
    if with_poses:
        (root / "poses").mkdir(exist_ok=True)
        (root / "poses" / f"{seq}.txt").write_text(
            "".join(f"1 0 0 0 0 1 0 0 0 0 1 {STEP * i:.6e}\n" for i in range(n)))
    return root


def write_tum(root: Path, name="rgbd_dataset_freiburg1_xyz", n=N, gt=True) -> Path:
    """30 Hz frames, 100 Hz ground truth moving along +z at STEP*30 m/s (camera-to-world, identity rotation)."""
    rng = np.random.default_rng(3)
    s = root / name
    t0 = 1305031102.175304
    times = t0 + np.arange(n) / 30.0
    lines = ["# color images", "# file: 'rgbd_dataset_freiburg1_xyz.bag'", "# timestamp filename"]
    for t in times:
        _write_png(s / "rgb" / f"{t:.6f}.png", cv2.resize(_image(rng), (640, 480)))
        lines.append(f"{t:.6f} rgb/{t:.6f}.png")
    (s / "rgb.txt").write_text("\n".join(lines) + "\n")
    if gt:
        speed = STEP * 30
        gts = np.round(t0 - 0.05 + np.arange(int(n / 30 * 100) + 12) / 100.0, 4)
        (s / "groundtruth.txt").write_text("# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n" + "".join(
            f"{t:.4f} 1.0 2.0 {3.0 + speed * (t - t0):.6f} 0 0 0 1\n" for t in gts))
    return root


EUROC_T_BS = np.array([[0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975],
                       [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768],
                       [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949],
                       [0.0, 0.0, 0.0, 1.0]])


def euroc_sensor_yaml(model="pinhole", distortion="radial-tangential", coeffs=(-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05)):
    data = ", ".join(f"{v:.12g}" for v in EUROC_T_BS.ravel())
    return (f"%YAML:1.0\n# General sensor definitions.\nsensor_type: camera\ncomment: VI-Sensor cam0 (MT9M034)\n"
            f"T_BS:\n  cols: 4\n  rows: 4\n  data: [{data}]\nrate_hz: 20\nresolution: [{W}, {H}]\n"
            f"camera_model: {model}\nintrinsics: [45.8654, 45.7296, 15.7215, 12.8375]\n"
            f"distortion_model: {distortion}\ndistortion_coefficients: [{', '.join(str(c) for c in coeffs)}]\n")


def write_euroc(root: Path, name="MH_01_easy", n=N, sensor=None) -> Path:
    """20 Hz camera moving along its own +z (world frame = first camera frame rotated), 200 Hz body GT."""
    rng = np.random.default_rng(4)
    cam = root / name / "mav0" / "cam0"
    t0 = 1403636579763555584
    lines = ["#timestamp [ns],filename"]
    for i in range(n):
        ns = t0 + i * 50_000_000
        _write_png(cam / "data" / f"{ns}.png", _image(rng, gray=True))
        lines.append(f"{ns},{ns}.png")
    (cam / "data.csv").write_text("\n".join(lines) + "\n")
    (cam / "sensor.yaml").write_text(sensor or euroc_sensor_yaml())
    gt_dir = root / name / "mav0" / "state_groundtruth_estimate0"
    gt_dir.mkdir(parents=True)
    from scipy.spatial.transform import Rotation

    R_w_c = Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_matrix()
    rows = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
            "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x, b_w_RS_S_y, b_w_RS_S_z, "
            "b_a_RS_S_x, b_a_RS_S_y, b_a_RS_S_z"]
    speed = STEP * 20  # m/s
    for k in range(-3, n * 10):
        ns = t0 + k * 5_000_000
        T_w_c = np.eye(4)
        T_w_c[:3, :3] = R_w_c
        T_w_c[:3, 3] = np.array([1.0, 2.0, 3.0]) + R_w_c @ np.array([0, 0, speed * k * 0.005])
        T_w_b = T_w_c @ np.linalg.inv(EUROC_T_BS)
        qx, qy, qz, qw = Rotation.from_matrix(T_w_b[:3, :3]).as_quat()
        p = T_w_b[:3, 3]
        rows.append(f"{ns},{p[0]:.9f},{p[1]:.9f},{p[2]:.9f},{qw:.12f},{qx:.12f},{qy:.12f},{qz:.12f},0,0,0,0,0,0,0,0,0")
    (gt_dir / "data.csv").write_text("\n".join(rows) + "\n")
    return root


def write_eth3d(root: Path, name="sofa_1", n=N) -> Path:
    rng = np.random.default_rng(5)
    s = root / name
    t0 = 3451.6123
    times = t0 + np.arange(n) / 27.0
    for t in times:
        _write_png(s / "rgb" / f"{t:.6f}.png", _image(rng))
    (s / "rgb.txt").write_text("".join(f"{t:.6f} rgb/{t:.6f}.png\n" for t in times))
    (s / "calibration.txt").write_text("30.5 31.5 15.25 11.75\n")
    (s / "groundtruth.txt").write_text("# timestamp tx ty tz qx qy qz qw\n" + "".join(
        f"{t:.6f} 0 0 {STEP * i:.6f} 0 0 0 1\n" for i, t in enumerate(times)))
    return root


def write_folder(root: Path, n=N) -> Path:
    rng = np.random.default_rng(6)
    for i in range(n):
        _write_png(root / f"frame{i}.png", _image(rng))  # natural order: frame2 before frame10
    (root / "intrinsics.txt").write_text("30 30 15.5 11.5\n")
    (root / "times.txt").write_text("".join(f"{10 + 0.5 * i}\n" for i in range(n)))
    return root


def write_video(path: Path, n=N, fps=10.0) -> Path:
    rng = np.random.default_rng(7)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H))
    assert writer.isOpened()
    for _ in range(n):
        writer.write(_image(rng))
    writer.release()
    return path


def _assert_forward(seq, n=N, step=STEP, atol=1e-6):
    assert len(seq) == n
    for i in range(n - 1):
        T = seq.motion(i, i + 1)
        np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-6)
        np.testing.assert_allclose(T[:3, 3], [0, 0, step], atol=atol)


# --- tests --------------------------------------------------------------------------------------------

def test_registry_knows_every_layout():
    assert set(dataset_names()) == {"tartanair", "tartanair_test", "kitti", "tum", "euroc", "eth3d", "folder", "video"}
    for name in dataset_names():
        adapter = get_adapter(name)
        assert adapter.NAME == name and adapter.LAYOUT and callable(adapter.open_sequence)
    assert get_adapter("TUM-RGBD").NAME == "tum"


def test_tartanair_training_tree(tmp_path):
    root = write_tartanair_tree(tmp_path)
    assert tartanair.list_sequences(root) == [f"{e}/{d}/P{t:03d}" for e in ("envA", "envB")
                                              for d in ("Easy", "Hard") for t in range(2)]
    pairs = tartanair.TartanAirPairs(root, load=("image", "flow", "depth"), camera=tartanair.make_camera(16, 16, 16, 12, W, H))
    assert len(pairs) == 8 * (N - 1)
    s = pairs[3]
    assert s.meta["indices"] == (3, 4) and s.meta["sequence"] == "envA/Easy/P000"
    expected = np.eye(4)
    expected[2, 3] = STEP
    np.testing.assert_allclose(s.T_c0_c1.numpy(), expected, atol=1e-12)
    assert s.T_c0_c1.dtype == torch.float64 and s.flow.shape == (2, H, W) and s.valid.dtype == torch.bool
    assert (s.flow[0] == 3).all() and (s.flow[1] == -3).all()
    assert not s.valid[0].any() and not s.valid[1, :3].any() and s.valid[2:].all() and not s.dynamic.any()
    assert (s.depth0 == 8).all() and (s.depth1 == 9).all() and s.image0.shape == (3, H, W)
    # selection and gaps
    sel = tartanair.TartanAirPairs(root, environments=["envB"], difficulties=["hard"], load=("flow",),
                                   camera=tartanair.make_camera(16, 16, 16, 12, W, H))
    assert len(sel) == 2 * (N - 1) and all(sel.pair_id(k)[0].startswith("envB/Hard/") for k in range(len(sel)))
    assert sel[0].image0 is None
    gap2 = tartanair.TartanAirPairs(root, trajectories=["envA/Easy/P001"], gaps=(1, 2), load=("image",),
                                    camera=tartanair.make_camera(16, 16, 16, 12, W, H))
    assert len(gap2) == (N - 1) + (N - 2)
    assert gap2[len(gap2) - 1].T_c0_c1[2, 3].item() == pytest.approx(2 * STEP)


def test_tartanair_deterministic_nested_subsets(tmp_path):
    root = write_tartanair_tree(tmp_path)
    cam = tartanair.make_camera(16, 16, 16, 12, W, H)
    ids = {}
    for size in (5, 12, 30):
        d = tartanair.TartanAirPairs(root, load=("flow",), size=size, subset_seed=7, camera=cam)
        assert len(d) == size and d.total_pairs == 40
        ids[size] = {d.pair_id(k) for k in range(size)}
        again = tartanair.TartanAirPairs(root, load=("flow",), size=size, subset_seed=7, camera=cam)
        assert {again.pair_id(k) for k in range(size)} == ids[size]
    assert ids[5] < ids[12] < ids[30]  # 27k within 90k within 270k
    other = tartanair.TartanAirPairs(root, load=("flow",), size=12, subset_seed=8, camera=cam)
    assert {other.pair_id(k) for k in range(12)} != ids[12]


def test_tartanair_gap_without_flow_files(tmp_path):
    write_tartanair_traj(tmp_path / "env" / "Easy" / "P000", size=(H, W))
    cam = tartanair.make_camera(16.0, 16.0, 15.5, 11.5, W, H)
    with pytest.raises(Exception, match="no flow file"):
        tartanair.TartanAirPairs(tmp_path, gaps=(2,), load=("flow",), camera=cam)
    with pytest.warns(UserWarning, match="skipped 4 pair"):
        d = tartanair.TartanAirPairs(tmp_path, gaps=(2,), load=("flow",), camera=cam, skip_missing_flow=True)
    assert len(d) == 0 and d.skipped_pairs == 4
    rendered = tartanair.TartanAirPairs(tmp_path, gaps=(2,), load=("flow",), camera=cam, flow_from_depth=True)
    s = rendered[0]  # fronto-parallel plane at 5 m, camera moves 0.5 m forward: expansion about the centre
    z0, z1 = 5.0, 5.0 - 2 * STEP
    u = torch.arange(W, dtype=torch.float64) - 15.5
    np.testing.assert_allclose(s.flow[0, 5].numpy(), (u * (z0 / z1 - 1)).numpy(), atol=1e-4)


def test_tartanair_test_folders(tmp_path):
    root = write_tartanair_test(tmp_path)
    assert tartanair_testset.list_sequences(root) == ["ME000", "MH001"]
    seq = tartanair_testset.open_sequence(root, "MH001")
    _assert_forward(seq)
    np.testing.assert_array_equal(seq.timestamps, np.arange(N))
    np.testing.assert_array_equal(seq.intrinsics, [320, 320, 320, 240])
    # alternative layout: ROOT/ME000/*.png + ROOT/ME000/pose_left.txt
    alt = tmp_path / "alt"
    (alt / "ME003").mkdir(parents=True)
    for p in (root / "mono" / "ME000").iterdir():
        (alt / "ME003" / p.name).write_bytes(p.read_bytes())
    (alt / "ME003" / "pose_left.txt").write_text((root / "mono_gt" / "ME000.txt").read_text())
    _assert_forward(tartanair_testset.open_sequence(alt, "ME003"))


@pytest.mark.parametrize("camera", ["image_0", "image_2"])
def test_kitti_tree(tmp_path, camera):
    root = write_kitti(tmp_path)
    seq = kitti.open_sequence(root, "3", camera=camera)
    assert seq.name == "03"
    np.testing.assert_allclose(seq.timestamps, 0.1 * np.arange(N))
    if camera == "image_0":
        np.testing.assert_allclose(seq.intrinsics, [700, 700, 16, 12])
        assert (seq.image(0)[..., 0] == seq.image(0)[..., 2]).all()
    else:
        np.testing.assert_allclose(seq.intrinsics, [700, 700, 16.5, 12.5])
        t2 = np.array(seq.meta["t_cam0_to_camera"])
        np.testing.assert_allclose(t2, [(700 * 0.06 - 16.5 * 0.003) / 700, (-12.5 * 0.003) / 700, 0.003])
        # pure translation: the camera-2 poses are the cam0 poses shifted by -t2 (in the camera frame)
        np.testing.assert_allclose(seq.poses[0][:3, 3], -t2, atol=1e-12)
        cam0 = kitti.open_sequence(root, "03", camera=camera, ground_truth_frame="cam0")
        np.testing.assert_allclose(cam0.poses[0], np.eye(4), atol=1e-12)
    _assert_forward(seq)


def test_kitti_test_sequence_without_poses(tmp_path):
    root = write_kitti(tmp_path, seq="11", with_poses=False, cameras=("image_0",))
    seq = kitti.open_sequence(root, "11")
    assert seq.poses is None and not seq.has_ground_truth and seq.pair_indices() == []
    assert len(seq.pair_indices(require_ground_truth=False)) == N - 1


def test_tum_tree_undistorts_fr1(tmp_path):
    root = write_tum(tmp_path)
    assert tum.list_sequences(root) == ["rgbd_dataset_freiburg1_xyz"]
    seq = tum.open_sequence(root, "rgbd_dataset_freiburg1_xyz")
    assert seq.undistorter is not None and seq.meta["distorted_source"]
    np.testing.assert_allclose(seq.intrinsics, [517.306408, 516.469215, 318.643040, 255.313989])
    np.testing.assert_allclose(seq.timestamps, 1305031102.175304 + np.arange(N) / 30.0, atol=1e-6)
    assert seq.pose_valid.all()
    _assert_forward(seq, atol=2e-5)  # frame times are written with 6 decimals
    assert seq.image(0).shape == (480, 640, 3)
    fr3 = tum.open_sequence(root, "rgbd_dataset_freiburg1_xyz", camera="fr3")
    assert fr3.undistorter is None


def test_euroc_tree_body_to_camera(tmp_path):
    root = write_euroc(tmp_path)
    assert euroc.list_sequences(root) == ["MH_01_easy"]
    seq = euroc.open_sequence(root, "MH_01_easy")
    np.testing.assert_allclose(seq.timestamps - seq.timestamps[0], 0.05 * np.arange(N), atol=1e-6)
    assert seq.timestamps[0] == pytest.approx(1403636579.763555584, abs=1e-6)
    np.testing.assert_allclose(seq.intrinsics, [45.8654, 45.7296, 15.7215, 12.8375])
    assert seq.undistorter is not None
    image = seq.image(1)
    assert image.shape == (H, W, 3) and (image[..., 0] == image[..., 1]).all()
    _assert_forward(seq)  # the body ground truth converted to the camera with T_BS
    # the camera poses (not the body's): T_w_c = T_w_b @ T_BS gives back the camera pose that was written
    from scipy.spatial.transform import Rotation

    np.testing.assert_allclose(seq.poses[0][:3, :3], Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_matrix(),
                               atol=1e-8)
    np.testing.assert_allclose(seq.poses[0][:3, 3], [1, 2, 3], atol=1e-8)


def test_eth3d_tree(tmp_path):
    root = write_eth3d(tmp_path)
    seq = eth3d.open_sequence(root, "sofa_1")
    np.testing.assert_allclose(seq.intrinsics, [30.5, 31.5, 15.25, 11.75])
    np.testing.assert_allclose(seq.timestamps, 3451.6123 + np.arange(N) / 27.0, atol=1e-6)
    _assert_forward(seq)


def test_image_folder(tmp_path):
    root = write_folder(tmp_path / "frames")
    for i in range(10, 12):  # natural order puts frame10, frame11 after frame5
        _write_png(root / f"frame{i}.png", _image(np.random.default_rng(i)))
    (root / "times.txt").write_text("".join(f"{10 + 0.5 * i}\n" for i in range(8)))
    seq = folder.open_sequence(root)
    assert [p.name for p in seq.source.paths][-3:] == ["frame5.png", "frame10.png", "frame11.png"]
    np.testing.assert_allclose(seq.timestamps, 10 + 0.5 * np.arange(8))
    np.testing.assert_allclose(seq.intrinsics, [30, 30, 15.5, 11.5])
    assert seq.poses is None
    (root / "times.txt").unlink()
    by_fps = folder.open_sequence(root, camera="31,32,15,11", fps=4)
    np.testing.assert_allclose(by_fps.timestamps, np.arange(8) / 4)
    np.testing.assert_allclose(by_fps.intrinsics, [31, 32, 15, 11])
    gt = tmp_path / "gt.txt"
    gt.write_text("".join(f"{i / 4} 0 0 {STEP * i} 0 0 0 1\n" for i in range(8)))
    with_gt = folder.open_sequence(root, fps=4, ground_truth=gt, ground_truth_format="tum")
    _assert_forward(with_gt, n=8)


def test_video_file(tmp_path):
    path = write_video(tmp_path / "clip.avi", n=7, fps=10.0)
    seq = video.open_sequence(path, camera="30,30,15.5,11.5")
    assert len(seq) == 7
    np.testing.assert_allclose(seq.timestamps, np.arange(7) / 10.0, atol=1e-6)
    frames = [seq.image(i) for i in (0, 1, 5, 2)]  # forward, skip ahead, then back (reopens)
    assert all(f.shape == (H, W, 3) and f.dtype == np.uint8 for f in frames)
    np.testing.assert_array_equal(frames[1], seq.image(1))
    import pickle

    clone = pickle.loads(pickle.dumps(seq.source))  # DataLoader workers get a fresh capture
    np.testing.assert_array_equal(clone.read(2), frames[3])


def test_pair_samples_collate(tmp_path):
    from cuvo.data.sample import collate_pairs
    from cuvo.data.sequence import SequencePairs

    seq = kitti.open_sequence(write_kitti(tmp_path), "03")
    ds = SequencePairs(seq, gaps=(1, 2))
    assert len(ds) == (N - 1) + (N - 2)
    batch = collate_pairs([ds[0], ds[len(ds) - 1]])
    assert batch.image0.shape == (2, 3, H, W) and batch.T_c0_c1.shape == (2, 4, 4)
    assert batch.meta[1]["indices"] == (N - 3, N - 1)
    assert batch.meta[0]["timestamps"] == pytest.approx((0.0, 0.1))
