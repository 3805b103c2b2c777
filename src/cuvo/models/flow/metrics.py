"""Optical-flow error metrics: end-point error and the KITTI 2015 Fl-all outlier rate.

Flows are (..., 2, H, W) (u, v first, docs/design.md §2) as torch tensors or numpy arrays; masks are (..., H, W),
1 = valid. Computed in float64.

KITTI Fl (devkit `flow_error`): a valid ground-truth pixel is an outlier when its end-point error is
> 3 px **and** > 5 % of the ground-truth flow magnitude; Fl-all = outliers / valid pixels (over all pixels;
the devkit's -bg/-fg split needs the object map).
"""

from __future__ import annotations

import numpy as np
import torch

from cuvo.errors import UserError


def _as_flow(x, name: str) -> torch.Tensor:
    tensor = torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x).detach()
    if tensor.dim() < 3 or tensor.shape[-3] != 2:
        raise UserError(f"flow metrics: {name} must be (...,2,H,W), got {tuple(tensor.shape)}")
    return tensor.to(device="cpu", dtype=torch.float64)


def _valid_mask(valid, gt: torch.Tensor) -> torch.Tensor:
    finite = torch.isfinite(gt).all(dim=-3)
    if valid is None:
        return finite
    mask = torch.as_tensor(np.asarray(valid) if not isinstance(valid, torch.Tensor) else valid).detach().cpu()
    if mask.shape != finite.shape:
        raise UserError(f"flow metrics: valid must be (...,H,W) = {tuple(finite.shape)}, got {tuple(mask.shape)}")
    return (mask.to(torch.float64) >= 0.5) & finite


def endpoint_error_map(flow_pred, flow_gt) -> torch.Tensor:
    """(..., 2, H, W) x 2 -> (..., H, W) float64 Euclidean distance between predicted and true flow."""
    pred, gt = _as_flow(flow_pred, "flow_pred"), _as_flow(flow_gt, "flow_gt")
    if pred.shape != gt.shape:
        raise UserError(f"flow metrics: flow_pred {tuple(pred.shape)} and flow_gt {tuple(gt.shape)} differ in shape")
    return torch.linalg.vector_norm(pred - gt, dim=-3)


def endpoint_error(flow_pred, flow_gt, valid=None) -> float:
    """Mean end-point error (px) over valid pixels (all finite ground-truth pixels when `valid` is None)."""
    return flow_metrics(flow_pred, flow_gt, valid)["epe"]


def kitti_fl_all(flow_pred, flow_gt, valid=None, abs_threshold: float = 3.0, rel_threshold: float = 0.05) -> float:
    """KITTI Fl-all in percent: share of valid pixels with EPE > 3 px and EPE > 5 % of |flow_gt|."""
    return flow_metrics(flow_pred, flow_gt, valid, abs_threshold, rel_threshold)["fl_all"]


def flow_metrics(flow_pred, flow_gt, valid=None, abs_threshold: float = 3.0, rel_threshold: float = 0.05) -> dict:
    """EPE and outlier rates over the valid pixels.

    Returns a dict: `epe` (px), `fl_all` (KITTI, %), `outlier_1px`, `outlier_3px`, `outlier_5px` (% of
    pixels with EPE > 1/3/5 px) and `n_valid`. With no valid pixel every rate is NaN.
    """
    epe = endpoint_error_map(flow_pred, flow_gt)
    gt = _as_flow(flow_gt, "flow_gt")
    mask = _valid_mask(valid, gt)
    count = int(mask.sum())
    if count == 0:
        nan = float("nan")
        return {"epe": nan, "fl_all": nan, "outlier_1px": nan, "outlier_3px": nan, "outlier_5px": nan, "n_valid": 0}
    magnitude = torch.linalg.vector_norm(gt, dim=-3)
    errors = epe[mask]
    outliers = (errors > abs_threshold) & (errors > rel_threshold * magnitude[mask])
    return {
        "epe": float(errors.mean()),
        "fl_all": 100.0 * float(outliers.sum()) / count,
        "outlier_1px": 100.0 * float((errors > 1).sum()) / count,
        "outlier_3px": 100.0 * float((errors > 3).sum()) / count,
        "outlier_5px": 100.0 * float((errors > 5).sum()) / count,
        "n_valid": count,
    }
