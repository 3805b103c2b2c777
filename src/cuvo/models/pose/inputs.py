"""Pose-network inputs (docs/design.md §2.1): the intrinsics layer K^c, the 1/4-resolution flow and uncertainty.

TartanVO builds K^c at the original image size, `K_x = (u - cx + 0.5)/fx`, `K_y = (v - cy + 0.5)/fy`, then
transforms it exactly like the image: `CropCenter` to the network size (upscaling first with cv2 bilinear when
the image is smaller than the crop) and `DownscaleFlow` (cv2 bilinear resize by 1/4). Recomputing K^c from
resized intrinsics is close but off by sub-pixel offsets, so `transformed_intrinsics_layer`, the one builder,
follows the image's crops and resizes (`center_crop_steps` for TartanVO's); `intrinsics_layer` is its form for
images already at the network size (only the 1/4 downscale remains). The tests compare it with the
step-by-step construction on full-size maps.

The flow input is the full-resolution flow resized bilinearly to 1/4 (cv2 `INTER_LINEAR` semantics) with its
values multiplied by 0.05, *not* divided by 4 (TartanVO's PWC-Net output scale).
"""

from __future__ import annotations

import operator
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from cuvo.errors import UserError

FLOW_SCALE = 0.05
"""Flow values enter the pose network as full-resolution pixels × 0.05."""

DOWNSCALE = 4
"""The pose network runs at 1/4 of the flow network's input resolution."""

NETWORK_SIZE = (448, 640)
"""(H, W) of the flow-network input in the paper; the pose input is 112x160."""

POSE_INPUT_SIZE = (112, 160)
"""(H, W) of the pose input (the FC heads need a 2x3 last stage); `CUVOConfig.image_size` is d times it."""


def pose_downscale(image_size: tuple[int, int], pose_size: tuple[int, int] = POSE_INPUT_SIZE) -> int:
    """The integer factor d >= 1 from a flow-network input `image_size` (H, W) to the pose input `pose_size`:
    (448, 640) -> 4 (the paper), (224, 320) -> 2. Raises `UserError` unless both axes give the same integer."""
    try:
        height, width = (operator.index(v) for v in image_size)
    except (TypeError, ValueError):
        raise UserError(f"image_size must be two integers (H, W), got {image_size!r}") from None
    ph, pw = pose_size
    if height < 1 or width < 1 or height % ph or width % pw or height // ph != width // pw:
        raise UserError(
            f"image_size {height}x{width} must be the {ph}x{pw} pose input times one integer d >= 1 on both axes "
            f"(the flow-to-pose downscale), e.g. {4 * ph}x{4 * pw} (d = 4, the paper) or {2 * ph}x{2 * pw} (d = 2); "
            f"{height}/{ph} = {height / ph:g} and {width}/{pw} = {width / pw:g}"
        )
    return height // ph


@dataclass(frozen=True)
class Crop:
    """Cut the window [top:top+height, left:left+width]."""

    top: int
    left: int
    height: int
    width: int


@dataclass(frozen=True)
class Resize:
    """Bilinear resize to (height, width) (cv2 `INTER_LINEAR`: half-pixel centres, source positions clamped
    to the image, no antialias)."""

    height: int
    width: int
    step: tuple[float, float] | None = None
    """(y, x) source pixels per output pixel; default input size / output size (a resize by explicit factors
    s gives 1/s)."""


def transformed_intrinsics_layer(intrinsics: torch.Tensor, image_size: tuple[int, int], steps=(),
                                 dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """K^c of images of `image_size` (H, W) with (B,4) `fx, fy, cx, cy`, transformed like the images by `steps`
    (`Crop`, `Resize`, in order) -> (B,2,h,w): TartanVO's construction (the layer `[(u - cx + 0.5)/fx,
    (v - cy + 0.5)/fy]` at the image's own size, then every step). The one K^c builder.

    The layer is separable and affine in the pixel position, so each axis follows its pixel positions (`u +
    0.5`) through the steps in float64 and the layer is evaluated once at the end: the same numbers as
    transforming the map, without building it at full size.
    """
    k = intrinsics.to(torch.float64)
    rows = torch.arange(int(image_size[0]), dtype=torch.float64, device=k.device) + 0.5
    cols = torch.arange(int(image_size[1]), dtype=torch.float64, device=k.device) + 0.5
    for step in steps:
        if isinstance(step, Crop):
            rows = rows[step.top:step.top + step.height]
            cols = cols[step.left:step.left + step.width]
        elif isinstance(step, Resize):
            y, x = step.step if step.step is not None else (len(rows) / step.height, len(cols) / step.width)
            rows = _resample(rows, step.height, y)
            cols = _resample(cols, step.width, x)
        else:
            raise TypeError(f"steps are Crop or Resize, got {type(step).__name__}")
    fx, fy, cx, cy = (k[:, i].view(-1, 1, 1) for i in range(4))
    k_x = ((cols.view(1, 1, -1) - cx) / fx).expand(-1, len(rows), -1)
    k_y = ((rows.view(1, -1, 1) - cy) / fy).expand(-1, -1, len(cols))
    return torch.stack([k_x, k_y], dim=1).to(dtype)


def _resample(positions: torch.Tensor, size: int, step: float) -> torch.Tensor:
    """One axis of a bilinear resize applied to (n,) values -> (size,): output j samples input
    `(j + 0.5)·step − 0.5`, clamped to [0, n − 1]."""
    n = len(positions)
    p = ((torch.arange(size, dtype=torch.float64, device=positions.device) + 0.5) * step - 0.5).clamp(0, n - 1)
    i0 = p.floor()
    w = p - i0
    i0 = i0.long()
    i1 = (i0 + 1).clamp(max=n - 1)
    return (1 - w) * positions[i0] + w * positions[i1]


def center_crop_size(height: int, width: int, crop: tuple[int, int]) -> tuple[int, int, int, int]:
    """TartanVO `CropCenter` geometry: (resized H, resized W, top, left) for an image of (height, width).

    An image smaller than `crop` in either direction is first upscaled by `max(crop_h/h, crop_w/w)`
    (sizes rounded), then the centre `crop` is cut at `top = int((H' - crop_h)/2)`, `left = int((W' - crop_w)/2)`.
    """
    th, tw = crop
    scale_h = th / height if th > height else 1.0
    scale_w = tw / width if tw > width else 1.0
    if scale_h > 1 or scale_w > 1:
        scale = max(scale_h, scale_w)
        new_w, new_h = int(round(width * scale)), int(round(height * scale))
    else:
        new_w, new_h = width, height
    return new_h, new_w, int((new_h - th) / 2), int((new_w - tw) / 2)


def center_crop_steps(height: int, width: int, crop: tuple[int, int] = NETWORK_SIZE,
                      downscale: int = DOWNSCALE) -> tuple:
    """The steps of TartanVO's `CropCenter` and `DownscaleFlow` for an image of (height, width): upscale when
    smaller than `crop` (`center_crop_size`), cut the centre `crop`, resize by 1/downscale."""
    new_h, new_w, top, left = center_crop_size(height, width, crop)
    upscale = (Resize(new_h, new_w),) if (new_h, new_w) != (height, width) else ()
    return (*upscale, Crop(top, left, crop[0], crop[1]),
            Resize(round(crop[0] / downscale), round(crop[1] / downscale)))


def intrinsics_layer(intrinsics: torch.Tensor, image_size: tuple[int, int], downscale: int = DOWNSCALE,
                     dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """K^c at 1/downscale for images already at the network size: (B,4) `fx, fy, cx, cy` of the (H, W) images
    -> (B,2,H/downscale,W/downscale); `transformed_intrinsics_layer` with one resize, where it samples the
    layer at `(d + 0.5)·downscale − 0.5`, so `K_x[d] = ((d + 0.5)·downscale − cx)/fx`.
    """
    if not isinstance(intrinsics, torch.Tensor) or intrinsics.ndim != 2 or intrinsics.shape[1] != 4:
        shape = tuple(intrinsics.shape) if isinstance(intrinsics, torch.Tensor) else type(intrinsics).__name__
        raise UserError(f"intrinsics must be (B,4) fx, fy, cx, cy; got {shape}")
    height, width = image_size
    if height % downscale or width % downscale:
        raise UserError(f"image size {height}x{width} is not a multiple of the pose-network downscale {downscale}")
    # a value check cannot be part of an exported graph (torch.export refuses data-dependent branches)
    if not torch.compiler.is_compiling() and not bool((intrinsics[:, :2] > 0).all()):
        raise UserError(f"focal lengths must be positive, got {intrinsics[:, :2].tolist()}")
    return transformed_intrinsics_layer(intrinsics, (height, width), (Resize(height // downscale,
                                                                            width // downscale),), dtype)


def flow_input(flow: torch.Tensor, downscale: int = DOWNSCALE, scale: float = FLOW_SCALE) -> torch.Tensor:
    """(B,2,H,W) full-resolution flow in pixels -> (B,2,H/downscale,W/downscale) pose input, values × `scale`.

    Bilinear, half-pixel centres, no antialiasing: TartanVO's `DownscaleFlow` (cv2 `INTER_LINEAR`, fx = 1/4).
    """
    if not isinstance(flow, torch.Tensor) or flow.ndim != 4 or flow.shape[1] != 2:
        shape = tuple(flow.shape) if isinstance(flow, torch.Tensor) else type(flow).__name__
        raise UserError(f"flow must be (B,2,H,W), got {shape}")
    height, width = flow.shape[-2:]
    if height % downscale or width % downscale:
        raise UserError(f"flow size {height}x{width} is not a multiple of the pose-network downscale {downscale}")
    small = F.interpolate(flow, size=(height // downscale, width // downscale), mode="bilinear",
                          align_corners=False, antialias=False)
    return small * scale


def uncertainty_input(uncertainty: torch.Tensor, downscale: int = DOWNSCALE) -> torch.Tensor:
    """(B,1,H,W) full-resolution uncertainty U -> (B,1,H/downscale,W/downscale), average-pooled."""
    if not isinstance(uncertainty, torch.Tensor) or uncertainty.ndim != 4 or uncertainty.shape[1] != 1:
        shape = tuple(uncertainty.shape) if isinstance(uncertainty, torch.Tensor) else type(uncertainty).__name__
        raise UserError(f"uncertainty must be (B,1,H,W), got {shape}")
    height, width = uncertainty.shape[-2:]
    if height % downscale or width % downscale:
        raise UserError(f"uncertainty size {height}x{width} is not a multiple of the downscale {downscale}")
    return F.avg_pool2d(uncertainty, downscale)
