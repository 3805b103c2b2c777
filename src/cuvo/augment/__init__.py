"""Analogy augmentation (paper §III-B, docs/design.md §4): pose-aware transforms of training pairs.

Every image (or ground-truth flow) transform comes with the camera-motion transform that keeps the pair valid:

    from cuvo.augment import Strategy
    g = torch.Generator().manual_seed(0)
    views = Strategy("full").views(sample, g)      # [original, reversed, h-mirrored, rotated]

- `functional`: the plain-tensor core (`reverse_motion`, `mirror_motion`, `rotate_motion`, `mirror_flow`,
  `mirror_intrinsics`, resampling, backward flow from depth);
- `TemporalReversal` (exact / paper), `HorizontalMirror`, `VerticalMirror`, `Rotation` (largest inscribed
  rectangle crop): `sample_params(generator)` + deterministic `apply(sample, params)`;
- `Strategy` / `build_views` / `replay`; `paper_matrices`: the paper's NED `T_1..T_4`.
"""

from cuvo.augment import functional, paper_matrices
from cuvo.augment._base import AnalogyTransform
from cuvo.augment.functional import (
    mirror_flow,
    mirror_intrinsics,
    mirror_motion,
    reverse_motion,
    rotate_motion,
)
from cuvo.augment.mirror import HorizontalMirror, Mirror, VerticalMirror, apply_mirror
from cuvo.augment.params import (
    MirrorParams,
    ReversalParams,
    RotationParams,
    params_from_dict,
    params_to_dict,
)
from cuvo.augment.reversal import TemporalReversal, apply_reversal
from cuvo.augment.rotation import RotationGeometry, Rotation, apply_rotation, largest_inscribed_rect, rotation_affine
from cuvo.augment.splat import invert_flow_splat
from cuvo.augment.strategies import STRATEGY_NAMES, Strategy, apply_params, build_views, make_transforms, replay

__all__ = [
    "STRATEGY_NAMES",
    "AnalogyTransform",
    "HorizontalMirror",
    "Mirror",
    "MirrorParams",
    "ReversalParams",
    "Rotation",
    "RotationGeometry",
    "RotationParams",
    "Strategy",
    "TemporalReversal",
    "VerticalMirror",
    "apply_mirror",
    "apply_params",
    "apply_reversal",
    "apply_rotation",
    "build_views",
    "functional",
    "invert_flow_splat",
    "largest_inscribed_rect",
    "make_transforms",
    "mirror_flow",
    "mirror_intrinsics",
    "mirror_motion",
    "paper_matrices",
    "params_from_dict",
    "params_to_dict",
    "replay",
    "reverse_motion",
    "rotate_motion",
    "rotation_affine",
]
