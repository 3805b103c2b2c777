"""Frames for the runner: turn any image into (H,W,3) uint8 RGB, crop it to the paper's
field of view and resize it to the network size with the intrinsics moved the same way, unpack sequence items.

`paper_view(size)` is the crop window: the network size itself from height 448 up, else a 448-high window
of its aspect; an image smaller than the window is upscaled first (TartanVO's `CropCenter`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch

from cuvo.errors import UserError
from cuvo.geometry.camera import resize_intrinsics

NETWORK_SIZE = (448, 640)


def image_to_rgb_array(image) -> np.ndarray:
    """(H,W) gray / (H,W,1) / (H,W,3) RGB array (uint8, or float in [0,255]) or a (3,H,W) tensor -> (H,W,3)
    float32 RGB in [0,255]."""
    if isinstance(image, torch.Tensor):
        array = image.detach().cpu()
        if array.ndim == 4 and array.shape[0] == 1:
            array = array[0]
        if array.ndim == 3 and array.shape[0] in (1, 3):
            array = array.permute(1, 2, 0)
        array = array.numpy()
    else:
        array = np.asarray(image)
    if array.ndim == 2:
        array = array[:, :, None]
    if array.ndim != 3 or array.shape[2] not in (1, 3) or array.shape[0] < 2 or array.shape[1] < 2:
        raise UserError(f"a frame must be (H,W), (H,W,3) or (3,H,W); got shape {tuple(array.shape)}")
    if array.shape[2] == 1:
        array = np.repeat(array, 3, axis=2)
    if array.dtype == np.uint16:
        array = array.astype(np.float32) / 257.0
    return np.ascontiguousarray(array, dtype=np.float32)


def crop_geometry(height: int, width: int, size: tuple[int, int]) -> tuple[int, int, int, int]:
    """TartanVO `CropCenter`: (resized H, resized W, top, left) for a (height, width) image and a crop `size`."""
    from cuvo.models.pose.inputs import center_crop_size

    return center_crop_size(height, width, size)


def paper_view(size: tuple[int, int]) -> tuple[int, int]:
    """The crop window for a network size: `size` itself when its height is at least the paper's 448, else
    `size` scaled up to height 448 (112x160 -> 448x640). A frame is centre-cropped to this window and then
    resized to `size`, so a small model sees the field of view TartanVO's 448x640 `CropCenter` gives."""
    H, W = size
    if H >= NETWORK_SIZE[0]:
        return (H, W)
    factor = NETWORK_SIZE[0] / H
    return (NETWORK_SIZE[0], int(round(W * factor)))


def prepare_frame(image, intrinsics, size: tuple[int, int] = NETWORK_SIZE,
                  view: tuple[int, int] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """One frame at the network size.

    Args:
        image: see `image_to_rgb_array`.
        intrinsics: `fx, fy, cx, cy` of `image` (pixel centres at integer coordinates).
        size: (H, W) of the network input.
        view: (H, W) crop window (default `size`); when it differs from `size` the crop is then resized to
            `size` (cv2 `INTER_AREA` when shrinking).

    Returns:
        (3,H,W) float32 RGB in [0,255] and (4,) float64 intrinsics of that crop. An image smaller than `view`
        in either direction is upscaled (bilinear) by the smallest factor that covers `view`, then the centre
        is cut (TartanVO's `CropCenter`); every resize moves the intrinsics as `f' = f·s`,
        `c' = (c + 0.5)·s − 0.5` (and the crop subtracts its offset).
    """
    view = tuple(size) if view is None else tuple(view)
    array = image_to_rgb_array(image)
    height, width = array.shape[:2]
    new_h, new_w, top, left = crop_geometry(height, width, view)
    k = torch.as_tensor(np.asarray(intrinsics, dtype=np.float64).reshape(4))
    if (new_h, new_w) != (height, width):
        array = cv2.resize(array, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
        k = resize_intrinsics(k, new_w / width, new_h / height)
    crop = array[top:top + view[0], left:left + view[1]]
    k = k - torch.tensor([0.0, 0.0, left, top], dtype=torch.float64)
    if view != tuple(size):
        shrink = size[0] < view[0] and size[1] < view[1]
        crop = cv2.resize(crop, (size[1], size[0]), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        k = resize_intrinsics(k, size[1] / view[1], size[0] / view[0])
    tensor = torch.from_numpy(np.ascontiguousarray(crop.transpose(2, 0, 1)))
    return tensor, k



def unpack_frame(item, index: int) -> tuple[float, object, object]:
    """A sequence item -> (timestamp, image, intrinsics or None).

    Accepted: `(timestamp, image)`, `(timestamp, image, intrinsics)`, an image alone (timestamp = index), or an
    object with `.image` and optional `.timestamp` / `.intrinsics` attributes.
    """
    if hasattr(item, "image"):
        return float(getattr(item, "timestamp", index)), item.image, getattr(item, "intrinsics", None)
    if isinstance(item, tuple):
        if len(item) == 2:
            return float(item[0]), item[1], None
        if len(item) == 3:
            return float(item[0]), item[1], item[2]
        raise UserError(f"a frame must be (timestamp, image[, intrinsics]); got a tuple of {len(item)}")
    return float(index), item, None
