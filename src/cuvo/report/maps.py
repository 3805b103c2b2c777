"""Colour images of positive per-pixel maps (uncertainty): log scale, clipped to percentiles, magma."""

from __future__ import annotations

import numpy as np

from cuvo.errors import UserError


def log_map_rgb(values, percentiles: tuple[float, float] = (2.0, 98.0),
                cmap: str = "magma") -> tuple[np.ndarray, tuple[float, float]]:
    """(H,W) positive map -> ((H,W,3) uint8 image of log(values) between its `percentiles`, dark = low,
    (low, high) the values at those percentiles)."""
    from matplotlib import colormaps

    u = np.asarray(values.detach().cpu() if hasattr(values, "detach") else values, dtype=np.float64)
    if u.ndim != 2:
        raise UserError(f"a map must be (H,W), got shape {u.shape}")
    log_u = np.log(np.clip(u, 1e-12, None))
    finite = log_u[np.isfinite(log_u)]
    lo, hi = (np.percentile(finite, list(percentiles)) if finite.size else (0.0, 1.0))
    scaled = np.clip((log_u - lo) / max(hi - lo, 1e-12), 0.0, 1.0)
    rgb = (colormaps[cmap](np.nan_to_num(scaled))[..., :3] * 255).astype(np.uint8)
    return rgb, (float(np.exp(lo)), float(np.exp(hi)))
