"""Trajectory readers/writers: round trips, conventions, the real data files, and every bad-input case."""

import numpy as np
import pytest
import torch

from cuvo.errors import DataFormatError, UserError
from cuvo.geometry import so3_exp
from cuvo.trajectory import Trajectory, io


def random_traj(n=20, seed=0, t0=1305031102.0, dt=0.033):
    rng = np.random.default_rng(seed)
    R = so3_exp(torch.from_numpy(rng.normal(scale=1.0, size=(n, 3)))).numpy()
    p = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    return Trajectory.from_positions_rotations(t0 + dt * np.arange(n), p, R)


# ---------------------------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("fmt", ["tum", "eth3d", "kitti", "tartanair", "euroc"])
def test_round_trip(tmp_path, fmt):
    traj = random_traj()
    path = tmp_path / ("t.csv" if fmt == "euroc" else "t.txt")
    io.write_trajectory(path, traj, fmt)
    back = io.read_trajectory(path, fmt)
    np.testing.assert_allclose(back.T_w_c, traj.T_w_c, atol=1e-12)
    if fmt in ("tum", "eth3d"):
        np.testing.assert_array_equal(back.timestamps, traj.timestamps)
    elif fmt == "euroc":
        np.testing.assert_allclose(back.timestamps, traj.timestamps, atol=1e-6)
    else:
        np.testing.assert_array_equal(back.timestamps, np.arange(traj.num_poses))


def test_kitti_times_file_round_trip(tmp_path):
    traj = random_traj()
    io.write_kitti(tmp_path / "p.txt", traj, times_path=tmp_path / "times.txt")
    back = io.read_kitti(tmp_path / "p.txt", times_path=tmp_path / "times.txt")
    np.testing.assert_array_equal(back.timestamps, traj.timestamps)
    rows = np.loadtxt(tmp_path / "p.txt")
    assert rows.shape == (20, 12)
    np.testing.assert_allclose(rows.reshape(-1, 3, 4), traj.T_w_c[:, :3, :], atol=0)


def test_tum_columns_and_quaternion_order(tmp_path):
    # 90 degrees about z: q = (0, 0, sin45, cos45) in TUM's qx qy qz qw order
    s = np.sqrt(0.5)
    (tmp_path / "a.txt").write_text(f"# comment\n\n1.5 1 2 3 0 0 {s} {s}\n2.5,4,5,6,0,0,0,1\n")
    traj = io.read_tum(tmp_path / "a.txt")
    np.testing.assert_array_equal(traj.timestamps, [1.5, 2.5])
    np.testing.assert_allclose(traj.T_w_c[0, :3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_array_equal(traj.positions, [[1, 2, 3], [4, 5, 6]])


def test_tartanair_is_ned_and_matches_tartanvo_ned2cam(shared_dir):
    """Reading TartanAir rows gives exactly TartanVO's `ned2cam` poses (stored in the reference file)."""
    from cuvo.geometry import quaternion_xyzw_to_matrix

    ref = torch.load(shared_dir / "reference" / "tartanvo_eval_ref.pt", weights_only=True)
    traj = io.tartanair_array_to_trajectory(ref["gt_poses"].numpy())
    ned2cam = ref["ned2cam_gt_poses"].numpy()
    np.testing.assert_allclose(traj.positions, ned2cam[:, :3], atol=1e-12)
    R_tv = quaternion_xyzw_to_matrix(torch.from_numpy(ned2cam[:, 3:].copy())).numpy()
    np.testing.assert_allclose(traj.rotations, R_tv, atol=1e-12)
    back = io.trajectory_to_tartanair_array(traj)
    q_ref = ref["gt_poses"].numpy()
    np.testing.assert_allclose(back[:, :3], q_ref[:, :3], atol=1e-12)
    sign = np.sign((back[:, 3:] * q_ref[:, 3:]).sum(axis=1, keepdims=True))  # q and -q are the same rotation
    np.testing.assert_allclose(back[:, 3:] * sign, q_ref[:, 3:], atol=1e-12)


def test_tartanair_forward_motion_is_cv_z(tmp_path):
    # NED x forward == OpenCV z forward
    (tmp_path / "p.txt").write_text("0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n")
    traj = io.read_tartanair(tmp_path / "p.txt")
    np.testing.assert_allclose(traj.positions[1], [0, 0, 1], atol=1e-15)
    io.write_tartanair(tmp_path / "q.txt", traj)
    np.testing.assert_allclose(np.loadtxt(tmp_path / "q.txt")[1], [1, 0, 0, 0, 0, 0, 1], atol=1e-15)


def test_real_files_read(shared_data):
    assert io.read_kitti(shared_data / "kitti_odom_gt_poses" / "00.txt").num_poses == 4541
    kt = io.read_kitti(shared_data / "kitti_odom_gt_poses" / "00.txt", shared_data / "kitti_odom_gt_poses" / "00_times.txt")
    assert kt.timestamps[1] == pytest.approx(0.1037359)
    tum = io.read_tum(shared_data / "evo_testdata" / "freiburg1_xyz-rgbdslam.txt")
    assert tum.num_poses == 788
    info = io.read_kitti_info(shared_data / "kitti_odom_eval_examples" / "example_0" / "10.txt")
    assert info.timestamps_from == "index_column"
    assert info.trajectory.timestamps[0] == 4 and info.trajectory.timestamps[-1] == 1200
    est = io.read_tartanair(shared_data / "tartanvo_results" / "euroc_v102_tartanvo_1914.txt")
    assert est.num_poses == 1677
    assert io.read_eth3d(shared_data / "evo_testdata" / "freiburg1_desk-groundtruth.txt").num_poses > 2000


def test_euroc_groundtruth_ns_and_T_BS(tmp_path):
    header = ("#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], "
              "q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v1, v2, v3\n")
    rows = [
        "1403715273262142976,1.0,2.0,3.0,1.0,0.0,0.0,0.0,0,0,0",
        "1403715273267142912,1.5,2.0,3.0,0.0,0.0,0.0,1.0,0,0,0",  # qz = 1: 180 deg about z
    ]
    path = tmp_path / "data.csv"
    path.write_text(header + "\n".join(rows) + "\n")
    traj = io.read_euroc_groundtruth(path)
    assert traj.timestamps[0] == pytest.approx(1403715273.262142976, abs=1e-6)
    # float64 seconds near 1.4e9 resolve ~0.24 us
    assert traj.timestamps[1] - traj.timestamps[0] == pytest.approx(0.004999936, abs=5e-7)
    np.testing.assert_allclose(traj.T_w_c[1, :3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    T_BS = np.eye(4)
    T_BS[:3, 3] = [0.1, 0.0, 0.0]
    cam = io.read_euroc_groundtruth(path, T_B_S=T_BS)
    np.testing.assert_allclose(cam.positions[0], [1.1, 2.0, 3.0])
    np.testing.assert_allclose(cam.positions[1], [1.4, 2.0, 3.0])  # rotated body: offset flips
    yaml_path = tmp_path / "sensor.yaml"
    yaml_path.write_text("T_BS:\n  cols: 4\n  rows: 4\n  data: [1,0,0,0.1, 0,1,0,0, 0,0,1,0, 0,0,0,1]\n")
    np.testing.assert_allclose(io.read_euroc_groundtruth(path, T_B_S=yaml_path).T_w_c, cam.T_w_c)
    with pytest.raises(UserError, match="4x4"):
        io.read_euroc_groundtruth(path, T_B_S=np.eye(3))


def test_dispatch_and_guess(tmp_path, shared_data):
    with pytest.raises(UserError, match="unknown trajectory format"):
        io.read_trajectory(tmp_path / "x.txt", "bag")
    assert io.guess_format(shared_data / "kitti_odom_gt_poses" / "09.txt") == "kitti"
    assert io.guess_format(shared_data / "evo_testdata" / "freiburg1_xyz-groundtruth.txt") == "tum"
    assert io.guess_format(shared_data / "tartanvo_results" / "tartanair_example_pose_gt.txt") == "tartanair"
    assert io.timestamps_are_frame_indices(shared_data / "kitti_odom_gt_poses" / "09.txt", "kitti")
    assert not io.timestamps_are_frame_indices(shared_data / "kitti_odom_eval_examples" / "example_0" / "09.txt", "kitti")
    assert not io.timestamps_are_frame_indices(shared_data / "evo_testdata" / "freiburg1_xyz-groundtruth.txt", "tum")


def test_write_error_is_user_error(tmp_path):
    with pytest.raises(UserError, match="cannot write"):
        io.write_tum(tmp_path / "missing_dir" / "x.txt", random_traj())


# ---------------------------------------------------------------------------------------------- bad input
GOOD_TUM = "1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n"
GOOD_KITTI = "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n"

BAD_CASES = [
    # (format, content, expected message fragment, expected line)
    ("tum", "1.0 0 0 0 0 0 0 1\n2.0 1 0 zero 0 0 0 1\n", "not a number: 'zero'", 2),
    ("tum", "# header\n1.0 0 0 0 0 0 1\n", "expected 8 values", 2),
    ("tum", GOOD_TUM + "3.0 1 0 0 0 0 0 1 5\n", "expected 8 values", 3),
    ("tum", "1.0 0 0 nan 0 0 0 1\n", "non-finite value 'nan'", 1),
    ("tum", "1.0 0 0 0 0 0 0 1\n2.0 inf 0 0 0 0 0 1\n", "non-finite value 'inf'", 2),
    ("tum", "2.0 0 0 0 0 0 0 1\n1.0 1 0 0 0 0 0 1\n", "must never decrease: 1.0 follows 2.0 (line 1)", 2),
    ("tum", "1.0 0 0 0 0 0 0 1\n1.0 1 0 0 0 0 0 1\n0.5 1 0 0 0 0 0 1\n", "never decrease", 3),
    ("tum", "1.0 0 0 0 0 0 0 0\n", "not unit length", 1),
    ("tum", "1.0 0 0 0 0 0 0 2\n", "not unit length", 1),
    ("tum", "", "empty file", None),
    ("tum", "# only a comment\n\n", "empty file", None),
    ("eth3d", "1.0 0 0 0 0 0 1\n", "expected 8 values", 1),
    ("kitti", GOOD_KITTI + "1 0 0 0 0 1 0 0 0 0 1\n", "expected 12 or 13 values", 3),
    ("kitti", "1 0 0 0 0 1 0 0 0 0 1 0\n0 1 0 0 0 1 0 0 0 0 1 0 0\n", "like the lines before", 2),
    ("kitti", "2 0 0 0 0 2 0 0 0 0 2 0\n", "not a rotation matrix", 1),
    ("kitti", "1 0 0 nan 0 1 0 0 0 0 1 0\n", "non-finite", 1),
    ("kitti", "0.5 1 0 0 0 0 1 0 0 0 0 1 0\n", "frame index", 1),
    ("kitti", "3 1 0 0 0 0 1 0 0 0 0 1 0\n2 1 0 0 0 0 1 0 0 0 0 1 0\n", "frame indices must be strictly", 2),
    ("tartanair", "0 0 0 0 0 0 1\n0 0 0 0 0 1\n", "expected 7 values", 2),
    ("tartanair", "0 0 0 0 0 0 -inf\n", "non-finite", 1),
    ("euroc", "#t,x,y,z,qw,qx,qy,qz\n1000,0,0,0,1,0,0\n", "at least 8 values", 2),
    ("euroc", "2000,0,0,0,1,0,0,0\n1000,0,0,0,1,0,0,0\n", "never decrease", 2),
]


@pytest.mark.parametrize("fmt, content, fragment, line", BAD_CASES)
def test_bad_input(tmp_path, fmt, content, fragment, line):
    path = tmp_path / "bad.txt"
    path.write_text(content)
    with pytest.raises(DataFormatError) as info:
        io.read_trajectory(path, fmt)
    message = str(info.value)
    assert fragment in message
    assert str(path) in message
    assert "\n" not in message
    assert info.value.line == line
    if line is not None:
        assert f"{path}:{line}:" in message


def test_missing_directory_and_binary_files(tmp_path):
    with pytest.raises(DataFormatError, match="file not found"):
        io.read_tum(tmp_path / "nope.txt")
    with pytest.raises(DataFormatError, match="directory"):
        io.read_tum(tmp_path)
    (tmp_path / "bin.txt").write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(DataFormatError, match="not a text file"):
        io.read_tum(tmp_path / "bin.txt")


def test_kitti_times_file_errors(tmp_path):
    (tmp_path / "p.txt").write_text(GOOD_KITTI)
    (tmp_path / "t.txt").write_text("0.0\n0.1\n0.2\n")
    with pytest.raises(DataFormatError, match="has 3 timestamps but .* has 2 poses"):
        io.read_kitti(tmp_path / "p.txt", tmp_path / "t.txt")
    (tmp_path / "t.txt").write_text("0.2\n0.1\n")
    with pytest.raises(DataFormatError, match="never decrease"):
        io.read_kitti(tmp_path / "p.txt", tmp_path / "t.txt")
    (tmp_path / "t.txt").write_text("0.1 0.2\n0.3 0.4\n")
    with pytest.raises(DataFormatError, match="expected 1 values"):
        io.read_kitti(tmp_path / "p.txt", tmp_path / "t.txt")
