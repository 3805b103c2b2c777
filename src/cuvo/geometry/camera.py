"""Pinhole cameras with intrinsics `(fx, fy, cx, cy)` (B,4); pixel centres at integer coordinates (OpenCV).

Pixel (u, v) with u along the width and v along the height; a point X = (x, y, z) in the OpenCV camera frame
projects to u = fx x / z + cx, v = fy y / z + cy.
"""

from __future__ import annotations

import torch


def check_intrinsics(intrinsics: torch.Tensor) -> None:
    """Raise ValueError unless `intrinsics` is (B,4) with positive focal lengths."""
    if intrinsics.ndim != 2 or intrinsics.shape[-1] != 4:
        raise ValueError(f"intrinsics must be (B,4) fx, fy, cx, cy; got shape {tuple(intrinsics.shape)}")
    if not bool((intrinsics[:, :2] > 0).all()):
        raise ValueError(f"focal lengths must be positive, got {intrinsics[:, :2].tolist()}")


def intrinsics_to_matrix(intrinsics: torch.Tensor) -> torch.Tensor:
    """(B,4) `fx, fy, cx, cy` -> (B,3,3) camera matrix K."""
    check_intrinsics(intrinsics)
    fx, fy, cx, cy = intrinsics.unbind(-1)
    K = torch.zeros(intrinsics.shape[0], 3, 3, dtype=intrinsics.dtype, device=intrinsics.device)
    K[:, 0, 0], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2], K[:, 2, 2] = fx, fy, cx, cy, 1
    return K


def matrix_to_intrinsics(K: torch.Tensor) -> torch.Tensor:
    """(B,3,3) camera matrix -> (B,4) `fx, fy, cx, cy` (skew is dropped)."""
    return torch.stack([K[:, 0, 0], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2]], dim=-1)


def resize_intrinsics(intrinsics: torch.Tensor, sx: float, sy: float) -> torch.Tensor:
    """(..., 4) `fx, fy, cx, cy` of an image resized by (sx, sy) along (x, y): `f' = f·s`, `c' = (c + 0.5)·s − 0.5`
    (pixel centres at integer coordinates, the rule of bilinear `align_corners=False` / OpenCV resizing).
    Returns a new tensor of the input's dtype."""
    if intrinsics.shape[-1:] != (4,):
        raise ValueError(f"intrinsics must be (..., 4) fx, fy, cx, cy; got shape {tuple(intrinsics.shape)}")
    k = intrinsics.clone()
    k[..., 0] = intrinsics[..., 0] * sx
    k[..., 1] = intrinsics[..., 1] * sy
    k[..., 2] = (intrinsics[..., 2] + 0.5) * sx - 0.5
    k[..., 3] = (intrinsics[..., 3] + 0.5) * sy - 0.5
    return k


def pixel_grid(height: int, width: int, dtype=torch.float32, device=None) -> torch.Tensor:
    """(2,H,W) pixel coordinates: channel 0 = u (column), channel 1 = v (row)."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=dtype, device=device), torch.arange(width, dtype=dtype, device=device), indexing="ij"
    )
    return torch.stack([u, v])


def backproject(depth: torch.Tensor, intrinsics: torch.Tensor) -> torch.Tensor:
    """(B,H,W) z-depth and (B,4) intrinsics -> (B,H,W,3) points in the camera frame."""
    if depth.ndim != 3:
        raise ValueError(f"depth must be (B,H,W), got shape {tuple(depth.shape)}")
    check_intrinsics(intrinsics)
    B, H, W = depth.shape
    u, v = pixel_grid(H, W, depth.dtype, depth.device)
    fx, fy, cx, cy = (intrinsics[:, i].to(depth.dtype).view(B, 1, 1) for i in range(4))
    x = (u - cx) / fx * depth
    y = (v - cy) / fy * depth
    return torch.stack([x, y, depth], dim=-1)


def project(points: torch.Tensor, intrinsics: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B,...,3) camera-frame points -> ((B,...,2) pixels (u, v), (B,...) depth z)."""
    check_intrinsics(intrinsics)
    B = points.shape[0]
    shape = (B,) + (1,) * (points.ndim - 2)
    fx, fy, cx, cy = (intrinsics[:, i].to(points.dtype).view(shape) for i in range(4))
    z = points[..., 2]
    safe_z = torch.where(z.abs() < 1e-12, torch.full_like(z, 1e-12), z)
    uv = torch.stack([fx * points[..., 0] / safe_z + cx, fy * points[..., 1] / safe_z + cy], dim=-1)
    return uv, z
