"""Frame conventions at the edges: TartanAir's NED (x forward, y right, z down) vs OpenCV (x right, y down,
z forward).

`R_NED_CV` maps OpenCV coordinates to NED coordinates (x_ned = z_cv, y_ned = x_cv, z_ned = y_cv).
"""

from __future__ import annotations

import torch

# p_ned = R_NED_CV @ p_cv
R_NED_CV = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=torch.float64)
R_CV_NED = R_NED_CV.T.contiguous()


def _conjugate(T: torch.Tensor, R_left: torch.Tensor) -> torch.Tensor:
    R_left = R_left.to(dtype=T.dtype, device=T.device)
    M = torch.eye(4, dtype=T.dtype, device=T.device)
    M[:3, :3] = R_left
    return M @ T @ M.T


def ned_to_cv_transform(T_ned: torch.Tensor) -> torch.Tensor:
    """(...,4,4) transform whose both frames are NED-axed -> the same transform with OpenCV axes.

    Used for TartanAir poses (world and camera both NED, as TartanVO's `ned2cam`) and for NED motions:
    `T_cv = C @ T_ned @ C^T` with C = R_CV_NED.
    """
    return _conjugate(T_ned, R_CV_NED)


def cv_to_ned_transform(T_cv: torch.Tensor) -> torch.Tensor:
    """(...,4,4) transform with OpenCV-axed frames -> NED-axed frames (inverse of `ned_to_cv_transform`)."""
    return _conjugate(T_cv, R_NED_CV)


def ned_to_cv_vectors(v_ned: torch.Tensor) -> torch.Tensor:
    """(...,3) vectors (translations or rotation vectors) in NED axes -> OpenCV axes."""
    return v_ned @ R_CV_NED.to(dtype=v_ned.dtype, device=v_ned.device).T


def cv_to_ned_vectors(v_cv: torch.Tensor) -> torch.Tensor:
    """(...,3) vectors in OpenCV axes -> NED axes."""
    return v_cv @ R_NED_CV.to(dtype=v_cv.dtype, device=v_cv.device).T
