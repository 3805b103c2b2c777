"""Training losses of CUVO (paper §III-C, Eq. 19–24; docs/design.md §5), as pure functions on the network encoding.

Poses are (B,6) `[T, R]` in the network encoding (`cuvo.models.pose.encoding`: NED axes divided by
`POSE_STD`; the translation std is the same on all three axes, so the direction of `T` is the direction of the
metric translation).

- `normalize_translation`: Eq. 19, `T / max(|T|, ε)` with the Euclidean norm per sample, ε = 1e-6.
- `pose_loss`: Eq. 20, `w_t·|T̂_norm − T_norm|_1 + w_r·|R̂ − R|_1` (L1 = sum over the three components), averaged
  over the batch. The paper writes the plain sum (`w_t = w_r = 1`, our default); TartanVO's released code
  averages the two terms (`w_t = w_r = 0.5`). Both weights are explicit arguments.
  `trans_distance="l2"` replaces the translation term by the Euclidean distance `|T̂_norm − T_norm|_2` (a
  deviation, off by default): on the unit sphere the L1 distance has a local minimum at the antipode
  (`|x−1| + |y| + |z|` with `x = −√(1−y²−z²)` is `2 − r²/2 + |y| + |z|`), where training on data whose
  translations share one direction (driving: always forward) gets stuck from a random start; the Euclidean
  distance `√(2 − 2cos θ)` grows with the angle θ everywhere.
- `analogous_loss`: Eq. 21–24, `L_total = λ0·L0 + Σ_n λn·L'_n` over the original view (index 0) and the n
  augmented views of the same batch; each view's prediction is compared to that view's own (transformed)
  ground truth.

Nothing here touches a model or an optimizer; the batched forward of the views is `cuvo.train.views`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

EPS = 1e-6
"""ε of Eq. 19."""
TRANS_DISTANCES = ("l1", "l2")
"""Distance of the normalised translations: "l1" (Eq. 20) or "l2" (Euclidean; no antipodal local minimum)."""


@dataclass
class PoseLoss:
    """The base loss of one view: `total = trans_weight·trans + rot_weight·rot` (scalars, batch means)."""

    total: torch.Tensor
    """() the weighted loss that is optimised."""
    trans: torch.Tensor
    """() batch mean of `|T̂_norm − T_norm|_1`."""
    rot: torch.Tensor
    """() batch mean of `|R̂ − R|_1`."""


@dataclass
class AnalogousLoss:
    """`total = Σ_v weights[v]·views[v].total` (Eq. 24), with the per-view terms kept for logging."""

    total: torch.Tensor
    """() the joint loss `λ0·L0 + Σ λn·L'_n`."""
    views: list[PoseLoss]
    """The base loss of each view, index 0 = the original batch (L0), 1..n = the augmented views (L'_n)."""
    weights: tuple[float, ...]
    """λ0, λ1, ..., λn as used."""


def _check_pose(x: torch.Tensor, name: str) -> None:
    if not isinstance(x, torch.Tensor) or x.ndim != 2 or x.shape[1] != 6:
        shape = tuple(x.shape) if isinstance(x, torch.Tensor) else type(x).__name__
        raise ValueError(f"{name} must be a (B,6) pose encoding, got {shape}")


def normalize_translation(translation: torch.Tensor, eps: float = EPS) -> torch.Tensor:
    """Eq. 19: (...,3) -> (...,3) `T / max(|T|, eps)` (|·| the Euclidean norm of each row).

    The guard keeps a zero (or near-zero) translation finite: it is divided by ε instead of its own length,
    so a standing camera maps to (almost) zero rather than NaN.
    """
    if translation.shape[-1] != 3:
        raise ValueError(f"translation must be (...,3), got {tuple(translation.shape)}")
    norm = torch.linalg.vector_norm(translation, dim=-1, keepdim=True)
    return translation / norm.clamp_min(eps)


def pose_loss_per_sample(pred: torch.Tensor, target: torch.Tensor, eps: float = EPS,
                         trans_distance: str = "l1") -> tuple[torch.Tensor, torch.Tensor]:
    """The two terms of Eq. 20 per sample: (B,6), (B,6) -> (trans (B,), rot (B,)).

    `trans = |T̂/max(|T̂|,ε) − T/max(|T|,ε)|_1` (`_2` with `trans_distance="l2"`), `rot = |R̂ − R|_1`; computed in float32 at least (the loss is
    kept out of reduced precision even when the network ran under bf16 autocast).
    """
    _check_pose(pred, "pred")
    _check_pose(target, "target")
    if pred.shape != target.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} differ in shape")
    dtype = torch.promote_types(torch.promote_types(pred.dtype, target.dtype), torch.float32)
    pred = pred.to(dtype)
    target = target.to(device=pred.device, dtype=dtype)
    if trans_distance not in TRANS_DISTANCES:
        raise ValueError(f"trans_distance must be one of {TRANS_DISTANCES}, got {trans_distance!r}")
    diff = normalize_translation(pred[:, :3], eps) - normalize_translation(target[:, :3], eps)
    if trans_distance == "l1":
        trans = diff.abs().sum(dim=1)
    else:  # the clamp keeps the gradient finite where prediction and target coincide
        trans = diff.square().sum(dim=1).clamp_min(1e-12).sqrt()
    rot = (pred[:, 3:] - target[:, 3:]).abs().sum(dim=1)
    return trans, rot


def _weighted_mean(values: torch.Tensor, sample_weight: torch.Tensor | None) -> torch.Tensor:
    if sample_weight is None:
        return values.mean()
    w = sample_weight.to(device=values.device, dtype=values.dtype).reshape(values.shape)
    # a batch whose samples are all excluded gives 0 (and zero gradients), never NaN
    return (values * w).sum() / w.sum().clamp_min(1e-12)


def pose_loss(pred: torch.Tensor, target: torch.Tensor, eps: float = EPS, trans_weight: float = 1.0,
              rot_weight: float = 1.0, sample_weight: torch.Tensor | None = None,
              trans_distance: str = "l1") -> PoseLoss:
    """Eq. 20 averaged over the batch: `trans_weight·|T̂_norm − T_norm|_1 + rot_weight·|R̂ − R|_1`.

    Args:
        pred, target: (B,6) network encodings `[T, R]`.
        eps: ε of the translation normalisation (Eq. 19).
        trans_weight, rot_weight: weights of the two terms (paper: 1 and 1).
        sample_weight: optional (B,) weights (e.g. 0 for a sample flagged as bad data); the batch mean becomes
            a weighted mean. None = plain mean.
        trans_distance: "l1" (Eq. 20) or "l2" (see the module docstring).
    """
    trans, rot = pose_loss_per_sample(pred, target, eps, trans_distance)
    trans_m = _weighted_mean(trans, sample_weight)
    rot_m = _weighted_mean(rot, sample_weight)
    return PoseLoss(total=trans_weight * trans_m + rot_weight * rot_m, trans=trans_m, rot=rot_m)


def analogous_loss(preds: Sequence[torch.Tensor], targets: Sequence[torch.Tensor], weights: Sequence[float],
                   eps: float = EPS, trans_weight: float = 1.0, rot_weight: float = 1.0,
                   sample_weight: torch.Tensor | None = None, trans_distance: str = "l1") -> AnalogousLoss:
    """Eq. 21–24: `λ0·L(P̂, P) + Σ_{n≥1} λn·L(P̂ⁿ, Pⁿ)` over 1 + n views of one batch.

    Args:
        preds: per view, (B_v,6) predictions of the shared network on that view (index 0 = original).
        targets: per view, (B_v,6) that view's ground truth (the transformed motion, in the encoding).
        weights: λ0, λ1, ..., λn (one per view).
        sample_weight: optional (B,) weights shared by every view (a bad sample is bad in all its views).
    With a single view and λ0 = 1 this is exactly `pose_loss` (plain training without the analogous loss).
    """
    if len(preds) != len(targets) or len(preds) != len(weights):
        raise ValueError(f"need one prediction, target and weight per view, got {len(preds)}, {len(targets)}, "
                         f"{len(weights)}")
    if not preds:
        raise ValueError("analogous_loss needs at least one view")
    views = [pose_loss(p, t, eps, trans_weight, rot_weight, sample_weight, trans_distance)
             for p, t in zip(preds, targets)]
    total = sum(float(w) * v.total for w, v in zip(weights, views))
    return AnalogousLoss(total=total, views=views, weights=tuple(float(w) for w in weights))


def translation_direction_error_deg(pred: torch.Tensor, target: torch.Tensor, eps: float = EPS) -> torch.Tensor:
    """(B,6), (B,6) encodings -> (B,) angle in degrees between the predicted and true translation directions
    (a metric of validation, scale-free like the loss). A zero-length vector counts as 90° off."""
    a = normalize_translation(pred[:, :3].double(), eps)
    b = normalize_translation(target[:, :3].double(), eps)
    cos = (a * b).sum(-1)
    bad = (torch.linalg.vector_norm(pred[:, :3].double(), dim=-1) < eps) | (
        torch.linalg.vector_norm(target[:, :3].double(), dim=-1) < eps)
    cos = torch.where(bad, torch.zeros_like(cos), cos)
    return torch.rad2deg(torch.arccos(cos.clamp(-1.0, 1.0)))


__all__ = [
    "EPS", "TRANS_DISTANCES", "PoseLoss", "AnalogousLoss", "normalize_translation", "pose_loss_per_sample", "pose_loss",
    "analogous_loss", "translation_direction_error_deg",
]
