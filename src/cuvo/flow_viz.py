"""The standard optical-flow colour coding (Baker et al., "A Database and Evaluation Methodology for Optical
Flow", IJCV 2011; the Middlebury `flowToColor`/`computeColor`).

Hue = flow direction on a 55-colour wheel (segments red-yellow 15, yellow-green 6, green-cyan 4,
cyan-blue 11, blue-magenta 13, magenta-red 6; interpolated linearly), saturation = magnitude / max
magnitude: zero flow is white, the largest flow fully saturated. Flow beyond the normalisation radius (when
`max_flow` is given) is darkened to 75 %. Invalid pixels are black. Flow pointing right (+u) is red, down
(+v) orange-yellow, left cyan-blue, up violet-blue, as in the Middlebury figures.
"""

from __future__ import annotations

import numpy as np

from cuvo.errors import UserError

WHEEL_SEGMENTS = (("RY", 15), ("YG", 6), ("GC", 4), ("CB", 11), ("BM", 13), ("MR", 6))


def make_colorwheel() -> np.ndarray:
    """(55, 3) float64 RGB colour wheel with values 0..255."""
    ry, yg, gc, cb, bm, mr = (n for _, n in WHEEL_SEGMENTS)
    wheel = np.zeros((ry + yg + gc + cb + bm + mr, 3))
    start = 0
    ramps = (
        (ry, 0, 1, True),  # R = 255, G rises
        (yg, 1, 0, False),  # G = 255, R falls
        (gc, 1, 2, True),  # G = 255, B rises
        (cb, 2, 1, False),  # B = 255, G falls
        (bm, 2, 0, True),  # B = 255, R rises
        (mr, 0, 2, False),  # R = 255, B falls
    )
    for count, full, ramp, rising in ramps:
        steps = np.floor(255 * np.arange(count) / count)
        wheel[start : start + count, full] = 255
        wheel[start : start + count, ramp] = steps if rising else 255 - steps
        start += count
    return wheel


def flow_to_rgb(flow, max_flow: float | None = None, valid=None) -> np.ndarray:
    """Colour-code a flow field.

    Args:
        flow: (2, H, W) flow (numpy array or tensor), u first.
        max_flow: magnitude mapped to full saturation; default the largest valid magnitude.
        valid: (H, W) mask; default finite pixels with |u|, |v| < 1e9 (Middlebury "unknown").

    Returns:
        (H, W, 3) uint8 RGB image.
    """
    if hasattr(flow, "detach"):
        flow = flow.detach().cpu().numpy()
    flow = np.asarray(flow, dtype=np.float64)
    if flow.ndim != 3 or flow.shape[0] != 2:
        raise UserError(f"flow_to_rgb: flow must be (2,H,W), got {flow.shape}")
    known = np.all(np.isfinite(flow) & (np.abs(flow) < 1e9), axis=0)
    if valid is not None:
        valid = np.asarray(valid.detach().cpu() if hasattr(valid, "detach") else valid).astype(bool)
        if valid.shape != known.shape:
            raise UserError(f"flow_to_rgb: valid must be {known.shape}, got {valid.shape}")
        known &= valid
    u = np.where(known, flow[0], 0.0)
    v = np.where(known, flow[1], 0.0)
    if max_flow is None:
        radius_max = float(np.sqrt(u**2 + v**2).max(initial=0.0))
    elif max_flow <= 0:
        raise UserError(f"flow_to_rgb: max_flow must be > 0, got {max_flow}")
    else:
        radius_max = float(max_flow)
    scale = 1.0 / (radius_max + np.finfo(np.float64).eps)
    image = _compute_color(u * scale, v * scale)
    image[~known] = 0
    return image


def _compute_color(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Normalised flow (radius 1 = full saturation) -> (H, W, 3) uint8."""
    wheel = make_colorwheel() / 255.0
    colours = wheel.shape[0]
    radius = np.sqrt(u**2 + v**2)
    angle = np.arctan2(-v, -u) / np.pi  # -1..1
    position = (angle + 1) / 2 * (colours - 1)
    k0 = np.floor(position).astype(np.int64)
    k1 = k0 + 1
    k1[k1 == colours] = 0
    fraction = (position - k0)[..., None]
    colour = (1 - fraction) * wheel[k0] + fraction * wheel[k1]
    inside = (radius <= 1)[..., None]
    colour = np.where(inside, 1 - radius[..., None] * (1 - colour), colour * 0.75)
    return np.floor(255 * colour).astype(np.uint8)
