"""OpenCV's DIS dense optical flow (Kroeger et al., ECCV 2016) as a flow front end.

    flow = dis_flow(frame0, frame1, preset="ultrafast")      # (H,W,2) float32 pixels, x1 - x0

DIS needs no weights, so it gives the pose network flow from real images for users without flow weights, and it
separates the two halves of the error in `cuvo.experiments.error_sources` (the pose network on flow it did not
make). Frames are turned to 8-bit grayscale, DIS's input; colour is not used.
"""

from __future__ import annotations

import cv2
import numpy as np

from cuvo.errors import UserError
from cuvo.vo.baselines import to_gray_uint8

PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
           "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}
"""OpenCV's three DIS presets, by name (coarse-to-fine patch search; `medium` adds more patches and
variational refinement iterations, at several times the cost of `ultrafast`)."""


def dis_flow(image0, image1, preset: str = "ultrafast") -> np.ndarray:
    """Dense flow from `image0` to `image1`.

    Args:
        image0, image1: (H,W) or (H,W,3) images of the same size (uint8, or float in [0,255]), or (3,H,W) tensors.
        preset: a key of `PRESETS`.

    Returns:
        (H,W,2) float32 flow in pixels, channel 0 = u (width), 1 = v (height).
    """
    if preset not in PRESETS:
        raise UserError(f"unknown DIS preset {preset!r}; choose one of {', '.join(PRESETS)}")
    gray0, gray1 = to_gray_uint8(image0), to_gray_uint8(image1)
    if gray0.shape != gray1.shape:
        raise UserError(f"DIS flow needs two frames of one size, got {gray0.shape} and {gray1.shape}")
    estimator = cv2.DISOpticalFlow_create(PRESETS[preset])
    return estimator.calc(gray0, gray1, None).astype(np.float32, copy=False)
