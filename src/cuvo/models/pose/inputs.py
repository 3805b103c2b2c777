"""Pose-network inputs (docs/design.md §2.1): the intrinsics layer K^c, the 1/4-resolution flow and uncertainty.

TartanVO builds K^c at the original image size, `K_x = (u - cx + 0.5)/fx`, `K_y = (v - cy + 0.5)/fy`, then
transforms it exactly like the image: `CropCenter` to the network size (upscaling first with cv2 bilinear when
the image is smaller than the crop) and `DownscaleFlow` (cv2 bilinear resize by 1/4). Recomputing K^c from
resized intrinsics is close but off by sub-pixel offsets, so `tartanvo_intrinsics_layer` performs the official
construction step by step (torch bilinear with `align_corners=False` samples the same points as cv2
`INTER_LINEAR`, clamped at the borders the same way). `intrinsics_layer` is the batched form for images that
are already at the network size (only the 1/4 downscale remains; it is exact and closed-form there).

The flow input is the full-resolution flow resized bilinearly to 1/4 (cv2 `INTER_LINEAR` semantics) with its
values multiplied by 0.05, *not* divided by 4 (TartanVO's PWC-Net output scale).
"""

from __future__ import annotations

import operator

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


def make_intrinsics_layer(width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                          dtype: torch.dtype = torch.float32, device=None) -> torch.Tensor:
    """TartanVO's intrinsics layer at the image's own size: (2,H,W), `[(u - cx + 0.5)/fx, (v - cy + 0.5)/fy]`."""
    if fx <= 0 or fy <= 0:
        raise UserError(f"focal lengths must be positive, got fx={fx}, fy={fy}")
    u = torch.arange(width, dtype=torch.float64, device=device)
    v = torch.arange(height, dtype=torch.float64, device=device)
    k_x = ((u - cx + 0.5) / fx).view(1, width).expand(height, width)
    k_y = ((v - cy + 0.5) / fy).view(height, 1).expand(height, width)
    return torch.stack([k_x, k_y]).to(dtype)


def _bilinear_resize(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """cv2 `INTER_LINEAR` resize of a (C,H,W) map to `size` (torch bilinear, half-pixel centres, no antialias)."""
    return F.interpolate(x[None], size=size, mode="bilinear", align_corners=False, antialias=False)[0]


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


def tartanvo_intrinsics_layer(width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                              crop: tuple[int, int] = NETWORK_SIZE, downscale: int = DOWNSCALE,
                              dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """The official K^c for one camera: (2, crop_h/downscale, crop_w/downscale), e.g. (2,112,160).

    `width, height, fx, fy, cx, cy` describe the original image; the layer is built at that size (float32, as
    TartanVO's numpy code), centre-cropped (upscaled first if smaller) to `crop`, then resized by 1/downscale.
    """
    layer = make_intrinsics_layer(width, height, fx, fy, cx, cy, dtype=torch.float32)
    new_h, new_w, top, left = center_crop_size(height, width, crop)
    if (new_h, new_w) != (height, width):
        layer = _bilinear_resize(layer, (new_h, new_w))
    layer = layer[:, top:top + crop[0], left:left + crop[1]]
    if downscale != 1:
        layer = _bilinear_resize(layer, (round(crop[0] / downscale), round(crop[1] / downscale)))
    return layer.to(dtype)


def intrinsics_layer(intrinsics: torch.Tensor, image_size: tuple[int, int], downscale: int = DOWNSCALE,
                     dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """K^c at 1/downscale for images already at the network size: (B,4) `fx, fy, cx, cy` of the (H, W) images
    -> (B,2,H/downscale,W/downscale).

    Equal to TartanVO's construction (layer at (H, W), bilinear resize by 1/downscale): the resize samples the
    linear layer at `(d + 0.5)·downscale − 0.5`, inside the image, so `K_x[d] = ((d + 0.5)·downscale − cx)/fx`.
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
    k = intrinsics.to(torch.float64)
    fx, fy, cx, cy = (k[:, i].view(-1, 1, 1) for i in range(4))
    u = (torch.arange(width // downscale, dtype=torch.float64, device=k.device) + 0.5) * downscale
    v = (torch.arange(height // downscale, dtype=torch.float64, device=k.device) + 0.5) * downscale
    k_x = ((u.view(1, 1, -1) - cx) / fx).expand(-1, height // downscale, -1)
    k_y = ((v.view(1, -1, 1) - cy) / fy).expand(-1, -1, width // downscale)
    return torch.stack([k_x, k_y], dim=1).to(dtype)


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
