"""Augmentation strategies by name, and the views builder of the analogous loss (paper §III-C, Fig. 7).

| name | transforms |
|---|---|
| ``none`` | — |
| ``reversal`` | temporal reversal |
| ``hmirror`` | horizontal mirror |
| ``vmirror`` | vertical mirror |
| ``rotation`` | rotation (uniform [0°, 360°), or a fixed angle list) |
| ``full`` | reversal + horizontal mirror + rotation (the paper's "Full"; vertical mirror excluded) |

`Strategy.views(sample, generator)` returns `[original, view_1, ..., view_n]`, one view per transform, as the
analogous loss wants (`L_total = λ0 L0 + Σ λn L'_n`). `Strategy.chain(sample, generator, p)` instead applies
the transforms in sequence, each with probability `p`, to make one augmented sample.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from cuvo.augment._base import AnalogyTransform
from cuvo.augment.mirror import HorizontalMirror, Mirror, VerticalMirror, apply_mirror
from cuvo.augment.params import MirrorParams, Params, ReversalParams, RotationParams, params_from_dict
from cuvo.augment.reversal import TemporalReversal, apply_reversal
from cuvo.augment.rotation import Rotation, apply_rotation
from cuvo.data.sample import PairSample
from cuvo.errors import UserError

STRATEGY_TRANSFORMS: dict[str, tuple[str, ...]] = {
    "none": (),
    "reversal": ("reversal",),
    "hmirror": ("hmirror",),
    "vmirror": ("vmirror",),
    "rotation": ("rotation",),
    "full": ("reversal", "hmirror", "rotation"),
}
"""Strategy -> its transforms, in view order (view 0, the original, is not listed): the one table of strategies."""

STRATEGY_NAMES = tuple(STRATEGY_TRANSFORMS)
"""The strategy names."""

TRANSFORM_NAMES = ("reversal", "hmirror", "vmirror", "rotation")
"""The analogy transforms, by the names the strategies and the loss weights (`augment.weights`) use."""


def make_transforms(
    name: str,
    *,
    reversal_mode: str = "exact",
    rotation_angles: Sequence[float] | None = None,
    rotation_range: tuple[float, float] = (0.0, 360.0),
    out_size: tuple[int, int] | None = None,
    **rotation_options,
) -> list[AnalogyTransform]:
    """The transform list of a named strategy (`STRATEGY_TRANSFORMS`).

    Args:
        reversal_mode: ``"exact"`` or ``"paper"``.
        rotation_angles: fixed angles in degrees (None = uniform over `rotation_range` degrees).
        out_size: rotation output (H, W) (None = the input size).
        rotation_options: further `Rotation` options (center, crop, anisotropic, flow_edge_px, depth_edge).
    """
    build = {
        "reversal": lambda: TemporalReversal(reversal_mode),
        "hmirror": HorizontalMirror,
        "vmirror": VerticalMirror,
        "rotation": lambda: Rotation(rotation_angles, rotation_range, out_size=out_size, **rotation_options),
    }
    if name not in STRATEGY_TRANSFORMS:
        raise UserError(f"unknown augmentation strategy {name!r}; choose one of {', '.join(STRATEGY_NAMES)}")
    return [build[transform]() for transform in STRATEGY_TRANSFORMS[name]]


class Strategy:
    """A named list of analogy transforms."""

    def __init__(self, name: str = "full", transforms: Sequence[AnalogyTransform] | None = None, **options):
        self.name = name
        self.transforms = list(make_transforms(name, **options) if transforms is None else transforms)

    def __len__(self) -> int:
        return len(self.transforms)

    def sample_params(self, generator: torch.Generator | None = None) -> list[Params]:
        """One parameter record per transform, drawn in order from `generator`."""
        return [t.sample_params(generator) for t in self.transforms]

    def views(self, sample: PairSample, generator: torch.Generator | None = None) -> list[PairSample]:
        """`[sample, t_1(sample), ..., t_n(sample)]`: the original and one augmented version per transform."""
        return [sample] + [t.apply(sample, p) for t, p in zip(self.transforms, self.sample_params(generator))]

    def chain(self, sample: PairSample, generator: torch.Generator | None = None, p: float = 1.0) -> PairSample:
        """Apply the transforms in sequence, each with probability `p` (drawn from `generator`)."""
        out = sample
        for t in self.transforms:
            if p >= 1.0 or float(torch.rand(1, generator=generator)) < p:
                out = t(out, generator)
        return out

    def __repr__(self) -> str:
        return f"Strategy({self.name!r}, {self.transforms!r})"


def build_views(
    sample: PairSample, strategy: str | Strategy = "full", generator: torch.Generator | None = None, **options
) -> list[PairSample]:
    """The original sample and its n augmented versions for the analogous loss (`Strategy.views`)."""
    strat = strategy if isinstance(strategy, Strategy) else Strategy(strategy, **options)
    return strat.views(sample, generator)


def apply_params(sample: PairSample, params: Params | dict) -> PairSample:
    """Apply one parameter record (a dataclass or its logged dict) — replay of a logged draw."""
    if isinstance(params, dict):
        params = params_from_dict(params)
    if isinstance(params, ReversalParams):
        return apply_reversal(sample, params)
    if isinstance(params, MirrorParams):
        return apply_mirror(sample, params)
    if isinstance(params, RotationParams):
        return apply_rotation(sample, params)
    raise UserError(f"not an augmentation parameter record: {type(params).__name__}")


def replay(sample: PairSample, records: Sequence[Params | dict] | Params | dict) -> PairSample:
    """Apply logged records in order (e.g. `augmented.meta["augment"]`) to the original sample."""
    if isinstance(records, (dict, ReversalParams, MirrorParams, RotationParams)):
        records = [records]
    out = sample
    for record in records:
        out = apply_params(out, record)
    return out


__all__ = ["STRATEGY_NAMES", "STRATEGY_TRANSFORMS", "TRANSFORM_NAMES", "Mirror", "Strategy", "apply_params", "build_views", "make_transforms", "replay"]
