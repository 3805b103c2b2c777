"""Sampled parameter records of the analogy transforms: one frozen dataclass per transform.

A record holds everything `apply` needs, so a draw can be logged (`params_to_dict`, plain JSON/YAML types) and
replayed later (`params_from_dict` + the transform's `apply`, or `cuvo.augment.replay`). Records are produced
by each transform's `sample_params(generator)` from an explicit `torch.Generator`; the apply step is
deterministic.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Union

from cuvo.errors import UserError

REVERSAL_MODES = ("exact", "paper")
BACKWARD_FLOW_METHODS = ("auto", "depth", "splat")
MIRROR_AXES = ("horizontal", "vertical")
ANISOTROPIC_POLICIES = ("error", "resample")


@dataclass(frozen=True)
class ReversalParams:
    """Temporal reversal: swap the frames.

    Attributes:
        mode: ``"exact"`` (motion `T⁻¹`, true backward flow) or ``"paper"`` (negate the 6-vector and the flow
            in place, the paper's `T_1 = -I_6`, `M_1 = -I_2`: a first-order approximation).
        backward_flow: exact mode only. ``"auto"``: from depth of frame 1 when the sample has it, else by
            splatting the forward flow; ``"depth"`` / ``"splat"`` force one method.
        occlusion_tolerance: relative depth margin of the z-tests (depth path: is the backward target
            occluded in frame 0; splat path: which sources are the front surface).
        min_weight: splat path: targets receiving less total bilinear weight than this are holes (invalid).
        conflict_px: splat path: targets whose contributions disagree by more than this (weighted standard
            deviation, pixels) are marked invalid.
    """

    mode: str = "exact"
    backward_flow: str = "auto"
    occlusion_tolerance: float = 0.03
    min_weight: float = 0.1
    conflict_px: float = 0.5

    name = "reversal"

    def __post_init__(self):
        if self.mode not in REVERSAL_MODES:
            raise UserError(f"reversal mode must be one of {REVERSAL_MODES}, got {self.mode!r}")
        if self.backward_flow not in BACKWARD_FLOW_METHODS:
            raise UserError(f"backward_flow must be one of {BACKWARD_FLOW_METHODS}, got {self.backward_flow!r}")


@dataclass(frozen=True)
class MirrorParams:
    """Geometric mirroring about the vertical image axis (``"horizontal"``: u -> W-1-u) or the horizontal one
    (``"vertical"``: v -> H-1-v)."""

    axis: str = "horizontal"

    name = "mirror"

    def __post_init__(self):
        if self.axis not in MIRROR_AXES:
            raise UserError(f"mirror axis must be one of {MIRROR_AXES}, got {self.axis!r}")


@dataclass(frozen=True)
class RotationParams:
    """Rotation of both frames by `theta` about `center`, then (with `crop`) the largest axis-aligned
    rectangle of the output aspect ratio inside the rotated image, resized to `out_size` — one affine map.

    Attributes:
        theta: radians; positive turns the picture counter-clockwise as displayed (image y axis down).
        center: ``"image"`` (the image centre ((W-1)/2, (H-1)/2)), ``"principal"`` (cx, cy) or a pixel
            ``(x, y)``.
        crop: True: crop the largest inscribed rectangle and resize to `out_size`. False: keep the input grid
            (no crop, no resize; pixels whose source lies outside the input are invalid / zero) — used for
            identities and figures.
        out_size: (H, W) of the output; None = the input size. Must be None (or the input size) without crop.
        anisotropic: fx != fy: ``"error"`` (default, raise) or ``"resample"`` (fold a y-scaling by fx/fy into
            the same affine so the output camera has square pixels).
        flow_edge_px: a 2x2 source block in which bilinear interpolation of the flow would err by more than
            this (output pixels; estimated from second differences: jumps, creases, thin structures, strong
            curvature — see `functional.motion_boundary_blocks`) is not interpolated: the output takes the
            nearest pixel instead.
        depth_edge: the same test on inverse depth, relative to its value (5 %): silhouettes whose flow jump
            is too small to see in the flow; depth 0's flags gate the flow too.
        edge_policy: ``"invalid"`` (default): output flow pixels in such blocks keep the nearest value but are
            marked invalid (which surface the new pixel's ray meets is unknown); ``"nearest"``: they stay valid.
    """

    theta: float = 0.0
    center: Union[str, tuple[float, float]] = "image"
    crop: bool = True
    out_size: Union[tuple[int, int], None] = None
    anisotropic: str = "error"
    flow_edge_px: float = 0.05
    depth_edge: float = 0.05
    edge_policy: str = "invalid"

    name = "rotation"

    def __post_init__(self):
        if not math.isfinite(self.theta):
            raise UserError(f"rotation angle must be finite, got {self.theta}")
        if isinstance(self.center, str):
            if self.center not in ("image", "principal"):
                raise UserError(f"rotation center must be 'image', 'principal' or (x, y), got {self.center!r}")
        else:
            object.__setattr__(self, "center", tuple(float(c) for c in self.center))
            if len(self.center) != 2:
                raise UserError(f"rotation center must be (x, y), got {self.center}")
        if self.out_size is not None:
            object.__setattr__(self, "out_size", tuple(int(s) for s in self.out_size))
            if len(self.out_size) != 2 or min(self.out_size) < 1:
                raise UserError(f"out_size must be (H, W) with positive sizes, got {self.out_size}")
        if self.edge_policy not in ("invalid", "nearest"):
            raise UserError(f"edge_policy must be 'invalid' or 'nearest', got {self.edge_policy!r}")
        if self.anisotropic not in ANISOTROPIC_POLICIES:
            raise UserError(f"anisotropic must be one of {ANISOTROPIC_POLICIES}, got {self.anisotropic!r}")

    @property
    def degrees(self) -> float:
        return math.degrees(self.theta)


Params = Union[ReversalParams, MirrorParams, RotationParams]
_BY_NAME = {cls.name: cls for cls in (ReversalParams, MirrorParams, RotationParams)}


def params_to_dict(params: Params) -> dict[str, Any]:
    """A record as plain types: ``{"name": ..., field: value, ...}`` (tuples become lists)."""
    out: dict[str, Any] = {"name": params.name}
    for key, value in asdict(params).items():
        out[key] = list(value) if isinstance(value, tuple) else value
    return out


def params_from_dict(record: dict[str, Any]) -> Params:
    """Inverse of `params_to_dict`."""
    record = dict(record)
    name = record.pop("name", None)
    if name not in _BY_NAME:
        raise UserError(f"unknown augmentation record name {name!r}; expected one of {sorted(_BY_NAME)}")
    cls = _BY_NAME[name]
    known = {f.name for f in fields(cls)}
    unknown = set(record) - known
    if unknown:
        raise UserError(f"unknown fields {sorted(unknown)} in a {name} record")
    for key in ("center", "out_size"):
        if isinstance(record.get(key), list):
            record[key] = tuple(record[key])
    return cls(**record)
