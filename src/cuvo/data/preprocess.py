"""Preprocessing of pairs to the network (docs/design.md §2.1): resize/crop with exact intrinsics, the flow network's
448x640 input, the pose network's 1/4 inputs, and TartanVO's training-time random resize-crop.

Geometry. A bilinear resize with scale factors (sx, sy) (cv2 `INTER_LINEAR` / torch `align_corners=False`)
maps a pixel centre u to `u' = (u + 0.5)·sx − 0.5`, so `fx' = sx·fx`, `cx' = (cx + 0.5)·sx − 0.5`; a crop at
(top, left) shifts `cx' = cx − left`, `cy' = cy − top`. The flow is resized like an image and its vectors
multiplied by (sx, sy) (flow = x1 − x0 scales exactly); `valid` stays True only where every bilinear
neighbour was valid; depth is resized bilinearly (z does not change). Images are float32 in [0,255], or uint8 (resized in float,
rounded back to the nearest byte).

`to_network` is TartanVO's `CropCenter`: upscale (sizes rounded) only when the image is smaller than the
crop in a direction, then cut the centre; `RandomResizeCrop` is TartanVO's training-time random
resize-crop (crop a random window, upscale it by a random factor in [1, max_scale] per axis, keep the
top-left target size), with the flow scaled by the same factors. Both also give the TartanVO intrinsics
layer K^c of the official construction — made at the original image size, transformed like the image, then
resized by 1/4 — in `PairSample.intrinsics_layer` (`cuvo.models.pose.inputs.transformed_intrinsics_layer` with
the image's steps, cached per camera for the centre crop; tests compare both with the step-by-step
construction). `pose_network_input` concatenates the 1/4 flow
(× 0.05) and K^c into the pose network's 4-channel input (`cuvo.models.pose.inputs`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from cuvo.data.sample import PairSample
from cuvo.errors import UserError
from cuvo.models.pose.inputs import (
    DOWNSCALE,
    NETWORK_SIZE,
    Crop,
    Resize,
    center_crop_size,
    center_crop_steps,
    flow_input,
    intrinsics_layer,
    transformed_intrinsics_layer,
)

__all__ = [
    "NETWORK_SIZE",
    "RandomResizeCrop",
    "ToNetwork",
    "crop_sample",
    "pose_network_input",
    "resize_sample",
    "to_network",
]

_MAPS = ("image0", "image1", "depth0", "depth1")


def _batched(x: torch.Tensor | None, ndim: int) -> tuple[torch.Tensor | None, bool]:
    if x is None:
        return None, False
    return (x.unsqueeze(0), True) if x.ndim == ndim - 1 else (x, False)


def _interp(x: torch.Tensor, size=None, scale=None) -> torch.Tensor:
    """Bilinear, half-pixel centres, no antialias; `scale` (sy, sx) is used as given in the coordinate map."""
    dtype = x.dtype
    x = x.to(torch.float32) if not x.is_floating_point() else x
    N, C, H, W = x.shape
    planes = x.reshape(N * C, 1, H, W)  # one plane per batch item: several times faster than C = 3 on CPU
    if scale is not None:
        out = F.interpolate(planes, scale_factor=scale, mode="bilinear", align_corners=False,
                            recompute_scale_factor=False, antialias=False)
    else:
        out = F.interpolate(planes, size=size, mode="bilinear", align_corners=False, antialias=False)
    out = out.reshape(N, C, *out.shape[-2:])
    if dtype == torch.uint8:  # images kept as bytes: round to nearest (a plain cast would truncate)
        return out.round_().clamp_(0, 255).to(dtype)
    return out if dtype.is_floating_point else out.to(dtype)


def _resize_all(sample: PairSample, size=None, scale=None, keep=None) -> dict:
    """Shared body of `resize_sample`: `size` (H', W') or `scale` (sy, sx) (+ `keep` = (h, w) top-left slice)."""
    H, W = sample.size
    if scale is not None:
        sy, sx = float(scale[0]), float(scale[1])
    else:
        sy, sx = size[0] / H, size[1] / W

    def go(x: torch.Tensor) -> torch.Tensor:
        x = _interp(x, size=size, scale=None if size is not None else (sy, sx))
        return x[..., : keep[0], : keep[1]] if keep is not None else x

    changes = {}
    for name in ("image0", "image1"):
        x, squeeze = _batched(getattr(sample, name), 4)
        if x is not None:
            y = go(x)
            changes[name] = y[0] if squeeze else y
    for name in ("depth0", "depth1"):
        x, squeeze = _batched(getattr(sample, name), 3)
        if x is not None:
            y = go(x.unsqueeze(1))[:, 0]
            changes[name] = y[0] if squeeze else y
    if sample.flow is not None:
        x, squeeze = _batched(sample.flow, 4)
        y = go(x) * torch.tensor([sx, sy], dtype=x.dtype, device=x.device).view(1, 2, 1, 1)
        changes["flow"] = y[0] if squeeze else y
    for name in ("valid", "dynamic"):
        x, squeeze = _batched(getattr(sample, name), 3)
        if x is not None:
            y = go(x.to(torch.float32).unsqueeze(1))[:, 0]
            y = (y >= 1 - 1e-6) if name == "valid" else (y > 1e-6)
            changes[name] = y[0] if squeeze else y
    k = sample.intrinsics.to(torch.float64)
    scale_vec = torch.tensor([sx, sy, sx, sy], dtype=torch.float64, device=k.device)
    offset = torch.tensor([0.0, 0.0, 0.5 * sx - 0.5, 0.5 * sy - 0.5], dtype=torch.float64, device=k.device)
    changes["intrinsics"] = (k * scale_vec + offset).to(sample.intrinsics.dtype)
    return changes


def resize_sample(sample: PairSample, size: tuple[int, int] | None = None,
                  scale: tuple[float, float] | None = None) -> PairSample:
    """Resize every map of a (batched or not) sample to `size` (H', W'), or by `scale` (sy, sx) with output
    size floor(H·sy) x floor(W·sx); intrinsics and flow follow exactly. Drops any `intrinsics_layer`
    (use `to_network` / `RandomResizeCrop` to get the official K^c)."""
    if (size is None) == (scale is None):
        raise UserError("give exactly one of size or scale")
    changes = _resize_all(sample, size=size, scale=scale)
    return sample.replace(**changes, intrinsics_layer=None)


def _crop_all(sample: PairSample, top: int, left: int, height: int, width: int) -> dict:
    H, W = sample.size
    if top < 0 or left < 0 or top + height > H or left + width > W:
        raise UserError(f"crop {height}x{width} at ({top}, {left}) does not fit in a {H}x{W} image")
    changes = {}
    for name in ("image0", "image1", "flow", "depth0", "depth1", "valid", "dynamic"):
        x = getattr(sample, name)
        if x is not None:
            changes[name] = x[..., top:top + height, left:left + width]  # a view: collate copies once
    k = sample.intrinsics
    shift = torch.tensor([0.0, 0.0, left, top], dtype=k.dtype, device=k.device)
    changes["intrinsics"] = k - shift
    return changes


def crop_sample(sample: PairSample, top: int, left: int, height: int, width: int) -> PairSample:
    """Cut the window [top:top+height, left:left+width] out of every map; cx -= left, cy -= top."""
    changes = _crop_all(sample, top, left, height, width)
    return sample.replace(**changes, intrinsics_layer=None)


def _rrc_layer(intrinsics: torch.Tensor, image_size: tuple[int, int], params: dict, size: tuple[int, int],
               downscale: int) -> torch.Tensor:
    """K^c of a random resize-crop of an image of `image_size`, (2,h,w) or (B,2,h,w) float32: the original-size
    layer transformed like the image (crop, resize by the scale, top-left `size`, 1/downscale)."""
    th, tw = size
    if th % downscale or tw % downscale:
        raise UserError(f"network input {th}x{tw} is not a multiple of the pose-network downscale {downscale}")
    k = intrinsics.reshape(-1, 4)
    steps = (Crop(params["y1"], params["x1"], params["crop_h"], params["crop_w"]),
             Resize(th, tw, step=(1 / params["scale_h"], 1 / params["scale_w"])),  # keeps the top-left `size`
             Resize(th // downscale, tw // downscale))
    layer = transformed_intrinsics_layer(k, image_size, steps)
    return layer if intrinsics.ndim == 2 else layer[0]


@functools.lru_cache(maxsize=64)
def _center_layer_cached(width, height, fx, fy, cx, cy, size, downscale) -> torch.Tensor:
    H, W = size
    if H % downscale or W % downscale:
        raise UserError(f"network input {H}x{W} is not a multiple of the pose-network downscale {downscale}")
    if fx <= 0 or fy <= 0:
        raise UserError(f"focal lengths must be positive, got fx={fx}, fy={fy}")
    intrinsics = torch.tensor([[fx, fy, cx, cy]], dtype=torch.float64)
    return transformed_intrinsics_layer(intrinsics, (height, width),
                                        center_crop_steps(height, width, size, downscale))[0]


def _center_layer(width, height, fx, fy, cx, cy, size, downscale) -> torch.Tensor:
    return _center_layer_cached(width, height, fx, fy, cx, cy, size, downscale).clone()


def to_network(sample: PairSample, size: tuple[int, int] = NETWORK_SIZE, downscale: int = DOWNSCALE,
               with_intrinsics_layer: bool = True) -> PairSample:
    """TartanVO's `CropCenter` to the flow network's input size (default 448x640), exactly updating intrinsics
    and flow, and (by default) the official K^c at 1/`downscale` in `intrinsics_layer`.

    An image smaller than `size` in either direction is first upscaled by `max(th/h, tw/w)` (sizes rounded,
    e.g. KITTI 1226x370 -> 1484x448), then the centre is cut at `int((H'-th)/2)`, `int((W'-tw)/2)`.
    """
    H, W = sample.size
    size = (int(size[0]), int(size[1]))
    new_h, new_w, top, left = center_crop_size(H, W, size)
    layer = None
    if with_intrinsics_layer:  # the official construction depends only on the camera: cached per camera
        rows = sample.intrinsics.reshape(-1, 4).tolist()
        layer = torch.stack([_center_layer(W, H, *map(float, k), size, downscale) for k in rows])
        layer = layer if sample.intrinsics.ndim == 2 else layer[0]
    if (new_h, new_w) != (H, W):
        changes = _resize_all(sample, size=(new_h, new_w))
        sample = sample.replace(**changes)
    changes = _crop_all(sample, top, left, size[0], size[1])
    sample = sample.replace(**changes, intrinsics_layer=layer)
    meta = sample.meta if isinstance(sample.meta, dict) else {}
    if isinstance(sample.meta, dict):
        sample = sample.replace(meta={**meta, "preprocess": meta.get("preprocess", []) + [
            {"op": "center_crop", "resized": (new_h, new_w), "top": top, "left": left, "size": tuple(size)}]})
    return sample


@dataclass
class ToNetwork:
    """`to_network` as a dataset transform (picklable for DataLoader workers)."""

    size: tuple[int, int] = NETWORK_SIZE
    downscale: int = DOWNSCALE
    with_intrinsics_layer: bool = True

    def __call__(self, sample: PairSample) -> PairSample:
        return to_network(sample, self.size, self.downscale, self.with_intrinsics_layer)


@dataclass
class RandomResizeCrop:
    """TartanVO's training-time random resize-crop, to a fixed output `size` (default 448x640).

    Draw: `scale_w ~ U[s0, max_scale]` (and `scale_h` independently, or = scale_w with `fix_ratio`), with
    s0 = max(1, th/h, tw/w) (TartanVO uses s0 = 1 and shrinks the target when the image is smaller; we keep
    the target); crop window `ceil(tw/scale_w) x ceil(th/scale_h)` at a uniform random position (or the
    centre with `keep_center`); apply: crop, bilinear resize by exactly (scale_h, scale_w), keep the top-left
    `size`; flow × (scale_w, scale_h); intrinsics and K^c follow exactly. `sample_params` and `apply` are
    split so a draw can be logged and replayed; `__call__` draws from `generator` (torch's global RNG,
    seeded per DataLoader worker, when None).
    """

    size: tuple[int, int] = NETWORK_SIZE
    max_scale: float = 2.5
    fix_ratio: bool = False
    keep_center: bool = False
    downscale: int = DOWNSCALE
    with_intrinsics_layer: bool = True

    def sample_params(self, image_size: tuple[int, int], generator: torch.Generator | None = None) -> dict:
        h, w = image_size
        th, tw = self.size
        base = max(1.0, th / h, tw / w)
        top_scale = max(self.max_scale, base)

        def uniform() -> float:
            return base + float(torch.rand((), generator=generator, dtype=torch.float64)) * (top_scale - base)

        scale_w = uniform()
        scale_h = scale_w if self.fix_ratio else uniform()
        crop_w = min(w, int(math.ceil(tw / scale_w)))
        crop_h = min(h, int(math.ceil(th / scale_h)))
        if self.keep_center:
            x1, y1 = int((w - crop_w) / 2), int((h - crop_h) / 2)
        else:
            x1 = int(torch.randint(0, w - crop_w + 1, (), generator=generator))
            y1 = int(torch.randint(0, h - crop_h + 1, (), generator=generator))
        return {"scale_w": scale_w, "scale_h": scale_h, "x1": x1, "y1": y1, "crop_w": crop_w, "crop_h": crop_h}

    def apply(self, sample: PairSample, params: dict) -> PairSample:
        th, tw = self.size
        sw, sh = params["scale_w"], params["scale_h"]
        if math.floor(params["crop_w"] * sw) < tw or math.floor(params["crop_h"] * sh) < th:
            raise UserError(f"random resize-crop params {params} do not cover the output size {th}x{tw}")
        layer = (_rrc_layer(sample.intrinsics, sample.size, params, self.size, self.downscale)
                 if self.with_intrinsics_layer else None)
        changes = _crop_all(sample, params["y1"], params["x1"], params["crop_h"], params["crop_w"])
        sample = sample.replace(**changes)
        changes = _resize_all(sample, scale=(sh, sw), keep=(th, tw))
        sample = sample.replace(**changes, intrinsics_layer=layer)
        if isinstance(sample.meta, dict):
            sample = sample.replace(meta={**sample.meta, "preprocess": sample.meta.get("preprocess", []) + [
                {"op": "random_resize_crop", **params}]})
        return sample

    def __call__(self, sample: PairSample, generator: torch.Generator | None = None) -> PairSample:
        return self.apply(sample, self.sample_params(sample.size, generator))


def pose_network_input(sample: PairSample, downscale: int = DOWNSCALE) -> torch.Tensor:
    """The pose network's input `cat([flow × 0.05 @ 1/4, K^c @ 1/4])`, (B,4,h,w) (or (4,h,w) unbatched).

    Uses `sample.intrinsics_layer` when a preprocessing step built it from the original camera (the official
    construction), otherwise K^c from the sample's intrinsics at its size (`cuvo.models.pose.inputs`).
    """
    if sample.flow is None:
        raise UserError("the pose network input needs a flow field (sample.flow is None)")
    flow, squeeze = _batched(sample.flow, 4)
    small = flow_input(flow, downscale)
    layer = sample.intrinsics_layer
    if layer is None:
        layer = intrinsics_layer(sample.intrinsics.reshape(-1, 4), tuple(flow.shape[-2:]), downscale)
    else:
        layer, _ = _batched(layer, 4)
    out = torch.cat([small, layer.to(small.dtype)], dim=1)
    return out[0] if squeeze else out
