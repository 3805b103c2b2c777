"""SEA-RAFT's training loss: the Mixture-of-Laplace negative log-likelihood, summed over iterations with
exponentially growing weights (gamma^(N-1-i) for prediction i of N).

Per pixel and flow coordinate c (u or v), with mixture logits w_k = info[:, k] and log-scales
beta_0 = clamp(info[:,2], 0, var_max) (large component), beta_1 = clamp(info[:,3], var_min, 0) (small):

    p(e_c) = sum_k softmax(w)_k * exp(-|e_c| / b_k) / (2 b_k),   b_k = exp(beta_k),  e = flow_gt - flow_pred
    NLL_c  = logsumexp_k(w_k) - logsumexp_k(w_k - log 2 - beta_k - |e_c| exp(-beta_k))

Pixels count when valid >= 0.5, |flow_gt| < max_flow (400) and the NLL is finite.
"""

from __future__ import annotations

import math

import torch

from cuvo.errors import UserError


def mol_nll(
    flow_pred: torch.Tensor,
    info: torch.Tensor,
    flow_gt: torch.Tensor,
    var_min: float = 0.0,
    var_max: float = 10.0,
) -> torch.Tensor:
    """Per-pixel MoL negative log-likelihood.

    Args:
        flow_pred: (B, 2, H, W) predicted flow; info: (B, 4, H, W) raw MoL head; flow_gt: (B, 2, H, W).
        var_min, var_max: log-scale clamps (0 and 10 in the released configs).

    Returns:
        (B, 2, H, W): the NLL of the u and v errors.
    """
    if flow_pred.shape != flow_gt.shape or flow_pred.dim() != 4 or flow_pred.shape[1] != 2:
        raise UserError(f"mol_nll: flow_pred {tuple(flow_pred.shape)} and flow_gt {tuple(flow_gt.shape)} must both be (B,2,H,W)")
    if info.shape != (flow_pred.shape[0], 4, *flow_pred.shape[2:]):
        raise UserError(f"mol_nll: info must be (B,4,H,W) matching the flow, got {tuple(info.shape)}")
    weight_logits = info[:, :2]
    log_scales = torch.stack(
        [torch.clamp(info[:, 2], min=0.0, max=var_max), torch.clamp(info[:, 3], min=var_min, max=0.0)], dim=1
    )  # (B, component, H, W)
    abs_error = (flow_gt - flow_pred).abs()  # (B, coordinate, H, W)
    scaled_error = abs_error.unsqueeze(2) * torch.exp(-log_scales).unsqueeze(1)  # (B, coord, component, H, W)
    log_norm = weight_logits - math.log(2.0) - log_scales  # (B, component, H, W)
    log_likelihood = torch.logsumexp(log_norm.unsqueeze(1) - scaled_error, dim=2)
    return torch.logsumexp(weight_logits, dim=1, keepdim=True) - log_likelihood


def sequence_mol_loss(
    flows: list[torch.Tensor],
    infos: list[torch.Tensor],
    flow_gt: torch.Tensor,
    valid: torch.Tensor | None = None,
    gamma: float = 0.85,
    max_flow: float = 400.0,
    var_min: float = 0.0,
    var_max: float = 10.0,
) -> torch.Tensor:
    """SEA-RAFT's sequence loss: sum_i gamma^(N-1-i) * mean over valid pixels of `mol_nll(flows[i], infos[i])`.

    Args:
        flows, infos: the N per-iteration predictions (B,2,H,W) and MoL heads (B,4,H,W) (`FlowOutput`).
        flow_gt: (B, 2, H, W) ground truth; valid: (B, H, W) mask (1 = valid), default all pixels.
        gamma: iteration weight decay (0.85 in the released training configs).
        max_flow: ground-truth magnitudes at or above this are ignored.

    Returns:
        scalar loss tensor.
    """
    if len(flows) != len(infos) or not flows:
        raise UserError(f"sequence_mol_loss: need as many flows as infos (>0), got {len(flows)} and {len(infos)}")
    if valid is None:
        valid = torch.ones(flow_gt.shape[0], *flow_gt.shape[2:], device=flow_gt.device)
    if valid.shape != (flow_gt.shape[0], *flow_gt.shape[2:]):
        raise UserError(f"sequence_mol_loss: valid must be (B,H,W) = {(flow_gt.shape[0], *flow_gt.shape[2:])}, got {tuple(valid.shape)}")
    magnitude = torch.sum(flow_gt**2, dim=1).sqrt()
    valid = (valid >= 0.5) & (magnitude < max_flow)
    count = len(flows)
    total = flow_gt.new_zeros(())
    for index, (flow, info) in enumerate(zip(flows, infos)):
        nll = mol_nll(flow, info, flow_gt, var_min=var_min, var_max=var_max)
        mask = torch.isfinite(nll.detach()) & valid[:, None]
        mean_nll = torch.where(mask, nll, torch.zeros_like(nll)).sum() / mask.sum().clamp(min=1)
        total = total + gamma ** (count - index - 1) * mean_nll
    return total
