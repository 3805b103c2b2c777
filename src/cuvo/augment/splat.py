"""Forward splatting: invert a forward flow field into the backward flow on the other frame's pixel grid.

Used by exact temporal reversal when a sample has flow but no depth of frame 1. Every valid source pixel
x0 of frame 0 lands at x1 = x0 + F(x0) in frame 1 and hands its value to the four pixels around x1 with
bilinear weights; each target normalises by the weight it received. This is first-order exact for smooth
flow (the tent weights reproduce linear functions), so the inverse `-F(x0)` is recovered where frame 1 sees
the surface; the failures are flagged instead of smeared:

- holes (disocclusions, strong stretching): total weight below `min_weight` -> invalid;
- collisions (several surfaces landing on one pixel): with `depth0`, a z-buffer keeps only the contributions
  within `depth_tolerance` (relative) of the nearest one; without depth, targets whose contributions disagree
  by more than `conflict_px` (weighted standard deviation) are invalid.
"""

from __future__ import annotations

import torch

from cuvo.errors import UserError


def _check(flow: torch.Tensor, valid: torch.Tensor | None, depth0: torch.Tensor | None) -> None:
    if flow.ndim != 4 or flow.shape[1] != 2:
        raise UserError(f"flow must be (B,2,H,W), got shape {tuple(flow.shape)}")
    B, _, H, W = flow.shape
    for name, x in (("valid", valid), ("depth0", depth0)):
        if x is not None and tuple(x.shape) != (B, H, W):
            raise UserError(f"{name} must be (B,H,W) = {(B, H, W)} for flow {tuple(flow.shape)}, got {tuple(x.shape)}")


def _targets(flow: torch.Tensor, valid: torch.Tensor | None):
    """Per corner (4) and source pixel (B*H*W): flat target index, bilinear weight (0 where unused) and the
    offset (2, ...) from the landing point to the target pixel centre."""
    B, _, H, W = flow.shape
    dtype = flow.dtype if flow.dtype == torch.float64 else torch.float32
    v, u = torch.meshgrid(torch.arange(H, dtype=dtype), torch.arange(W, dtype=dtype), indexing="ij")
    x = u + flow[:, 0].to(dtype)
    y = v + flow[:, 1].to(dtype)
    finite = torch.isfinite(x) & torch.isfinite(y)
    x = torch.where(finite, x, torch.full_like(x, -10.0))
    y = torch.where(finite, y, torch.full_like(y, -10.0))
    source_ok = finite if valid is None else finite & valid.bool()
    x0, y0 = torch.floor(x), torch.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.long(), y0.long()
    base = (torch.arange(B) * (H * W)).view(B, 1, 1)
    indices, weights, offsets = [], [], []
    for dy, dx, w in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
        xi, yi = x0 + dx, y0 + dy
        inside = (xi >= 0) & (xi < W) & (yi >= 0) & (yi < H) & source_ok
        indices.append((base + yi.clamp(0, H - 1) * W + xi.clamp(0, W - 1)).reshape(-1))
        weights.append(torch.where(inside, w, torch.zeros_like(w)).reshape(-1))
        offsets.append(torch.stack([(dx - fx).reshape(-1), (dy - fy).reshape(-1)]))
    return torch.stack(indices), torch.stack(weights), torch.stack(offsets)  # (4,N), (4,N), (4,2,N)


def _relative_slope(depth0: torch.Tensor) -> torch.Tensor:
    """(B,H,W) relative depth change per pixel along the surface: per axis the smaller one-sided difference
    (so a depth edge next to a pixel does not count), the larger of the two axes."""
    z = depth0
    ok = torch.isfinite(z) & (z > 0)
    z = torch.where(ok, z, torch.full_like(z, float("nan")))
    slope = torch.zeros_like(z)
    for dim in (-1, -2):
        n = z.shape[dim]
        d = (z.narrow(dim, 1, n - 1) - z.narrow(dim, 0, n - 1)).abs()
        pad_after = [0, 1, 0, 0] if dim == -1 else [0, 0, 0, 1]
        pad_before = [1, 0, 0, 0] if dim == -1 else [0, 0, 1, 0]
        fwd = torch.nn.functional.pad(d.unsqueeze(1), pad_after, value=float("nan"))[:, 0]
        bwd = torch.nn.functional.pad(d.unsqueeze(1), pad_before, value=float("nan"))[:, 0]
        one = torch.fmin(fwd, bwd)  # fmin ignores nan
        slope = torch.fmax(slope, one / z)
    return torch.nan_to_num(slope, nan=0.0)


def _front_only(index, weight, depth0, depth_tolerance, total_size):
    """Zero the weight of contributions behind the front-most surface at each target: depth more than
    `depth_tolerance` plus twice the surface's own relative slope per pixel (grazing planes change depth
    quickly from pixel to pixel without any occlusion) above the nearest contribution."""
    z = depth0.reshape(-1).to(weight.dtype)
    z = torch.where(torch.isfinite(z) & (z > 0), z, torch.full_like(z, float("inf")))
    band = depth_tolerance + 2 * _relative_slope(depth0).reshape(-1).to(weight.dtype)
    z4 = torch.where(weight > 0, z, torch.full((), float("inf"), dtype=weight.dtype))  # (4,N); unused: inf
    zmin = torch.full((total_size,), float("inf"), dtype=weight.dtype)
    zmin.scatter_reduce_(0, index.reshape(-1), z4.reshape(-1), reduce="amin")
    front = z4 <= zmin[index] * (1 + band)
    return torch.where(front, weight, torch.zeros_like(weight))


def forward_splat(
    values: torch.Tensor,
    flow: torch.Tensor,
    valid: torch.Tensor | None = None,
    depth0: torch.Tensor | None = None,
    depth_tolerance: float = 0.03,
    gradients: torch.Tensor | None = None,
    squares: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Splat (B,C,H,W) per-pixel `values` of frame 0 along `flow` onto frame 1's grid (bilinear weights).

    Args:
        values: (B,C,H,W) quantities carried by each source pixel.
        flow: (B,2,H,W) forward flow frame 0 -> frame 1.
        valid: (B,H,W) bool, sources to use (None = all finite).
        depth0: (B,H,W) z-depth of frame 0; when given, only the front-most contributions of each target
            (within `depth_tolerance`, relative) are kept.
        gradients: optional (B,C,2,H,W) derivative of each value with respect to the target position; each
            contribution is then corrected to the target pixel centre to first order (value + grad · offset).
        squares: also accumulate the squared contributions (appended as C more channels), for variances.
    Returns:
        (sum of weight * value (B,C or 2C,H,W), total weight (B,H,W)), on frame 1's grid; divide to normalise.
    """
    _check(flow, valid, depth0)
    B, _, H, W = flow.shape
    C = values.shape[1]
    n = B * H * W
    index, weight, offset = _targets(flow, valid)
    if depth0 is not None:
        weight = _front_only(index, weight, depth0, depth_tolerance, n)
    vals = values.to(weight.dtype).permute(1, 0, 2, 3).reshape(C, 1, n).expand(C, 4, n)
    if gradients is not None:
        grad = gradients.to(weight.dtype).permute(1, 2, 0, 3, 4).reshape(C, 2, 1, n)  # (C,2,1,N)
        vals = vals + (grad * offset.permute(1, 0, 2).unsqueeze(0)).sum(1)  # offset (4,2,N) -> (1,2,4,N)
    if squares:
        vals = torch.cat([vals, vals * vals], dim=0)
    flat_index, flat_weight = index.reshape(-1), weight.reshape(-1)
    total = torch.zeros(n, dtype=weight.dtype).index_add_(0, flat_index, flat_weight)
    summed = torch.zeros(vals.shape[0], n, dtype=weight.dtype).index_add_(1, flat_index, vals.reshape(vals.shape[0], -1) * flat_weight)
    return summed.reshape(-1, B, H, W).permute(1, 0, 2, 3), total.reshape(B, H, W)


def _flow_jacobian(flow: torch.Tensor, valid: torch.Tensor | None, jump: float = 0.5) -> torch.Tensor:
    """(B,2,2,H,W) spatial derivative of the flow, d flow_i / d x_j: central differences, one-sided (the
    smaller step) across discontinuities or next to invalid pixels, zero where no neighbour is usable."""
    B, _, H, W = flow.shape
    ok = torch.isfinite(flow).all(1) if valid is None else valid.bool() & torch.isfinite(flow).all(1)
    f = torch.where(ok.unsqueeze(1), flow, torch.zeros_like(flow))
    out = torch.zeros(B, 2, 2, H, W, dtype=flow.dtype)
    for j, dim in ((0, -1), (1, -2)):
        n = f.shape[dim]
        d = f.narrow(dim, 1, n - 1) - f.narrow(dim, 0, n - 1)  # forward difference at i, i = 0..n-2
        dok = ok.narrow(dim, 1, n - 1) & ok.narrow(dim, 0, n - 1)
        pad = [0, 0, 0, 0]
        pad_idx = 0 if dim == -1 else 2
        p_after, p_before = list(pad), list(pad)
        p_after[pad_idx + 1] = 1  # forward difference stored at i (last has none)
        p_before[pad_idx] = 1  # backward difference stored at i (first has none)
        fwd = torch.nn.functional.pad(d, p_after)
        bwd = torch.nn.functional.pad(d, p_before)
        fok = torch.nn.functional.pad(dok.float(), p_after).bool()
        bok = torch.nn.functional.pad(dok.float(), p_before).bool()
        both = fok & bok & ((fwd - bwd).abs().amax(1) <= jump)
        pick_f = fok & (~bok | (fwd.norm(dim=1) <= bwd.norm(dim=1)))
        one = torch.where(pick_f.unsqueeze(1), fwd, bwd)
        grad = torch.where(both.unsqueeze(1), 0.5 * (fwd + bwd), torch.where((fok | bok).unsqueeze(1), one, 0 * one))
        out[:, :, j] = grad
    return out


def invert_flow_splat(
    flow: torch.Tensor,
    valid: torch.Tensor | None = None,
    depth0: torch.Tensor | None = None,
    *,
    min_weight: float = 0.1,
    depth_tolerance: float = 0.03,
    conflict_px: float = 0.5,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Backward flow (frame 1 -> frame 0, on frame 1's grid) from a forward flow, by bilinear splatting.

    Each source carries `-F(x0)`, corrected to the target pixel centre to first order with the inverse map's
    Jacobian `(I + dF/dx)⁻¹ - I` (from finite differences of the forward flow), so smooth regions are inverted
    to second order even where the flow stretches or compresses the image.

    Args:
        flow: (B,2,H,W) forward flow x1 - x0 on frame 0's grid.
        valid: (B,H,W) bool validity of `flow` (None = all finite pixels).
        depth0: optional (B,H,W) z-depth of frame 0, for the z-buffer at collisions.
        min_weight: targets with less total splat weight are holes.
        depth_tolerance: relative depth band of the z-buffer.
        conflict_px: targets whose contributions have a weighted standard deviation above this are invalid.
    Returns:
        (backward flow (B,2,H,W) with x0 - x1, zero where invalid; valid (B,H,W) bool).
    """
    _check(flow, valid, depth0)
    J = _flow_jacobian(flow, valid)  # (B,2,2,H,W): J[:, i, j] = d F_i / d x_j
    a, b, c, d = 1 + J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], 1 + J[:, 1, 1]
    det = a * d - b * c
    good = det > 0.2  # no folding: the local map x0 -> x1 is invertible
    sdet = torch.where(good, det, torch.ones_like(det))
    G = torch.stack([torch.stack([d / sdet - 1, -b / sdet], 1), torch.stack([-c / sdet, a / sdet - 1], 1)], 1)
    G = torch.where(good[:, None, None], G, torch.zeros_like(G))
    summed, total = forward_splat(-flow, flow, valid, depth0, depth_tolerance, gradients=G, squares=True)
    safe = total.clamp_min(1e-12).unsqueeze(1)
    mean = summed[:, :2] / safe
    var = (summed[:, 2:] / safe - mean * mean).clamp_min(0).sum(1)
    ok = (total >= min_weight) & (var <= conflict_px**2) & torch.isfinite(mean).all(1)
    backward = torch.where(ok.unsqueeze(1), mean, torch.zeros_like(mean)).to(flow.dtype)
    return backward, ok


def splat_mask(
    mask: torch.Tensor,
    flow: torch.Tensor,
    valid: torch.Tensor | None = None,
    depth0: torch.Tensor | None = None,
    depth_tolerance: float = 0.03,
) -> torch.Tensor:
    """Carry a (B,H,W) bool mask of frame 0 (e.g. dynamic objects) to frame 1's grid along `flow`.

    A target pixel is True when more than half of the (front-most) weight it receives comes from True sources.
    """
    summed, total = forward_splat(mask.unsqueeze(1).float(), flow, valid, depth0, depth_tolerance)
    return (summed[:, 0] > 0.5 * total) & (total > 0)
