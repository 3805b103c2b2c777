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
    """Per source pixel and corner: flat target index (into B*H*W), bilinear weight (0 where unused)."""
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
    indices, weights = [], []
    for dy, dx, w in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
        xi, yi = x0 + dx, y0 + dy
        inside = (xi >= 0) & (xi < W) & (yi >= 0) & (yi < H) & source_ok
        indices.append((base + yi.clamp(0, H - 1) * W + xi.clamp(0, W - 1)).reshape(-1))
        weights.append(torch.where(inside, w, torch.zeros_like(w)).reshape(-1))
    return torch.stack(indices), torch.stack(weights)  # (4, B*H*W) each


def forward_splat(
    values: torch.Tensor,
    flow: torch.Tensor,
    valid: torch.Tensor | None = None,
    depth0: torch.Tensor | None = None,
    depth_tolerance: float = 0.03,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Splat (B,C,H,W) per-pixel `values` of frame 0 along `flow` onto frame 1's grid (bilinear weights).

    Args:
        values: (B,C,H,W) quantities carried by each source pixel.
        flow: (B,2,H,W) forward flow frame 0 -> frame 1.
        valid: (B,H,W) bool, sources to use (None = all finite).
        depth0: (B,H,W) z-depth of frame 0; when given, only the front-most contributions of each target
            (within `depth_tolerance`, relative) are kept.
    Returns:
        (sum of weight * value (B,C,H,W), total weight (B,H,W)), both on frame 1's grid; divide to normalise.
    """
    _check(flow, valid, depth0)
    B, _, H, W = flow.shape
    C = values.shape[1]
    index, weight = _targets(flow, valid)
    if depth0 is not None:
        z = depth0.reshape(-1).to(weight.dtype)
        z = torch.where(torch.isfinite(z) & (z > 0), z, torch.full_like(z, float("inf"))).expand(4, -1)
        used = weight > 0
        zmin = torch.full((B * H * W,), float("inf"), dtype=weight.dtype)
        zmin.scatter_reduce_(0, index[used], z[used], reduce="amin")
        front = z <= zmin[index] * (1 + depth_tolerance)
        weight = torch.where(front, weight, torch.zeros_like(weight))
    flat_index, flat_weight = index.reshape(-1), weight.reshape(-1)
    vals = values.to(weight.dtype).permute(1, 0, 2, 3).reshape(C, 1, B * H * W).expand(C, 4, -1).reshape(C, -1)
    total = torch.zeros(B * H * W, dtype=weight.dtype).index_add_(0, flat_index, flat_weight)
    summed = torch.zeros(C, B * H * W, dtype=weight.dtype).index_add_(1, flat_index, vals * flat_weight)
    return summed.reshape(C, B, H, W).permute(1, 0, 2, 3), total.reshape(B, H, W)


def invert_flow_splat(
    flow: torch.Tensor,
    valid: torch.Tensor | None = None,
    depth0: torch.Tensor | None = None,
    *,
    min_weight: float = 0.1,
    depth_tolerance: float = 0.03,
    conflict_px: float = 1.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Backward flow (frame 1 -> frame 0, on frame 1's grid) from a forward flow, by bilinear splatting.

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
    neg = -flow
    carried = torch.cat([neg, neg * neg], dim=1)
    summed, total = forward_splat(carried, flow, valid, depth0, depth_tolerance)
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
