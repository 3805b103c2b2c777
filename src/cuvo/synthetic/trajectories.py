"""Camera trajectories in four motion styles, deterministic from a numpy Generator.

World frame as in `scene`: gravity along +y, ground at y = 0; the camera starts at (0, -h, 0) looking along
+z. Orientation `R_w_c = R_y(yaw) R_x(pitch) R_z(roll)` (OpenCV camera axes). Per-frame statistics:

| style | motion | translation / frame (p5, median, p95) | rotation / frame (median, p95) |
|---|---|---|---|
| `driving` (KITTI-like) | forward at 0.6-1.4 m/frame (+-15 % smooth changes, slower in turns), height 1.65 m; yaw turns of 20-90 deg over 12-30 frames every 20-80 frames | 0.62, 0.95, 1.49 m | 0.15, 4.8 deg (max ~12) |
| `handheld` (TartanAir-like) | walking 0.06-0.2 m/frame in a direction that wanders away from the view direction, back towards the start beyond 4-8 m; height 1.2-1.8 m with bobbing; strong yaw, pitch and roll swings | 0.03, 0.12, 0.27 m | 1.8, 5.1 deg |
| `rotation` | hand tremor (~1 cm) about a fixed centre; panning yaw rate std 2-4 deg/frame, pitch and roll swings | 0.000, 0.001, 0.002 m | 2.3, 6.8 deg |
| `hover` | slow drift 0.005-0.03 m/frame in a random direction, height 0.8-3 m | 0.006, 0.020, 0.036 m | 0.26, 0.58 deg |

(Measured over 20 seeds x 300 frames.)
Smooth random processes are Gaussian-filtered white noise, normalised by the filter's theoretical gain.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

MOTION_STYLES = ("driving", "handheld", "rotation", "hover")


@dataclass
class CameraPath:
    """Camera poses `T_w_c` (N,4,4) float64 (OpenCV camera, scene world) and the heading of each frame."""

    T_w_c: np.ndarray
    yaw: np.ndarray
    style: str
    params: dict = field(default_factory=dict)

    @property
    def positions(self) -> np.ndarray:
        return self.T_w_c[:, :3, 3]


def euler_to_matrix(yaw, pitch, roll) -> np.ndarray:
    """(N,) yaw, pitch, roll -> (N,3,3) `R_y(yaw) R_x(pitch) R_z(roll)` (y down: pitch > 0 looks up)."""
    yaw, pitch, roll = (np.atleast_1d(np.asarray(a, np.float64)) for a in (yaw, pitch, roll))
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    one, zero = np.ones_like(yaw), np.zeros_like(yaw)
    Ry = np.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], -1).reshape(-1, 3, 3)
    Rx = np.stack([one, zero, zero, zero, cp, -sp, zero, sp, cp], -1).reshape(-1, 3, 3)
    Rz = np.stack([cr, -sr, zero, sr, cr, zero, zero, zero, one], -1).reshape(-1, 3, 3)
    return Ry @ Rx @ Rz


def smooth_noise(rng: np.random.Generator, n: int, tau: float, std: float = 1.0, dims: int | None = None) -> np.ndarray:
    """Smooth zero-mean noise (n,) or (n,dims): white noise filtered by a Gaussian of `tau` frames."""
    shape = (n,) if dims is None else (n, dims)
    if tau <= 0:
        return rng.standard_normal(shape) * std
    pad = int(4 * tau) + 1
    white = rng.standard_normal((n + 2 * pad,) + shape[1:])
    filtered = gaussian_filter1d(white, tau, axis=0, mode="wrap")[pad:pad + n]
    gain = 1.0 / np.sqrt(2 * np.sqrt(np.pi) * tau)  # std of Gaussian-filtered unit white noise
    return filtered / gain * std


def _poses(positions: np.ndarray, yaw, pitch, roll) -> np.ndarray:
    T = np.tile(np.eye(4), (len(positions), 1, 1))
    T[:, :3, :3] = euler_to_matrix(yaw, pitch, roll)
    T[:, :3, 3] = positions
    return T


def _driving(rng, n):
    speed = rng.uniform(0.6, 1.4)
    v = speed * (1 + 0.15 * smooth_noise(rng, n, 20))
    rate = smooth_noise(rng, n, 8, np.radians(0.15))
    t = rng.uniform(5, 30)
    turns = []
    while t < n:
        dur = int(rng.uniform(12, 30))
        angle = np.radians(rng.uniform(20, 90)) * rng.choice([-1, 1])
        window = np.hanning(dur + 2)[1:-1]
        window /= window.sum()
        i0 = int(t)
        seg = slice(i0, min(i0 + dur, n))
        rate[seg] += angle * window[: seg.stop - seg.start]
        turns.append({"start": i0, "frames": dur, "angle_deg": float(np.degrees(angle))})
        t += dur + rng.uniform(20, 80)
    peak = np.abs(rate).max() if n else 1.0
    v = np.clip(v * (1 - 0.4 * np.abs(rate) / max(peak, np.radians(2))), 0.1, None)
    yaw = np.concatenate([[0.0], np.cumsum(rate[:-1])])
    pitch = smooth_noise(rng, n, 10, np.radians(0.3))
    roll = smooth_noise(rng, n, 10, np.radians(0.2))
    h = 1.65 + rng.uniform(-0.1, 0.1) + smooth_noise(rng, n, 5, 0.01)
    mid_yaw = yaw + rate / 2
    steps = v[:, None] * np.stack([np.sin(mid_yaw), np.zeros(n), np.cos(mid_yaw)], 1)
    xz = np.concatenate([np.zeros((1, 3)), np.cumsum(steps[:-1], axis=0)])
    pos = xz + np.stack([np.zeros(n), -h, np.zeros(n)], 1)
    return pos, yaw, pitch, roll, {"speed_m_per_frame": speed, "turns": turns}


def _handheld(rng, n):
    yaw_rate_std = np.radians(rng.uniform(1.5, 3.0))
    rate = smooth_noise(rng, n, 6, yaw_rate_std)
    yaw = np.concatenate([[0.0], np.cumsum(rate[:-1])])
    pitch = smooth_noise(rng, n, 15, np.radians(rng.uniform(8, 20))) + np.radians(rng.uniform(-10, 10))
    roll = smooth_noise(rng, n, 12, np.radians(rng.uniform(4, 12)))
    speed = rng.uniform(0.06, 0.2)
    v = np.clip(speed * (1 + 0.5 * smooth_noise(rng, n, 15)), 0.0, 0.3)
    walk_offset = smooth_noise(rng, n, 30, np.radians(35))
    smooth_yaw = gaussian_filter1d(yaw, 10, mode="nearest") if n > 1 else yaw
    radius = rng.uniform(4, 8)
    pos = np.zeros((n, 3))
    heading = 0.0
    for i in range(1, n):  # steer the walk back towards the start when it strays beyond `radius`
        want = smooth_yaw[i - 1] + walk_offset[i - 1]
        p = pos[i - 1]
        dist = np.hypot(p[0], p[2])
        if dist > radius:
            home = np.arctan2(-p[0], -p[2])
            blend = min(1.0, (dist - radius) / radius)
            want = want + blend * np.angle(np.exp(1j * (home - want)))
        heading = want
        pos[i] = p + v[i - 1] * np.array([np.sin(heading), 0.0, np.cos(heading)])
    h = np.clip(rng.uniform(1.2, 1.8) + smooth_noise(rng, n, 20, 0.25), 0.5, 2.8)
    pos[:, 1] = -h
    pos += smooth_noise(rng, n, 3, 0.01, dims=3)
    return pos, yaw, pitch, roll, {"speed_m_per_frame": speed, "yaw_rate_std_deg": float(np.degrees(yaw_rate_std)),
                                   "radius_m": radius}


def _rotation(rng, n):
    rate = smooth_noise(rng, n, 10, np.radians(rng.uniform(2.0, 4.0)))
    yaw = np.concatenate([[0.0], np.cumsum(rate[:-1])])
    pitch = smooth_noise(rng, n, 20, np.radians(rng.uniform(10, 25)))
    roll = smooth_noise(rng, n, 15, np.radians(rng.uniform(3, 10)))
    h = rng.uniform(1.2, 1.8)
    pos = smooth_noise(rng, n, 10, 0.01, dims=3) + np.array([0.0, -h, 0.0])
    return pos, yaw, pitch, roll, {}


def _hover(rng, n):
    drift_dir = rng.standard_normal(3) * np.array([1.0, 0.3, 1.0])
    drift_dir /= np.linalg.norm(drift_dir)
    drift = rng.uniform(0.005, 0.03)
    vel = drift * drift_dir + smooth_noise(rng, n, 30, 0.01, dims=3)
    h = rng.uniform(0.8, 3.0)
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(vel[:-1], axis=0)]) + np.array([0.0, -h, 0.0])
    pos[:, 1] = np.clip(pos[:, 1], -4.0, -0.4)
    rate = smooth_noise(rng, n, 30, np.radians(0.3))
    yaw = np.concatenate([[0.0], np.cumsum(rate[:-1])])
    pitch = smooth_noise(rng, n, 30, np.radians(4)) + np.radians(rng.uniform(-10, 10))
    roll = smooth_noise(rng, n, 30, np.radians(2))
    return pos, yaw, pitch, roll, {"drift_m_per_frame": drift}


_STYLES = {"driving": _driving, "handheld": _handheld, "rotation": _rotation, "hover": _hover}


def make_trajectory(style: str, frames: int, rng: np.random.Generator) -> CameraPath:
    """A camera path of `frames` poses in a motion style (see the module table)."""
    if style not in _STYLES:
        raise ValueError(f"unknown motion style {style!r}; expected one of {MOTION_STYLES}")
    if frames < 1:
        raise ValueError(f"need at least one frame, got {frames}")
    pos, yaw, pitch, roll, params = _STYLES[style](rng, frames)
    return CameraPath(_poses(pos, yaw, pitch, roll), np.asarray(yaw, np.float64), style, params)
