"""CUVO's fusion of global and local pose (paper Eq. 6): `T = α_g T_g + α_l T_l`, `R = α_g R_g + α_l R_l`."""

from __future__ import annotations

import torch


def fuse_poses(pose_global: torch.Tensor, pose_local: torch.Tensor, alpha_global: float = 0.5,
               alpha_local: float = 0.5) -> torch.Tensor:
    """(B,6) global and (B,6) local pose (network encoding) -> (B,6) `α_g·global + α_l·local`."""
    if pose_global.shape != pose_local.shape:
        raise ValueError(f"global {tuple(pose_global.shape)} and local {tuple(pose_local.shape)} pose differ in shape")
    return alpha_global * pose_global + alpha_local * pose_local
