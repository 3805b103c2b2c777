"""Unit quaternions <-> rotation matrices, with the component order explicit in every name.

`wxyz` = (qw, qx, qy, qz) (EuRoC, Hamilton); `xyzw` = (qx, qy, qz, qw) (TUM, TartanAir, scipy).
All functions are batched over leading dimensions and work in float32 and float64.
"""

from __future__ import annotations

import torch


def quaternion_wxyz_to_matrix(q_wxyz: torch.Tensor) -> torch.Tensor:
    """(...,4) quaternion (w, x, y, z), normalised here -> (...,3,3) rotation matrix."""
    if q_wxyz.shape[-1] != 4:
        raise ValueError(f"quaternion must have 4 components in its last dimension, got shape {tuple(q_wxyz.shape)}")
    q = q_wxyz / q_wxyz.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]
    return torch.stack(rows, dim=-1).reshape(q.shape[:-1] + (3, 3))


def matrix_to_quaternion_wxyz(R: torch.Tensor) -> torch.Tensor:
    """(...,3,3) rotation matrix -> (...,4) unit quaternion (w, x, y, z) with w >= 0.

    Shepperd's method: the largest of the four squared components is computed from the diagonal, the others
    from off-diagonal sums, so the result is accurate for every rotation (including angles near pi).
    """
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrix must be (...,3,3), got shape {tuple(R.shape)}")
    m = R
    r00, r11, r22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = r00 + r11 + r22
    # 4*q_i^2 for i = w, x, y, z
    squares = torch.stack([1 + trace, 1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22], dim=-1)
    best = squares.argmax(dim=-1, keepdim=True)
    s = squares.gather(-1, best).clamp_min(1e-30).sqrt() * 2  # = 4 * |q_best|
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    s01, s02, s12 = m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1]
    s = s[..., 0]
    candidates = torch.stack(
        [
            torch.stack([s / 4, d21 / s, d02 / s, d10 / s], dim=-1),
            torch.stack([d21 / s, s / 4, s01 / s, s02 / s], dim=-1),
            torch.stack([d02 / s, s01 / s, s / 4, s12 / s], dim=-1),
            torch.stack([d10 / s, s02 / s, s12 / s, s / 4], dim=-1),
        ],
        dim=-2,
    )
    q = candidates.gather(-2, best.unsqueeze(-1).expand(best.shape[:-1] + (1, 4))).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def quaternion_xyzw_to_matrix(q_xyzw: torch.Tensor) -> torch.Tensor:
    """(...,4) quaternion (x, y, z, w), normalised here -> (...,3,3) rotation matrix."""
    return quaternion_wxyz_to_matrix(xyzw_to_wxyz(q_xyzw))


def matrix_to_quaternion_xyzw(R: torch.Tensor) -> torch.Tensor:
    """(...,3,3) rotation matrix -> (...,4) unit quaternion (x, y, z, w) with w >= 0."""
    return wxyz_to_xyzw(matrix_to_quaternion_wxyz(R))


def xyzw_to_wxyz(q_xyzw: torch.Tensor) -> torch.Tensor:
    """Reorder (...,4) quaternions from (x, y, z, w) to (w, x, y, z)."""
    return torch.cat([q_xyzw[..., 3:], q_xyzw[..., :3]], dim=-1)


def wxyz_to_xyzw(q_wxyz: torch.Tensor) -> torch.Tensor:
    """Reorder (...,4) quaternions from (w, x, y, z) to (x, y, z, w)."""
    return torch.cat([q_wxyz[..., 1:], q_wxyz[..., :1]], dim=-1)
