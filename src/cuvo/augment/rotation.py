"""Rotation with the largest-inscribed-rectangle crop (paper §III-B, n = 2; docs/design.md §4).

Both images are turned by theta about a centre (the picture counter-clockwise as displayed for theta > 0),
the largest axis-aligned rectangle of the output aspect ratio inside the turned image is cropped and resized
to the output size — all one affine map `A` (input pixel -> output pixel), so each image is resampled once.

Geometry: with square pixels (fx = fy = f), turning the picture about any centre c is what a camera rolled
about its optical axis sees: a pixel p = f n + pp (n = normalised ray) maps to c + P(p - c) = f P n + pp_c,
so the new camera has rays n' = P n (points X' = Q X, Q = [[P, 0], [0, 1]]), focal f and principal point
pp_c = c + P(pp - c); crop and resize scale the focal and move the principal point like any pixel. The
motion is conjugated by the roll, `Q T Qᵀ`. With fx != fy the turned picture is not a pinhole image:
`anisotropic="error"` (default) raises; `"resample"` folds a y-scaling by fx/fy into the same affine first.

Fields: flow vectors are mapped by the linear part of `A` and the field resampled bilinearly over valid
pixels, taking the nearest pixel inside 2x2 blocks where interpolation would err by more than
`flow_edge_px` (motion boundaries, creases, thin structures; `functional.motion_boundary_blocks`), so values
are never averaged across an edge, and (by default) marking those pixels invalid, since which surface the new
pixel's ray meets is unknown there; pixels whose source lies outside the input, or whose target leaves the
output image, are invalid. Depth is resampled the same way through inverse depth (the roll does not change z). The intrinsics layer is rebuilt from the new intrinsics with
TartanVO's construction at the output size (`functional.tartanvo_layer`): the rotated crop is treated as the
camera's original image, which is what the layer of such an image would be at inference time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from cuvo.augment import functional as fn
from cuvo.augment._base import AnalogyTransform, as_batch, log_params, unbatch
from cuvo.augment.params import RotationParams
from cuvo.data.sample import PairSample
from cuvo.errors import UserError

ANISOTROPY_TOLERANCE = 1e-6
"""Relative |fx - fy| / fx above which a camera counts as having non-square pixels."""


def largest_inscribed_rect(width: float, height: float, theta: float, aspect: float) -> tuple[float, float]:
    """Size (w, h) of the largest axis-aligned rectangle with `w / h = aspect` inside a `width` x `height`
    rectangle turned by `theta` (radians) about its centre; the rectangle is centred on that centre.

    The turned rectangle is convex and centrally symmetric, so the best rectangle of a given aspect can be
    taken centred (average it with its point reflection). Its corners (±aspect·h/2, ±h/2) turned back must lie
    in the original: `h/2 · (aspect|cos| + |sin|) <= width/2` and `h/2 · (aspect|sin| + |cos|) <= height/2`.
    """
    if width <= 0 or height <= 0 or aspect <= 0:
        raise UserError(f"largest_inscribed_rect needs positive sizes and aspect, got {width}, {height}, {aspect}")
    c, s = abs(math.cos(theta)), abs(math.sin(theta))
    h = min(width / (aspect * c + s), height / (aspect * s + c))
    return aspect * h, h


@dataclass(frozen=True)
class RotationGeometry:
    """The resolved pixel map of one rotation.

    Attributes:
        A: (2,3) float64, input pixel -> output pixel.
        in_size, out_size: (H, W).
        scale: output pixels per (pre-scaled) input pixel.
        center: (x, y) rotation centre in input pixels.
        rect: (x0, y0, x1, y1) of the crop in the turned input's pixel frame (continuous, pixel-edge coords).
    """

    A: torch.Tensor
    in_size: tuple[int, int]
    out_size: tuple[int, int]
    theta: float
    scale: float
    center: tuple[float, float]
    rect: tuple[float, float, float, float]


def rotation_affine(
    size: tuple[int, int],
    theta: float,
    out_size: tuple[int, int] | None = None,
    center="image",
    crop: bool = True,
    intrinsics: torch.Tensor | None = None,
    anisotropic: str = "error",
) -> RotationGeometry:
    """Build the combined rotate (+ crop + resize) affine map for images of `size` (H, W).

    Args:
        theta: radians, picture counter-clockwise as displayed for theta > 0.
        out_size: output (H, W); None = `size`. With `crop=False` it must be None or `size`.
        center: ``"image"``, ``"principal"`` (needs `intrinsics`) or an (x, y) pixel.
        crop: crop the largest inscribed rectangle of the output aspect ratio and resize it to `out_size`;
            False keeps the input grid (scale 1, corners become invalid).
        intrinsics: (4,) `fx, fy, cx, cy`; checked for square pixels.
        anisotropic: ``"error"`` or ``"resample"`` for fx != fy (see the module docstring).
    """
    H, W = size
    Ho, Wo = size if out_size is None else out_size
    if not crop and (Ho, Wo) != (H, W):
        raise UserError(f"rotation without crop keeps the input size {size}; got out_size {out_size}")
    d = 1.0
    K = None
    if intrinsics is not None:
        K = [float(x) for x in torch.as_tensor(intrinsics).reshape(-1).tolist()]
        fx, fy = K[0], K[1]
        if abs(fx - fy) > ANISOTROPY_TOLERANCE * fx:
            if anisotropic == "error":
                raise UserError(
                    f"rotation needs square pixels (fx = fy), got fx={fx:.6g}, fy={fy:.6g}: a rotated image of "
                    "this camera is not a pinhole image; pass anisotropic='resample' to rescale y by fx/fy first"
                )
            if anisotropic != "resample":
                raise UserError(f"anisotropic must be 'error' or 'resample', got {anisotropic!r}")
            d = fx / fy
    if isinstance(center, str):
        if center == "image":
            c = ((W - 1) / 2, (H - 1) / 2)
        elif center == "principal":
            if K is None:
                raise UserError("rotation center 'principal' needs the intrinsics")
            c = (K[2], K[3])
        else:
            raise UserError(f"rotation center must be 'image', 'principal' or (x, y), got {center!r}")
    else:
        c = (float(center[0]), float(center[1]))
    cos, sin = math.cos(theta), math.sin(theta)
    # P D with P = [[cos, sin], [-sin, cos]], D = diag(1, d); p2 = c + P D (p - c) is the turned picture
    l00, l01, l10, l11 = cos, sin * d, -sin, cos * d
    cx, cy = c
    if crop:
        mx, my = (W - 1) / 2 - cx, (H - 1) / 2 - cy
        mid2 = (cx + l00 * mx + l01 * my, cy + l10 * mx + l11 * my)  # centre of the turned support
        rw, rh = largest_inscribed_rect(W, H * d, theta, Wo / Ho)
        x0, y0 = mid2[0] - rw / 2, mid2[1] - rh / 2
        scale = Wo / rw
        rect = (x0, y0, x0 + rw, y0 + rh)
    else:
        scale, x0, y0 = 1.0, -0.5, -0.5
        rect = (-0.5, -0.5, W - 0.5, H - 0.5)
    # output pixel i covers [x0 + i/scale, x0 + (i+1)/scale]: p_out = scale (p2 - (x0, y0)) - 0.5
    bx = scale * (cx - (l00 * cx + l01 * cy) - x0) - 0.5
    by = scale * (cy - (l10 * cx + l11 * cy) - y0) - 0.5
    A = torch.tensor([[scale * l00, scale * l01, bx], [scale * l10, scale * l11, by]], dtype=torch.float64)
    return RotationGeometry(A, (H, W), (Ho, Wo), float(theta), float(scale), c, rect)


def apply_rotation(sample: PairSample, params: RotationParams) -> PairSample:
    """Rotate a (batched or unbatched) sample: one affine map per item (the items may have different
    intrinsics), the same parameters for all items of a batch."""
    s, unbatched = as_batch(sample)
    B = s.T_c0_c1.shape[0]
    size = s.size
    geoms = [
        rotation_affine(size, params.theta, params.out_size, params.center, params.crop, s.intrinsics[b],
                        params.anisotropic)
        for b in range(B)
    ]
    A = torch.stack([g.A for g in geoms])
    out_size = geoms[0].out_size
    K_new = fn.affine_intrinsics(s.intrinsics.to(torch.float64), A).to(s.intrinsics.dtype)
    changes: dict = dict(
        intrinsics=K_new,
        T_c0_c1=fn.rotate_motion(s.T_c0_c1, params.theta),
        meta=log_params(s.meta, params),
    )
    has_fields = any(getattr(s, n) is not None for n in ("flow", "depth0", "depth1", "dynamic"))
    sampler = fn.FieldSampler(A, size, out_size, B) if has_fields or not params.crop else None
    support = None if params.crop else sampler.support
    if s.image0 is not None:
        names = ["image0"] + (["image1"] if s.image1 is not None else [])
        warped = fn.warp_images([getattr(s, n) for n in names], A, out_size, fill="border" if params.crop else "zeros")
        for name, image in zip(names, warped):
            if support is not None:
                image = image * support.unsqueeze(1).to(image.dtype)
            changes[name] = image.to(getattr(s, name).dtype)
    edges0 = None
    depth_ok0 = None
    if s.depth0 is not None:
        depth_ok0 = torch.isfinite(s.depth0) & (s.depth0 > 0)
        inv = torch.where(depth_ok0, 1.0 / s.depth0.clamp_min(1e-12), torch.zeros_like(s.depth0))
        # depth 0's edges also gate the flow (silhouettes, creases and thin structures the flow barely shows)
        edges0 = fn.motion_boundary_blocks(inv.unsqueeze(1), depth_ok0, params.depth_edge, relative=True)
    if s.flow is not None:
        # the threshold holds in output pixels: the resize scales flow jumps (and their smear) by `scale`
        scale = max(g.scale for g in geoms)
        flow_edges = fn.motion_boundary_blocks(s.flow, s.valid, params.flow_edge_px / max(scale, 1.0))
        edges0 = flow_edges if edges0 is None else edges0 | flow_edges
        flow, valid = fn.rotate_flow(s.flow, sampler, out_size, s.valid, edges0, params.edge_policy)
        changes["flow"] = flow
        changes["valid"] = valid  # always a mask: the crop, edges and borders make some pixels invalid
    if s.depth0 is not None:
        changes["depth0"] = _warp_depth(s.depth0, inv, depth_ok0, sampler, out_size, edges0)
    if s.depth1 is not None:
        ok1 = torch.isfinite(s.depth1) & (s.depth1 > 0)
        inv1 = torch.where(ok1, 1.0 / s.depth1.clamp_min(1e-12), torch.zeros_like(s.depth1))
        edges1 = fn.motion_boundary_blocks(inv1.unsqueeze(1), ok1, params.depth_edge, relative=True,
                                           jumps_only=True)  # only for depth 1 itself
        changes["depth1"] = _warp_depth(s.depth1, inv1, ok1, sampler, out_size, edges1)
    if s.dynamic is not None:
        grid, _ = sampler.grids(torch.float32)
        dyn = F.grid_sample(s.dynamic.unsqueeze(1).float(), grid, mode="nearest", padding_mode="border",
                            align_corners=False)[:, 0]
        changes["dynamic"] = (dyn > 0.5) & sampler.support
    if s.intrinsics_layer is not None:
        layer = fn.tartanvo_layer(K_new.to(torch.float64), out_size, tuple(s.intrinsics_layer.shape[-2:]))
        changes["intrinsics_layer"] = layer.to(s.intrinsics_layer.dtype)
    return unbatch(s.replace(**changes), unbatched)


def _warp_depth(depth, inv, ok, sampler, out_size, edges):
    """Resample depth through inverse depth (affine in the pixel coordinates on planes, so bilinear
    interpolation is exact there); depth edges take the nearest pixel, pixels without valid depth around copy
    the nearest input value."""
    warped, valid = fn.warp_field(inv.unsqueeze(1), sampler, out_size, ok, edges, edge_policy="nearest")
    inv_out = warped[:, 0]
    good = valid & (inv_out > 0)
    if bool(good.all()):
        return (1.0 / inv_out).to(depth.dtype)
    # elsewhere copy the nearest input depth (keeps the input's convention for "no depth": 0, inf or nan)
    grid, _ = sampler.grids(torch.float32)
    nearest = F.grid_sample(depth.unsqueeze(1).float(), grid, mode="nearest", padding_mode="border",
                            align_corners=False)[:, 0]
    return torch.where(good, 1.0 / inv_out.clamp_min(1e-30), nearest).to(depth.dtype)


class Rotation(AnalogyTransform):
    """Random rotation: theta uniform in `angle_range` degrees ([0, 360) by default, the paper) or drawn from a
    fixed list `angles` (degrees; the paper's recommendation, e.g. ``(90, 180, 270)``).

    Args:
        angles: fixed list of angles in degrees, or None for the uniform range.
        angle_range: (low, high) degrees of the uniform draw.
        center, crop, out_size, anisotropic, flow_edge_px, depth_edge, edge_policy: copied into every
            `RotationParams`.
    """

    name = "rotation"

    def __init__(self, angles: Sequence[float] | None = None, angle_range: tuple[float, float] = (0.0, 360.0),
                 center="image", crop: bool = True, out_size: tuple[int, int] | None = None,
                 anisotropic: str = "error", flow_edge_px: float = 0.05, depth_edge: float = 0.05,
                 edge_policy: str = "invalid"):
        if angles is not None and len(angles) == 0:
            raise UserError("rotation angles list is empty")
        self.angles = None if angles is None else tuple(float(a) for a in angles)
        self.angle_range = (float(angle_range[0]), float(angle_range[1]))
        if self.angle_range[1] < self.angle_range[0]:
            raise UserError(f"angle_range must be (low, high), got {angle_range}")
        self.options = dict(center=center, crop=crop, out_size=out_size, anisotropic=anisotropic,
                            flow_edge_px=flow_edge_px, depth_edge=depth_edge, edge_policy=edge_policy)
        RotationParams(0.0, **self.options)  # validate once

    def sample_params(self, generator: torch.Generator | None = None) -> RotationParams:
        if self.angles is not None:
            k = int(torch.randint(len(self.angles), (1,), generator=generator))
            degrees = self.angles[k]
        else:
            low, high = self.angle_range
            degrees = low + (high - low) * float(torch.rand(1, generator=generator, dtype=torch.float64))
        return RotationParams(math.radians(degrees), **self.options)

    def apply(self, sample: PairSample, params: RotationParams) -> PairSample:
        return apply_rotation(sample, params)
