"""The viewer's geometry and pictures, without any viewer: poses as (wxyz, position), the path as line
segments, the frustum's field of view, a camera that frames a set of points, the online Sim(3) alignment to
the ground truth, and the colour images of a frame, its flow and its uncertainty.
"""

from __future__ import annotations

import numpy as np

from cuvo.errors import UserError

ESTIMATE_RGB = (230, 60, 20)
"""Colour of the estimated path and frusta (a saturated red-orange that the grey grid never takes)."""
GROUND_TRUTH_RGB = (20, 110, 230)
"""Colour of the ground-truth path (blue)."""
CURRENT_RGB = (250, 190, 0)
"""Colour of the current camera's frustum."""


def pose_wxyz_position(T_w_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(4,4) camera-to-world -> (wxyz (4,), position (3,)) as a viewer's scene node takes them."""
    import torch

    from cuvo.geometry.quaternion import matrix_to_quaternion_wxyz

    T = np.asarray(T_w_c, dtype=np.float64)
    if T.shape != (4, 4):
        raise UserError(f"a pose must be (4,4), got shape {T.shape}")
    wxyz = matrix_to_quaternion_wxyz(torch.from_numpy(T[:3, :3].copy())).numpy()
    return wxyz, T[:3, 3].copy()


def path_segments(positions: np.ndarray) -> np.ndarray:
    """(N,3) positions -> (N-1,2,3) segments joining consecutive positions (N >= 2)."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise UserError(f"a path needs (N>=2,3) positions, got shape {p.shape}")
    return np.stack([p[:-1], p[1:]], axis=1)


def frustum_fov_aspect(intrinsics, view: tuple[int, int]) -> tuple[float, float]:
    """Vertical field of view (radians) and aspect (width / height) of a pinhole camera `fx, fy, cx, cy` seen
    through a (H, W) window centred on the principal point."""
    fx, fy, _, _ = (float(v) for v in np.asarray(intrinsics, dtype=np.float64).reshape(-1)[:4])
    h, w = int(view[0]), int(view[1])
    if fx <= 0 or fy <= 0 or h < 1 or w < 1:
        raise UserError(f"frustum: need positive focal lengths and window, got f=({fx}, {fy}), window {h}x{w}")
    return 2.0 * float(np.arctan(h / (2.0 * fy))), (w / fx) / (h / fy)


def viewing_camera(points: np.ndarray, up: np.ndarray = np.array([0.0, -1.0, 0.0])) -> tuple[np.ndarray, np.ndarray]:
    """A viewpoint that frames (N,3) `points`: (camera position (3,), look-at point (3,)).

    It looks at the centre of the points' bounding box from above (along `up`, OpenCV's world "up" is -y) and
    a little behind, from 1.6x the box's largest extent away (a 50-degree view cone holds the box)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        return np.array([0.0, -3.0, -3.0]), np.zeros(3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = 0.5 * (lo + hi)
    extent = max(float((hi - lo).max()), 1.0)
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    behind = np.array([0.0, 0.0, -1.0]) - up * (np.array([0.0, 0.0, -1.0]) @ up)
    direction = 0.75 * up + 0.65 * behind / max(np.linalg.norm(behind), 1e-12)
    return centre + 1.6 * extent * direction / np.linalg.norm(direction), centre


def sim3_to_ground_truth(est_positions: np.ndarray, gt_positions: np.ndarray,
                         min_pairs: int = 3) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(R (3,3), t (3,), s) with `gt ≈ s R est + t` (Umeyama) over the rows where both are finite; None with
    fewer than `min_pairs` such rows or a degenerate set (all estimated positions on one point or a line)."""
    from cuvo.trajectory.align import AlignmentError, umeyama

    est = np.asarray(est_positions, dtype=np.float64).reshape(-1, 3)
    gt = np.asarray(gt_positions, dtype=np.float64).reshape(-1, 3)
    if est.shape != gt.shape:
        raise UserError(f"alignment: {len(est)} estimated but {len(gt)} ground-truth positions")
    keep = np.isfinite(est).all(axis=1) & np.isfinite(gt).all(axis=1)
    est, gt = est[keep], gt[keep]
    if len(est) < min_pairs:
        return None
    spread = np.linalg.svd(est - est.mean(axis=0), compute_uv=False)
    if spread[0] <= 1e-9:
        return None
    try:
        R, t, s = umeyama(est, gt, with_scale=True)
    except AlignmentError:
        return None
    return R, t, s


def to_rgb_uint8(image, max_width: int = 480) -> np.ndarray:
    """A frame ((H,W) gray, (H,W,3) RGB uint8/float in [0,255] or a (3,H,W) tensor) -> (h,w,3) uint8 RGB, shrunk
    to at most `max_width` pixels wide (what is sent to the browser)."""
    from cuvo.vo.frames import image_to_rgb_array

    rgb = np.clip(image_to_rgb_array(image), 0, 255).astype(np.uint8)
    return shrink(rgb, max_width)


def shrink(rgb: np.ndarray, max_width: int) -> np.ndarray:
    """(H,W,3) uint8 -> the same image at most `max_width` wide (area resampling), aspect kept."""
    import cv2

    h, w = rgb.shape[:2]
    if w <= max_width:
        return rgb
    return cv2.resize(rgb, (max_width, max(1, round(h * max_width / w))), interpolation=cv2.INTER_AREA)


def fit_width(rgb: np.ndarray, width: int) -> np.ndarray:
    """(H,W,3) uint8 -> exactly `width` wide, aspect kept: shrunk by area, enlarged by whole-pixel repeats (a
    network-size map stays legible next to the frame)."""
    import cv2

    h, w = rgb.shape[:2]
    if w >= width:
        return shrink(rgb, width)
    return cv2.resize(rgb, (width, max(1, round(h * width / w))), interpolation=cv2.INTER_NEAREST)


def flow_image(flow: np.ndarray, width: int = 480) -> np.ndarray:
    """(2,H,W) flow (pixels) -> (h,width,3) uint8 in the Middlebury colour code (`cuvo.flow_viz`)."""
    from cuvo.flow_viz import flow_to_rgb

    return fit_width(flow_to_rgb(flow), width)


def uncertainty_image(uncertainty: np.ndarray, width: int = 480) -> tuple[np.ndarray, tuple[float, float]]:
    """(H,W) per-pixel uncertainty -> ((h,width,3) uint8 magma image of log U between its 2nd and 98th
    percentiles, (low, high) those percentiles of U); see `cuvo.report.maps.log_map_rgb`."""
    from cuvo.report.maps import log_map_rgb

    rgb, limits = log_map_rgb(uncertainty)
    return fit_width(rgb, width), limits
