"""SO(3): rotation vectors (axis * angle, radians) <-> rotation matrices, batched, float32/float64.

Both maps are stable near angle 0 (Taylor series) and near pi (the log goes through Shepperd's quaternion
extraction instead of arccos of the trace).
"""

from __future__ import annotations

import torch

from cuvo.geometry.quaternion import matrix_to_quaternion_wxyz


def hat(v: torch.Tensor) -> torch.Tensor:
    """(...,3) vector -> (...,3,3) skew-symmetric matrix [v]_x with [v]_x w = v x w."""
    if v.shape[-1] != 3:
        raise ValueError(f"expected (...,3), got shape {tuple(v.shape)}")
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(v.shape[:-1] + (3, 3))


def vee(M: torch.Tensor) -> torch.Tensor:
    """(...,3,3) skew-symmetric matrix -> (...,3) vector (inverse of `hat`)."""
    return torch.stack([M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]], dim=-1)


def _small_angle_eps(dtype: torch.dtype) -> float:
    return 1e-4 if dtype == torch.float64 else 2e-2


def so3_exp(rotvec: torch.Tensor) -> torch.Tensor:
    """(...,3) rotation vector -> (...,3,3) rotation matrix (Rodrigues)."""
    if rotvec.shape[-1] != 3:
        raise ValueError(f"rotation vector must be (...,3), got shape {tuple(rotvec.shape)}")
    theta2 = (rotvec * rotvec).sum(-1, keepdim=True).unsqueeze(-1)
    theta = theta2.sqrt()
    small = theta < _small_angle_eps(rotvec.dtype)
    safe_theta = torch.where(small, torch.ones_like(theta), theta)
    a = torch.where(small, 1 - theta2 / 6 + theta2 * theta2 / 120, torch.sin(safe_theta) / safe_theta)
    b = torch.where(
        small, 0.5 - theta2 / 24 + theta2 * theta2 / 720, (1 - torch.cos(safe_theta)) / (safe_theta * safe_theta)
    )
    K = hat(rotvec)
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand(K.shape)
    return eye + a * K + b * (K @ K)


def so3_log(R: torch.Tensor) -> torch.Tensor:
    """(...,3,3) rotation matrix -> (...,3) rotation vector with angle in [0, pi]."""
    q = matrix_to_quaternion_wxyz(R)  # w >= 0, so the half-angle is in [0, pi/2]
    w, xyz = q[..., :1], q[..., 1:]
    n = xyz.norm(dim=-1, keepdim=True)
    small = n < _small_angle_eps(R.dtype)
    safe_n = torch.where(small, torch.ones_like(n), n)
    # angle = 2 atan2(n, w); rotvec = angle * xyz / n. Series of 2 atan2(n, w) / n for small n (w ~ 1).
    factor = torch.where(small, 2 / w * (1 - n * n / (3 * w * w)), 2 * torch.atan2(n, w) / safe_n)
    return factor * xyz


def rotation_angle(R: torch.Tensor) -> torch.Tensor:
    """(...,3,3) rotation matrix -> (...) rotation angle in radians, accurate for all angles."""
    return so3_log(R).norm(dim=-1)
