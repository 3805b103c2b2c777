"""SE(3) as 4x4 homogeneous matrices: build/split, inverse, compose, exp/log, pair motions.

Naming (docs/design.md §2): `T_a_b` maps points from frame b into frame a, i.e. it is the pose of b in a.
A trajectory is `T_w_c` (N,4,4); the motion between consecutive frames is `T_c0_c1 = inv(T_w_c0) @ T_w_c1`.
All functions are batched over leading dimensions and keep the input dtype.
"""

from __future__ import annotations

import torch

from cuvo.geometry.so3 import _small_angle_eps, hat, so3_exp, so3_log


def _check_T(T: torch.Tensor, name: str = "T") -> None:
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must be (...,4,4), got shape {tuple(T.shape)}")


def make_transform(R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """(...,3,3) rotation and (...,3) translation -> (...,4,4) transform."""
    T = torch.zeros(R.shape[:-2] + (4, 4), dtype=R.dtype, device=R.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1
    return T


def se3_inverse(T: torch.Tensor) -> torch.Tensor:
    """(...,4,4) -> (...,4,4) inverse [R^T, -R^T t], exact for rigid transforms."""
    _check_T(T)
    R_inv = T[..., :3, :3].transpose(-1, -2)
    return make_transform(R_inv, -(R_inv @ T[..., :3, 3:])[..., 0])


def se3_compose(T_a_b: torch.Tensor, T_b_c: torch.Tensor) -> torch.Tensor:
    """T_a_c = T_a_b @ T_b_c, (...,4,4) each (broadcasting)."""
    _check_T(T_a_b, "T_a_b")
    _check_T(T_b_c, "T_b_c")
    return T_a_b @ T_b_c


def transform_points(T_a_b: torch.Tensor, points_b: torch.Tensor) -> torch.Tensor:
    """Map (...,N,3) points from frame b into frame a with (...,4,4) `T_a_b`."""
    _check_T(T_a_b, "T_a_b")
    R, t = T_a_b[..., :3, :3], T_a_b[..., :3, 3]
    return points_b @ R.transpose(-1, -2) + t.unsqueeze(-2)


def pose6_to_transform(pose6: torch.Tensor) -> torch.Tensor:
    """(...,6) `[tx, ty, tz, rx, ry, rz]` (translation, rotation vector) -> (...,4,4).

    This is the "translation + rotation vector" parametrisation used by TartanVO and our network
    encoding, not the se(3) exponential coordinates (see `se3_exp`).
    """
    if pose6.shape[-1] != 6:
        raise ValueError(f"pose vector must be (...,6), got shape {tuple(pose6.shape)}")
    return make_transform(so3_exp(pose6[..., 3:]), pose6[..., :3])


def transform_to_pose6(T: torch.Tensor) -> torch.Tensor:
    """(...,4,4) -> (...,6) `[t, rotation vector]` (inverse of `pose6_to_transform`)."""
    _check_T(T)
    return torch.cat([T[..., :3, 3], so3_log(T[..., :3, :3])], dim=-1)


def _left_jacobian_coeffs(theta2: torch.Tensor, dtype: torch.dtype):
    theta = theta2.sqrt()
    small = theta < _small_angle_eps(dtype)
    st = torch.where(small, torch.ones_like(theta), theta)
    b = torch.where(small, 0.5 - theta2 / 24 + theta2 * theta2 / 720, (1 - torch.cos(st)) / (st * st))
    c = torch.where(small, 1.0 / 6 - theta2 / 120 + theta2 * theta2 / 5040, (st - torch.sin(st)) / (st * st * st))
    return b, c


def se3_exp(xi: torch.Tensor) -> torch.Tensor:
    """(...,6) twist `[rho, omega]` (se(3) exponential coordinates) -> (...,4,4); t = V(omega) rho."""
    if xi.shape[-1] != 6:
        raise ValueError(f"twist must be (...,6), got shape {tuple(xi.shape)}")
    rho, omega = xi[..., :3], xi[..., 3:]
    theta2 = (omega * omega).sum(-1, keepdim=True).unsqueeze(-1)
    b, c = _left_jacobian_coeffs(theta2, xi.dtype)
    K = hat(omega)
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device).expand(K.shape)
    V = eye + b * K + c * (K @ K)
    return make_transform(so3_exp(omega), (V @ rho.unsqueeze(-1))[..., 0])


def se3_log(T: torch.Tensor) -> torch.Tensor:
    """(...,4,4) -> (...,6) twist `[rho, omega]` with `se3_exp(se3_log(T)) == T`."""
    _check_T(T)
    omega = so3_log(T[..., :3, :3])
    theta2 = (omega * omega).sum(-1, keepdim=True).unsqueeze(-1)
    b, c = _left_jacobian_coeffs(theta2, T.dtype)
    K = hat(omega)
    eye = torch.eye(3, dtype=T.dtype, device=T.device).expand(K.shape)
    V = eye + b * K + c * (K @ K)
    rho = torch.linalg.solve(V, T[..., :3, 3:])[..., 0]
    return torch.cat([rho, omega], dim=-1)


def relative_motions(T_w_c: torch.Tensor, delta: int = 1) -> torch.Tensor:
    """(N,4,4) absolute poses -> (N-delta,4,4) motions `T_ci_cj = inv(T_w_ci) @ T_w_cj`, j = i + delta."""
    _check_T(T_w_c, "T_w_c")
    if delta < 1 or T_w_c.shape[-3] <= delta:
        raise ValueError(f"need more than {delta} poses for frame delta {delta}, got {T_w_c.shape[-3]}")
    return se3_inverse(T_w_c[..., :-delta, :, :]) @ T_w_c[..., delta:, :, :]


def compose_motions(T_ci_cj: torch.Tensor, T_w_c0: torch.Tensor | None = None) -> torch.Tensor:
    """(N-1,4,4) consecutive motions -> (N,4,4) trajectory `T_w_c`, starting at `T_w_c0` (identity if None).

    The inverse of `relative_motions(., 1)`: `T_w_c{i+1} = T_w_ci @ T_ci_c{i+1}`.
    """
    _check_T(T_ci_cj, "T_ci_cj")
    start = torch.eye(4, dtype=T_ci_cj.dtype, device=T_ci_cj.device) if T_w_c0 is None else T_w_c0
    poses = [start]
    for motion in T_ci_cj:  # sequential by nature: each pose depends on the previous one
        poses.append(poses[-1] @ motion)
    return torch.stack(poses)
