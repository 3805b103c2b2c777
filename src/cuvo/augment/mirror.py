"""Geometric mirroring (paper §III-B, n = 3, 4; docs/design.md §4).

A horizontal mirror of both images is what a camera with its x axis reflected would see: points map by
M = diag(-1, 1, 1), so the motion maps by conjugation `M T M` (t -> (-tx, ty, tz), r -> (rx, -ry, -rz)),
the principal point by `cx' = W-1-cx`, and the flow by `F'(W-1-x, y) = (-u, v)`. The vertical mirror is the
same with y. Exact: flips are pixel permutations, so nothing is interpolated.
"""

from __future__ import annotations

import torch

from cuvo.augment import functional as fn
from cuvo.augment._base import AnalogyTransform, as_batch, log_params, unbatch
from cuvo.augment.params import MirrorParams
from cuvo.data.sample import PairSample


def apply_mirror(sample: PairSample, params: MirrorParams) -> PairSample:
    """Mirror a (batched or unbatched) sample: images (stage 2) or flow + valid (stage 1), depth, dynamic
    mask, intrinsics, the intrinsics layer (flipped, matching channel negated) and the motion."""
    s, unbatched = as_batch(sample)
    axis = params.axis
    size = s.size
    flip = lambda x: None if x is None else fn.mirror_map(x, axis)  # noqa: E731
    out = s.replace(
        image0=flip(s.image0),
        image1=flip(s.image1),
        flow=None if s.flow is None else fn.mirror_flow(s.flow, axis),
        valid=flip(s.valid),
        depth0=flip(s.depth0),
        depth1=flip(s.depth1),
        dynamic=flip(s.dynamic),
        intrinsics=fn.mirror_intrinsics(s.intrinsics, size, axis),
        T_c0_c1=fn.mirror_motion(s.T_c0_c1, axis),
        intrinsics_layer=None if s.intrinsics_layer is None else fn.mirror_intrinsics_layer(s.intrinsics_layer, axis),
        meta=log_params(s.meta, params),
    )
    return unbatch(out, unbatched)


class Mirror(AnalogyTransform):
    """Mirror about one image axis (``"horizontal"``: left-right, ``"vertical"``: up-down)."""

    name = "mirror"

    def __init__(self, axis: str = "horizontal"):
        self.axis = MirrorParams(axis).axis

    def sample_params(self, generator: torch.Generator | None = None) -> MirrorParams:
        return MirrorParams(self.axis)

    def apply(self, sample: PairSample, params: MirrorParams) -> PairSample:
        return apply_mirror(sample, params)


class HorizontalMirror(Mirror):
    """Left-right mirror (the paper's horizontal mirroring, `T_3`)."""

    name = "hmirror"

    def __init__(self):
        super().__init__("horizontal")


class VerticalMirror(Mirror):
    """Up-down mirror (the paper's vertical mirroring, `T_4`; excluded from "Full")."""

    name = "vmirror"

    def __init__(self):
        super().__init__("vertical")
