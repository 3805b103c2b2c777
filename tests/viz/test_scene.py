"""The viewer's geometry without a viewer: poses, frusta, the online Sim(3) alignment, the framing camera."""

import numpy as np
import pytest
import torch

from cuvo.errors import UserError
from cuvo.geometry.quaternion import quaternion_wxyz_to_matrix
from cuvo.viz import scene


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_pose_to_node_round_trips():
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = _rotation([1, 2, 3], 0.7), [4.0, -5.0, 6.0]
    wxyz, position = scene.pose_wxyz_position(T)
    R = quaternion_wxyz_to_matrix(torch.from_numpy(wxyz)).numpy()
    np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)
    np.testing.assert_array_equal(position, T[:3, 3])
    with pytest.raises(UserError, match=r"\(4,4\)"):
        scene.pose_wxyz_position(np.eye(3))


def test_frustum_of_a_pinhole_camera():
    # KITTI 06's left camera: fy = 718.856, 370 rows -> vertical fov 2 atan(185 / 718.856) = 28.864 deg
    fov, aspect = scene.frustum_fov_aspect((718.856, 718.856, 607.19, 185.22), (370, 1226))
    assert np.rad2deg(fov) == pytest.approx(28.864, abs=1e-3)
    assert aspect == pytest.approx(1226 / 370)
    # non-square pixels: the aspect is of the angles, tan(hfov/2) / tan(vfov/2) = (W / fx) / (H / fy)
    _, aspect = scene.frustum_fov_aspect((400.0, 200.0, 0, 0), (100, 100))
    assert aspect == pytest.approx(0.5)
    with pytest.raises(UserError, match="positive"):
        scene.frustum_fov_aspect((0.0, 1.0, 0, 0), (10, 10))


def test_path_segments_join_consecutive_positions():
    p = np.arange(12.0).reshape(4, 3)
    segments = scene.path_segments(p)
    assert segments.shape == (3, 2, 3)
    np.testing.assert_array_equal(segments[:, 0], p[:-1])
    np.testing.assert_array_equal(segments[:, 1], p[1:])


def test_sim3_recovers_an_exact_similarity_and_skips_unknown_rows():
    rng = np.random.default_rng(3)
    est = rng.normal(size=(20, 3))
    R, t, s = _rotation([0, 1, 0.2], 1.1), np.array([3.0, -1.0, 7.0]), 2.5
    gt = s * est @ R.T + t
    gt[[2, 7]] = np.nan  # frames without ground truth
    R_hat, t_hat, s_hat = scene.sim3_to_ground_truth(est, gt)
    np.testing.assert_allclose(R_hat, R, atol=1e-10)
    np.testing.assert_allclose(t_hat, t, atol=1e-10)
    assert s_hat == pytest.approx(s, rel=1e-12)
    assert scene.sim3_to_ground_truth(est[:2], gt[:2]) is None  # too few
    assert scene.sim3_to_ground_truth(np.zeros((5, 3)), gt[:5]) is None  # every estimate on one point


def test_viewing_camera_sees_every_point():
    rng = np.random.default_rng(0)
    points = rng.uniform([-50, -2, 0], [50, 2, 300], size=(200, 3))
    position, look_at = scene.viewing_camera(points)
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    rays = points - position
    angles = np.rad2deg(np.arccos(np.clip(rays @ forward / np.linalg.norm(rays, axis=1), -1, 1)))
    assert angles.max() < 37.5  # inside the viewer's 75-degree view cone
    assert position[1] < look_at[1]  # from above: OpenCV's up is -y


def test_uncertainty_image_maps_log_u_between_percentiles():
    u = np.exp(np.linspace(-3.0, 3.0, 100 * 50)).reshape(50, 100)
    rgb, (lo, hi) = scene.uncertainty_image(u, width=100)
    assert rgb.shape == (50, 100, 3) and rgb.dtype == np.uint8
    assert np.log(lo) == pytest.approx(np.percentile(np.log(u), 2), abs=1e-9)
    assert np.log(hi) == pytest.approx(np.percentile(np.log(u), 98), abs=1e-9)
    # magma runs from near black to near white: the brightest pixel is where U is largest
    brightness = rgb.astype(int).sum(axis=2)
    assert brightness[0, 0] < 30 and brightness[-1, -1] > 600


def test_frames_are_shrunk_for_the_browser_and_maps_shown_at_its_width():
    gray = np.full((370, 1226), 128, dtype=np.uint8)
    rgb = scene.to_rgb_uint8(gray, max_width=480)
    assert rgb.shape == (145, 480, 3) and (rgb == 128).all()
    flow = np.zeros((2, 112, 160))
    flow[0, :, 80:] = 1.0  # right half moves right: red in the Middlebury code, left half still: white
    shown = scene.flow_image(flow, width=480)
    assert shown.shape == (336, 480, 3)
    assert (shown[:, :240] == 255).all() and (shown[:, 240:, 0] == 255).all() and (shown[:, 240:, 2] == 0).all()
