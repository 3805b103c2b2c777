"""Temporal reversal (paper §III-B, n = 1; docs/design.md §4): swap the two frames.

- ``mode="exact"``: motion `T⁻¹`; backward flow on frame 1's grid, from depth of frame 1 when the sample has
  it (`rigid_flow(depth1, T⁻¹, K)`, occlusion-tested against depth 0), otherwise by splatting the forward flow
  (`splat.invert_flow_splat`, holes and collisions masked). Pixels marked dynamic are carried to frame 1 by
  splatting; there the splatted flow replaces the rigid one (a moving object's flow is not rigid).
- ``mode="paper"``: the paper's `T_1 = -I_6` on the 6-vector (= `[Rᵀ, -t]`) and `M_1 = -I_2` on the flow,
  left in place on frame 0's grid (valid and dynamic masks unchanged): a first-order approximation.

Images, depth maps swap in both modes; intrinsics (and so the intrinsics layer) are unchanged.
"""

from __future__ import annotations

import torch

from cuvo.augment import functional as fn
from cuvo.augment._base import AnalogyTransform, as_batch, log_params, unbatch
from cuvo.augment.params import ReversalParams
from cuvo.data.sample import PairSample
from cuvo.errors import UserError


def apply_reversal(sample: PairSample, params: ReversalParams) -> PairSample:
    """Reverse a (batched or unbatched) sample in time."""
    s, unbatched = as_batch(sample)
    changes = dict(
        image0=s.image1,
        image1=s.image0,
        depth0=s.depth1,
        depth1=s.depth0,
        T_c0_c1=fn.reverse_motion(s.T_c0_c1, params.mode),
        meta=log_params(s.meta, params),
    )
    if params.mode == "paper":
        if s.flow is not None:
            changes["flow"] = fn.reverse_flow_paper(s.flow)
    else:
        changes.update(_exact_flow(s, params))
    return unbatch(s.replace(**changes), unbatched)


def _exact_flow(s: PairSample, p: ReversalParams) -> dict:
    """Backward flow, its valid mask and the dynamic mask of frame 1, for exact reversal."""
    if s.flow is None:
        if s.dynamic is not None:
            # without flow there is no way to carry the dynamic mask to frame 1
            return {"dynamic": None}
        return {}
    method = p.backward_flow
    if method == "auto":
        method = "depth" if s.depth1 is not None else "splat"
    if method == "depth" and s.depth1 is None:
        raise UserError("exact reversal with backward_flow='depth' needs depth1 in the sample")
    out: dict = {}
    dynamic1 = None
    if s.dynamic is not None:
        dynamic1 = fn.splat_mask(s.dynamic, s.flow, s.valid, s.depth0, p.occlusion_tolerance)
        out["dynamic"] = dynamic1
    need_splat = method == "splat" or (dynamic1 is not None and bool(dynamic1.any()))
    if need_splat:
        flow_s, valid_s = fn.invert_flow_splat(
            s.flow, s.valid, s.depth0, min_weight=p.min_weight, depth_tolerance=p.occlusion_tolerance,
            conflict_px=p.conflict_px,
        )
    if method == "depth":
        flow_b, valid_b = fn.backward_flow_from_depth(
            s.depth1.to(torch.float64), s.T_c0_c1, s.intrinsics,
            None if s.depth0 is None else s.depth0.to(torch.float64), p.occlusion_tolerance,
        )
        flow_b = flow_b.to(s.flow.dtype)
        if need_splat:
            flow_b = torch.where(dynamic1.unsqueeze(1), flow_s, flow_b)
            valid_b = torch.where(dynamic1, valid_s, valid_b)
    else:
        flow_b, valid_b = flow_s, valid_s
    out["flow"] = flow_b
    out["valid"] = valid_b
    return out


class TemporalReversal(AnalogyTransform):
    """Swap the frames; `mode` ``"exact"`` (default) or ``"paper"``. No randomness: every draw is the same record."""

    name = "reversal"

    def __init__(self, mode: str = "exact", backward_flow: str = "auto", occlusion_tolerance: float = 0.03,
                 min_weight: float = 0.1, conflict_px: float = 0.5):
        self._params = ReversalParams(mode, backward_flow, occlusion_tolerance, min_weight, conflict_px)
        self.mode = mode

    def sample_params(self, generator: torch.Generator | None = None) -> ReversalParams:
        return self._params

    def apply(self, sample: PairSample, params: ReversalParams) -> PairSample:
        return apply_reversal(sample, params)
