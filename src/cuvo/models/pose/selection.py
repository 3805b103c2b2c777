"""CUVO's uncertainty selection over k x k patches (paper Eq. 4–5, Fig. 3; docs/design.md §3.2).

For pixel-wise values `P` (B,C,H,W) (the decoder's `T_P` or `R_P`) and their uncertainty `U^δ` (B,C,H,W):
1. split both into N = (H/k)(W/k) patches of k x k pixels (k = 8: 14 x 20 = 280 patches at 112x160);
2. in each patch n and channel c take the pixel of minimum uncertainty: `u_n = min U^δ`, `p_n = P` there
   (ties: the first pixel in row-major order);
3. weight the patches with a softmax over n, per channel: `W_n = softmax_n(-u_n)` (default, `"negated"`: low
   uncertainty = high weight) or `softmax_n(u_n)` (`"paper"`: Eq. 4 as printed);
4. `local = Σ_n W_n p_n`, (B,C).

Gradients reach `P` at the selected pixels and `U^δ` at the selected pixels (through the weights); the
arg-min itself is piecewise constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from cuvo.errors import UserError

WEIGHTINGS = ("negated", "paper")


@dataclass
class Selection:
    """Result of `select_by_uncertainty` for N = h·w patches of a (B,C,H,W) map, h = H/k, w = W/k."""

    local: torch.Tensor
    """(B,C) the weighted sum of the selected values (`T_l` or `R_l`)."""
    weights: torch.Tensor
    """(B,C,h,w) softmax patch weights; they sum to 1 over (h,w) for each (b,c)."""
    values: torch.Tensor
    """(B,C,h,w) the selected value of each patch (`t_n` or `r_n`)."""
    uncertainty: torch.Tensor
    """(B,C,h,w) the minimum uncertainty of each patch (`U_n`)."""
    index: torch.Tensor
    """(B,C,h,w) int64 row-major position of the selected pixel inside its k x k patch."""


def _patches(x: torch.Tensor, k: int) -> torch.Tensor:
    """(B,C,H,W) -> (B,C,H/k,W/k,k*k), each patch's pixels in row-major order."""
    B, C, H, W = x.shape
    return x.reshape(B, C, H // k, k, W // k, k).permute(0, 1, 2, 4, 3, 5).reshape(B, C, H // k, W // k, k * k)


def select_by_uncertainty(values: torch.Tensor, uncertainty: torch.Tensor, patch_size: int = 8,
                          weighting: str = "negated") -> Selection:
    """values (B,C,H,W), uncertainty (B,C,H,W), H and W multiples of `patch_size` -> `Selection`."""
    if weighting not in WEIGHTINGS:
        raise UserError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    if not isinstance(patch_size, int) or patch_size < 1:
        raise UserError(f"patch size must be a positive integer, got {patch_size!r}")
    if values.ndim != 4 or uncertainty.shape != values.shape:
        raise UserError(
            f"values and uncertainty must both be (B,C,H,W) of the same shape, got {tuple(values.shape)} and "
            f"{tuple(uncertainty.shape)}"
        )
    H, W = values.shape[-2:]
    if H % patch_size or W % patch_size:
        raise UserError(f"a {H}x{W} map does not split into {patch_size}x{patch_size} patches")
    u_patches = _patches(uncertainty, patch_size)
    p_patches = _patches(values, patch_size)
    u_min, index = u_patches.min(dim=-1)
    picked = torch.gather(p_patches, -1, index.unsqueeze(-1)).squeeze(-1)
    B, C, h, w = picked.shape
    logits = (-u_min if weighting == "negated" else u_min).reshape(B, C, h * w)
    weights = torch.softmax(logits, dim=-1)
    local = (weights * picked.reshape(B, C, h * w)).sum(dim=-1)
    return Selection(local=local, weights=weights.reshape(B, C, h, w), values=picked, uncertainty=u_min, index=index)
