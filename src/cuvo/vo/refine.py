"""Epipolar refinement of a relative pose on dense flow (beyond the paper: `cuvo run --refine`).

    T_c0_c1 = refine_pose(T_c0_c1_net, flow, intrinsics, weights=confidence)

The pose network's estimate starts a robust Gauss-Newton fit of the five epipolar degrees of freedom
(rotation, translation direction) to the flow's correspondences `x1 = x0 + flow(x0)`. The residual is each
correspondence's Sampson distance to the epipolar geometry of `E = [t]x R` (`X0 = R X1 + t`, so
`x0^T E x1 = 0`); Cauchy weights from a MAD scale make it robust to moving objects and flow outliers, and
optional per-pixel confidences (the flow network's uncertainty) scale them. The translation's length is kept
from the starting pose: two views do not fix it.

A fit that does not lower the robust cost, or one whose rotation moves further than `max_rotation_deg`
from the start, returns the start unchanged (the flow carries too little parallax or too many outliers).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from cuvo.geometry.so3 import hat, so3_exp


@dataclass(frozen=True)
class RefineConfig:
    """Settings of `refine_pose`."""

    stride: int = 4
    """Correspondences are taken every `stride` pixels in both directions."""
    iterations: int = 10
    """Gauss-Newton iterations."""
    cauchy_c: float = 2.5
    """Cauchy constant in units of the robust (MAD) residual scale."""
    max_rotation_deg: float = 5.0
    """Largest accepted rotation change from the start; beyond it the start is returned."""
    damping: float = 1e-6
    """Levenberg damping added to the normal equations (relative to their diagonal)."""


def refine_pose(T_c0_c1: torch.Tensor, flow: torch.Tensor, intrinsics: torch.Tensor,
                weights: torch.Tensor | None = None, config: RefineConfig = RefineConfig()) -> torch.Tensor:
    """Refine one relative pose on the dense flow of its pair.

    Args:
        T_c0_c1: (4,4) starting pose of camera 1 in camera 0 (OpenCV frame).
        flow: (2,H,W) flow frame 0 -> frame 1 in pixels (x1 - x0).
        intrinsics: (4,) `fx, fy, cx, cy` in pixels of `flow`.
        weights: optional (H,W) non-negative confidence per pixel (0 = ignore).
        config: see `RefineConfig`.

    Returns:
        (4,4) float64 refined `T_c0_c1` (a new tensor; the translation keeps the start's length).
    """
    if T_c0_c1.shape != (4, 4):
        raise ValueError(f"T_c0_c1: expected (4,4), got {tuple(T_c0_c1.shape)}")
    if flow.dim() != 3 or flow.shape[0] != 2:
        raise ValueError(f"flow: expected (2,H,W), got {tuple(flow.shape)}")
    if intrinsics.shape != (4,):
        raise ValueError(f"intrinsics: expected (4,), got {tuple(intrinsics.shape)}")
    if weights is not None and weights.shape != flow.shape[1:]:
        raise ValueError(f"weights: expected {tuple(flow.shape[1:])}, got {tuple(weights.shape)}")
    T_start = T_c0_c1.detach().to(torch.float64).clone()
    R0, t0 = T_start[:3, :3], T_start[:3, 3]
    scale = float(t0.norm())
    if scale < 1e-9:
        return T_start  # pure rotation or no motion: no epipolar geometry to fit
    x0, x1, w_prior = _correspondences(flow, intrinsics, weights, config.stride)
    if len(x0) < 8:
        return T_start

    basis = _tangent_basis(t0 / scale)
    direction0 = t0 / scale

    def pose(params):
        R = R0 @ so3_exp(params[:3])
        d = direction0 + basis @ params[3:]
        return R, d / d.norm()

    def residuals(params):
        R, d = pose(params)
        return _sampson(x0, x1, hat(d) @ R)


    params = torch.zeros(5, dtype=torch.float64)
    r_start = r = residuals(params)

    def cost(res, c):
        return float((w_prior * torch.log1p((res / c) ** 2)).sum())

    c = None
    for _ in range(config.iterations):
        sigma = _robust_scale(r)  # re-estimated as the fit improves, so outliers lose weight step by step
        if sigma <= 0:
            break
        c = config.cauchy_c * sigma
        J = _jacobian(residuals, params)
        w = w_prior / (1.0 + (r / c) ** 2)
        H = J.T @ (w[:, None] * J)
        g = J.T @ (w * r)
        H = H + config.damping * torch.diag(torch.diagonal(H).clamp(min=1e-12))
        candidate = params - torch.linalg.solve(H, g)
        r_new = residuals(candidate)
        if not cost(r_new, c) < cost(r, c):
            break
        params, r = candidate, r_new
    if c is None or not cost(r, c) < cost(r_start, c):
        return T_start
    best = params
    R, d = pose(best)
    change = torch.rad2deg(torch.arccos(((torch.trace(R0.T @ R) - 1) / 2).clamp(-1.0, 1.0)))
    if float(change) > config.max_rotation_deg:
        return T_start
    if float(d @ direction0) < 0:  # the fit flipped to the mirrored solution: keep the start's side
        return T_start
    T = torch.eye(4, dtype=torch.float64)
    T[:3, :3] = R
    T[:3, 3] = d * scale
    return T


def _correspondences(flow, intrinsics, weights, stride):
    """Normalised homogeneous points x0, x1 (N,3) of the valid subsampled pixels, and their weights (N,)."""
    _, H, W = flow.shape
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    ys, xs = torch.meshgrid(torch.arange(stride // 2, H, stride, dtype=torch.float64),
                            torch.arange(stride // 2, W, stride, dtype=torch.float64), indexing="ij")
    iy, ix = ys.long(), xs.long()
    f = flow.detach().to(torch.float64)[:, iy, ix]
    u1, v1 = xs + f[0], ys + f[1]
    keep = torch.isfinite(u1) & torch.isfinite(v1)
    w = torch.ones_like(xs) if weights is None else weights.detach().to(torch.float64)[iy, ix]
    keep &= torch.isfinite(w) & (w > 0)
    x0 = torch.stack([(xs - cx) / fx, (ys - cy) / fy, torch.ones_like(xs)], -1)[keep]
    x1 = torch.stack([(u1 - cx) / fx, (v1 - cy) / fy, torch.ones_like(xs)], -1)[keep]
    return x0, x1, w[keep]


def _sampson(x0, x1, E):
    """Signed Sampson distance of each correspondence to `x0^T E x1 = 0` (normalised-image units)."""
    Ex1 = x1 @ E.T
    Etx0 = x0 @ E
    algebraic = (x0 * Ex1).sum(-1)
    denominator = Ex1[:, 0] ** 2 + Ex1[:, 1] ** 2 + Etx0[:, 0] ** 2 + Etx0[:, 1] ** 2
    return algebraic / denominator.clamp(min=1e-18).sqrt()


def _tangent_basis(d):
    """(3,2) orthonormal basis of the plane orthogonal to the unit vector d."""
    helper = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    if abs(float(d[0])) > 0.9:
        helper = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
    a = torch.linalg.cross(d, helper)
    a = a / a.norm()
    b = torch.linalg.cross(d, a)
    return torch.stack([a, b], 1)


def _jacobian(fn, params, eps=1e-7):
    """(N,5) central-difference Jacobian of `fn` at `params` (5 parameters: cheaper than autograd here)."""
    columns = []
    for k in range(len(params)):
        delta = torch.zeros_like(params)
        delta[k] = eps
        columns.append((fn(params + delta) - fn(params - delta)) / (2 * eps))
    return torch.stack(columns, 1)


def _robust_scale(r):
    """1.4826 x the median absolute residual (the normal distribution's std for inliers)."""
    return 1.4826 * float(r.abs().median())


def refine_motions(T_c0_c1: torch.Tensor, flow: torch.Tensor, intrinsics: torch.Tensor,
                   flow_uncertainty: torch.Tensor | None = None, config: RefineConfig = RefineConfig()) -> torch.Tensor:
    """`refine_pose` over a batch, each correspondence weighted by the inverse of the flow network's U.

    Args:
        T_c0_c1: (B,4,4) network motions; flow: (B,2,H,W); intrinsics: (B,4) in pixels of `flow`.
        flow_uncertainty: optional (B,1,H,W) U (SEA-RAFT's MoL variance, px^2): weights 1/U.

    Returns:
        (B,4,4) float64 refined motions.
    """
    if T_c0_c1.dim() != 3 or flow.dim() != 4 or len(T_c0_c1) != len(flow) or len(intrinsics) != len(flow):
        raise ValueError(f"expected (B,4,4), (B,2,H,W), (B,4); got {tuple(T_c0_c1.shape)}, {tuple(flow.shape)}, "
                         f"{tuple(intrinsics.shape)}")
    refined = []
    for b in range(len(flow)):
        weights = None
        if flow_uncertainty is not None:
            weights = 1.0 / flow_uncertainty[b, 0].detach().to(torch.float64).clamp(min=1e-3)
        refined.append(refine_pose(T_c0_c1[b], flow[b], intrinsics[b], weights, config))
    return torch.stack(refined)
