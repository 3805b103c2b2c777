"""Fine-tuning SEA-RAFT (CUVO keeps it frozen; this is for users who adapt it to their data).

The recipe of the official training script: AdamW (lr 4e-4 in the configs, weight decay 1e-5, eps 1e-8),
a linear one-cycle schedule (5 % warm-up), gradient-norm clipping at 1.0, and the per-iteration MoL loss
`sequence_mol_loss` with gamma = 0.85.
"""

from __future__ import annotations

import torch
from torch import nn

from cuvo.models.flow.loss import sequence_mol_loss
from cuvo.models.flow.metrics import endpoint_error


def make_optimizer(
    model: nn.Module, lr: float = 4e-4, weight_decay: float = 1e-5, epsilon: float = 1e-8, num_steps: int | None = None
):
    """AdamW over the trainable parameters and, when `num_steps` is given, the official linear one-cycle
    schedule (`OneCycleLR`, 5 % warm-up, over num_steps + 100 steps). Returns (optimizer, scheduler|None)."""
    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay, eps=epsilon)
    scheduler = None
    if num_steps is not None:
        scheduler = torch.optim.lr_scheduler.OneCycleLR(
            optimizer, lr, num_steps + 100, pct_start=0.05, cycle_momentum=False, anneal_strategy="linear"
        )
    return optimizer, scheduler


def set_batchnorm_eval(model: nn.Module) -> None:
    """Put every BatchNorm layer in eval mode (running statistics are used and not updated)."""
    for module in model.modules():
        if isinstance(module, nn.modules.batchnorm._BatchNorm):
            module.eval()


def train_step(
    model,
    optimizer: torch.optim.Optimizer,
    image1: torch.Tensor,
    image2: torch.Tensor,
    flow_gt: torch.Tensor,
    valid: torch.Tensor | None = None,
    iters: int | None = None,
    gamma: float | None = None,
    max_flow: float = 400.0,
    clip: float | None = 1.0,
    scheduler=None,
    freeze_batchnorm: bool = True,
) -> dict:
    """One optimisation step on a batch of pairs.

    Args:
        model: a `SEARAFT`; it is put in train mode (BatchNorm in eval mode when `freeze_batchnorm`).
        image1, image2: (B, 3, H, W) in [0, 255]; flow_gt: (B, 2, H, W); valid: (B, H, W) or None.
        iters: refinement iterations (default the model's); gamma: loss decay (default the config's 0.85).
        clip: max gradient norm (None = no clipping).

    Returns:
        {"loss": float, "epe": float (final prediction, before the step)}.
    """
    model.train()
    if freeze_batchnorm:
        set_batchnorm_eval(model)
    config = model.config
    output = model(image1, image2, iters=iters)
    loss = sequence_mol_loss(
        output.flows,
        output.infos,
        flow_gt,
        valid,
        gamma=config.gamma if gamma is None else gamma,
        max_flow=max_flow,
        var_min=config.var_min,
        var_max=config.var_max,
    )
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if clip is not None:
        nn.utils.clip_grad_norm_(model.parameters(), clip)
    optimizer.step()
    if scheduler is not None:
        scheduler.step()
    return {"loss": float(loss.detach()), "epe": endpoint_error(output.flow, flow_gt, valid)}
