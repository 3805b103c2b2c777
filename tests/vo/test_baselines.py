"""Baselines: constant velocity, and the classical ORB + essential-matrix VO (conventions and real frames)."""

import numpy as np
import pytest

from cuvo.errors import UserError
from cuvo.vo.baselines import ClassicalVO, constant_velocity_trajectory, to_gray_uint8
from cuvo.vo.scale import GroundTruthScale

K = (500.0, 500.0, 320.0, 240.0)


def _motion(rotvec, t):
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def test_constant_velocity_goes_straight_ahead():
    traj = constant_velocity_trajectory(np.arange(5) * 0.1)
    np.testing.assert_allclose(traj.positions, [[0, 0, z] for z in range(5)])
    lengths = np.array([0.5, 1.0, 2.0, 0.0])
    scaled = constant_velocity_trajectory(np.arange(5), scale=GroundTruthScale(lengths))
    np.testing.assert_allclose(scaled.positions[:, 2], np.concatenate([[0], np.cumsum(lengths)]))


def test_motions_compose_on_the_right():
    from cuvo.trajectory.trajectory import Trajectory

    m = _motion([0, 0.2, 0], [0, 0, 1])
    poses = Trajectory.from_motions(np.stack([m, m])).T_w_c
    np.testing.assert_allclose(poses[2], m @ m)


def test_classical_vo_recovers_a_known_motion_from_exact_matches():
    rng = np.random.default_rng(0)
    T_c0_c1 = _motion([0.02, -0.05, 0.01], [0.2, -0.05, 1.0])
    points0 = np.column_stack([rng.uniform(-4, 4, 300), rng.uniform(-3, 3, 300), rng.uniform(4, 15, 300)])
    T_c1_c0 = np.linalg.inv(T_c0_c1)
    points1 = points0 @ T_c1_c0[:3, :3].T + T_c1_c0[:3, 3]
    fx, fy, cx, cy = K

    def project(p):
        return np.column_stack([fx * p[:, 0] / p[:, 2] + cx, fy * p[:, 1] / p[:, 2] + cy])

    result = ClassicalVO(K).estimate_from_points(project(points0), project(points1))
    assert result.ok and result.inliers > 250
    np.testing.assert_allclose(result.T_c0_c1[:3, :3], T_c0_c1[:3, :3], atol=1e-4)
    direction = T_c0_c1[:3, 3] / np.linalg.norm(T_c0_c1[:3, 3])
    np.testing.assert_allclose(result.T_c0_c1[:3, 3], direction, atol=1e-3)


def test_classical_vo_falls_back_to_constant_velocity_on_failure():
    vo = ClassicalVO(K)
    blank = np.zeros((120, 160), np.uint8)
    for k in range(3):
        vo.step(blank, k)
    assert vo.failures == 2 and not vo.pairs[0].ok
    with pytest.raises(UserError):
        ClassicalVO((0, 1, 0, 0))


def test_classical_vo_treats_points_without_parallax_as_a_failed_pair():
    """A camera standing still gives matches with no parallax, on which OpenCV's five-point solver asserts; that
    is a failed pair (the last motion kept), not a crash."""
    points = np.random.default_rng(0).uniform(0, 150, (50, 2))
    vo = ClassicalVO(K)
    result = vo.estimate_from_points(points, points.copy())
    assert not result.ok and result.reason.startswith("degenerate points")
    np.testing.assert_array_equal(result.T_c0_c1, vo._last_motion)


def test_to_gray_accepts_the_runner_image_types():
    import torch

    rgb = np.random.default_rng(1).integers(0, 255, (8, 9, 3), dtype=np.uint8)
    gray = to_gray_uint8(rgb)
    assert gray.shape == (8, 9) and gray.dtype == np.uint8
    np.testing.assert_array_equal(to_gray_uint8(torch.from_numpy(rgb).permute(2, 0, 1).float()), gray)
    with pytest.raises(UserError):
        to_gray_uint8(np.zeros((4, 4, 5)))


def test_classical_vo_on_real_kitti_frames(shared_dir):
    """KITTI 06 frames 0..8 (stride 2): rotation and translation direction close to the ground truth."""
    from cuvo.data.images import decode_image
    from cuvo.trajectory.io import read_kitti

    clip = shared_dir / "data" / "kitti_odom_06_clip"
    gt = read_kitti(clip / "poses.txt").T_w_c
    calib = np.loadtxt(clip / "calib.txt")[0].reshape(3, 4)
    vo = ClassicalVO((calib[0, 0], calib[1, 1], calib[0, 2], calib[1, 2]))
    frames = [0, 2, 4, 6, 8]
    traj = vo.run([(float(i), decode_image(clip / "image_0" / f"{i:06d}.png")) for i in frames])
    assert vo.failures == 0 and len(traj) == len(frames)
    for k in range(len(frames) - 1):
        est = np.linalg.inv(traj.T_w_c[k]) @ traj.T_w_c[k + 1]
        true = np.linalg.inv(gt[frames[k]]) @ gt[frames[k + 1]]
        cos = est[:3, 3] @ true[:3, 3] / np.linalg.norm(true[:3, 3])
        assert np.degrees(np.arccos(min(1.0, cos))) < 4.0
        R_err = est[:3, :3].T @ true[:3, :3]
        assert np.degrees(np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1))) < 1.0
