"""Optical-flow geometry: rigid flow from depth and motion, and warping with a flow field.

Flow is (B,2,H,W): channel 0 = u (along the width), 1 = v (along the height), `flow = x1 - x0` in pixels.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from cuvo.geometry.camera import backproject, pixel_grid, project
from cuvo.geometry.se3 import se3_inverse, transform_points


def rigid_flow(
    depth0: torch.Tensor, T_c0_c1: torch.Tensor, intrinsics: torch.Tensor, intrinsics1: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Flow induced by camera motion on a static scene.

    Args:
        depth0: (B,H,W) z-depth of frame 0 (metres).
        T_c0_c1: (B,4,4) pose of camera 1 in camera 0 (OpenCV frame).
        intrinsics: (B,4) `fx, fy, cx, cy` of frame 0 (and frame 1 unless `intrinsics1` is given).
    Returns:
        flow (B,2,H,W) with x1 - x0, and `in_front` (B,H,W) bool: the point is in front of camera 1 and
        depth0 is positive and finite. (Out-of-view pixels are not masked here: see `in_view`.)
    """
    if T_c0_c1.shape != (depth0.shape[0], 4, 4):
        raise ValueError(f"T_c0_c1 must be (B,4,4) for depth (B,H,W) {tuple(depth0.shape)}, got {tuple(T_c0_c1.shape)}")
    B, H, W = depth0.shape
    points0 = backproject(depth0, intrinsics).reshape(B, H * W, 3)
    T_c1_c0 = se3_inverse(T_c0_c1).to(depth0.dtype)
    points1 = transform_points(T_c1_c0, points0)
    uv1, z1 = project(points1, intrinsics if intrinsics1 is None else intrinsics1)
    grid = pixel_grid(H, W, depth0.dtype, depth0.device).reshape(2, H * W).T
    flow = (uv1 - grid).permute(0, 2, 1).reshape(B, 2, H, W)
    in_front = (z1.reshape(B, H, W) > 1e-6) & (depth0 > 0) & torch.isfinite(depth0)
    return flow, in_front


def in_view(flow: torch.Tensor, height: int | None = None, width: int | None = None) -> torch.Tensor:
    """(B,2,H,W) flow -> (B,H,W) bool: the target pixel x0 + flow lies inside the image (pixel centres)."""
    B, _, H, W = flow.shape
    H1, W1 = height or H, width or W
    grid = pixel_grid(H, W, flow.dtype, flow.device)
    target = grid.unsqueeze(0) + flow
    return (target[:, 0] >= 0) & (target[:, 0] <= W1 - 1) & (target[:, 1] >= 0) & (target[:, 1] <= H1 - 1)


def warp_backward(image1: torch.Tensor, flow: torch.Tensor, mode: str = "bilinear") -> torch.Tensor:
    """Sample (B,C,H,W) `image1` at x + flow(x): an estimate of image 0 where the flow is right.

    Pixels whose target falls outside image 1 are filled with zeros.
    """
    if image1.ndim != 4 or flow.shape[1] != 2 or flow.shape[0] != image1.shape[0]:
        raise ValueError(f"need image (B,C,H,W) and flow (B,2,H,W), got {tuple(image1.shape)}, {tuple(flow.shape)}")
    B, _, H, W = flow.shape
    grid = pixel_grid(H, W, flow.dtype, flow.device).unsqueeze(0) + flow
    Hs, Ws = image1.shape[-2:]
    norm = torch.stack([2 * grid[:, 0] / max(Ws - 1, 1) - 1, 2 * grid[:, 1] / max(Hs - 1, 1) - 1], dim=-1)
    return F.grid_sample(image1.to(flow.dtype), norm, mode=mode, padding_mode="zeros", align_corners=True)
