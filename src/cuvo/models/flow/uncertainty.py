"""Per-pixel uncertainty from SEA-RAFT's Mixture-of-Laplace (MoL) head (CUVO paper Eq. 1, docs/design.md §3.1).

The official head predicts, per pixel, two Laplace components for each flow coordinate: component 0 with
log-scale `clamp(info[:,2], 0, var_max)` (the "large b" one) and component 1 with log-scale clamped to
`[var_min, 0]`, which is 0 for the released models (var_min = 0). Mixture weights are `softmax(info[:, :2])`.

CUVO names its component 1 = official component 1 (weight logit w1 = info[:,1], beta1 = 0) and its
component 2 = official component 0 (w2 = info[:,0], beta2 = clamp(info[:,2], 0, var_max)). Modes:

- "paper" (default): Eq. 1 as written with beta1 = 0:
  `U = (2 exp(w1) + exp(w2 + 2 beta2)) / (exp(w1) + exp(w2)) = 2 pi1 + pi2 exp(2 beta2)`;
- "exact": the mixture's true variance per coordinate, `2 (pi1 + pi2 exp(2 beta2))` (a Laplace of scale b
  has variance 2 b^2);
- "heatmap": the official visualisation (`custom.py::get_heatmap`): `pi0 * beta0 + pi1 * beta1` with the
  clamped log-scales (var_min = 0 unless given).

All are evaluated with the softmax (stable for any logits).
"""

from __future__ import annotations

import torch

from cuvo.errors import UserError

MODES = ("paper", "exact", "heatmap")


def mol_uncertainty(info: torch.Tensor, mode: str = "paper", var_max: float = 10.0, var_min: float = 0.0) -> torch.Tensor:
    """Uncertainty map from a MoL head.

    Args:
        info: (B, 4, H, W) raw MoL head (`FlowOutput.infos[-1]`).
        mode: "paper" (CUVO Eq. 1), "exact" (mixture variance) or "heatmap" (official visualisation).
        var_max: upper clamp of the large component's log-scale (10 in the released configs).
        var_min: lower clamp of the small component's log-scale ("heatmap" only; 0 in the released configs).

    Returns:
        (B, 1, H, W) uncertainty.
    """
    if not isinstance(info, torch.Tensor) or info.dim() != 4 or info.shape[1] != 4:
        shape = tuple(info.shape) if isinstance(info, torch.Tensor) else type(info).__name__
        raise UserError(f"mol_uncertainty: info must be (B,4,H,W), got {shape}")
    if mode not in MODES:
        raise UserError(f"mol_uncertainty: mode={mode!r}, expected one of {MODES}")
    weights = torch.softmax(info[:, :2], dim=1)  # official component order: 0 = large b, 1 = small b
    pi_large, pi_small = weights[:, 0:1], weights[:, 1:2]
    beta_large = torch.clamp(info[:, 2:3], min=0.0, max=var_max)
    if mode == "paper":
        return 2.0 * pi_small + pi_large * torch.exp(2.0 * beta_large)
    if mode == "exact":
        return 2.0 * (pi_small + pi_large * torch.exp(2.0 * beta_large))
    beta_small = torch.clamp(info[:, 3:4], min=var_min, max=0.0)
    return pi_large * beta_large + pi_small * beta_small
