"""Stage-1 flow-only sampler: random depth + random camera motion + random intrinsics -> exact rigid flow.

`FlowSampler(size=(448, 640), length=N, seed=S, motion="tartanair" | "kitti" | "driving" | ...)` is a torch
`Dataset` that never touches the disk: item i is a `PairSample` (image0 = image1 = None) drawn
deterministically from (seed, i) (`numpy.random.SeedSequence([seed, i])`), so it is reproducible in any worker and any order.

Depth field of frame 0 (inverse depth w = 1/z is composed, which makes planes affine in the pixel grid):
- a convex cell of planes around the camera: `room` (six walls of a box), `canyon` (ground + two walls),
  `open` (ground only), `planes` (1-5 random planes at 1-30 m) — a ray's depth is that of the nearest
  plane it leaves the cell through, i.e. w = max_k (n_k . r) / d_k; rays that leave through no plane see
  the sky at `SKY_DEPTH` (1000 m);
- or a `smooth` field: log-depth = a random smooth surface (1-40 m);
- plus 0-4 boxes in view (z-buffered, the renderer's rectangle rasteriser), and a smooth multiplicative
  depth perturbation (separable and a product term) on half of the samples.
Motion `T_c0_c1` (OpenCV camera frame):
- `tartanair`: translation magnitude U(0, 0.3) m along normalise(N(0, I) + (0, 0, 1)) (any direction,
  forward-biased); rotation vector per axis N(0, 1.2 deg) clipped to +-5 deg (TartanVO's pose_std is 0.13 m
  and 0.013 rad ~ 0.75 deg per axis);
- `kitti`: forward t_z U(0.5, 1.5) m, t_x N(0, 0.03), t_y N(0, 0.02) m; yaw (about y) N(0, 1.5 deg) clipped
  to +-6 deg, pitch and roll N(0, 0.25 deg); outdoor layouts (canyon, open) at a camera height 1.4-1.9 m.
- `driving`: `kitti` with the turns of the rendered driving sequences (`cuvo.synthetic.trajectories`, up to
  ~12 deg of yaw per frame): yaw N(0, 1.5 deg) on half of the pairs and U(-15, 15) deg on the other half,
  and the step's chord turned by half the yaw, t_x = t_z sin(yaw / 2) + N(0, 0.03), as a car's is. Under
  `kitti` a turn beyond ~5 deg per frame is never seen, and a network trained on it under-turns.
- `highway`: a car at speed: t_z U(1, 3) m per frame (KITTI's highways at 10 Hz), yaw N(0, 2 deg) clipped
  to +-5 deg (sustained ramps), the chord turned by half the yaw; outdoor layouts.
- `handheld`: a hand-held camera, rotation-dominant: the rotation vector N(0, 4 deg) per axis clipped to
  +-15 deg, the translation any direction with a log-uniform length of 5 mm to 0.4 m (TUM RGB-D at 30 Hz
  up to frames a second apart); indoor layouts.
- `mixed`: per pair one of `driving` (35 %), `highway` (25 %), `handheld` (40 %), with its scenes.
Intrinsics: fx = fy = U(0.7, 1.5) * W/2 (horizontal field of view 67-110 deg; TartanAir's 320 at W=640 is
1.0, KITTI resized to 640 wide ~1.16), cx = W/2 + N(0, 0.02 W), cy = H/2 + N(0, 0.02 H) (clipped to
+-5 %), or fixed ones. `focal_range=(lo, hi)` draws fx / (W/2) log-uniformly from [lo, hi] instead: the
paper's centre crop of a real frame gives 2.67 for KITTI (1241x376 upscaled to height 448, 640 wide) and
1.62 for TUM RGB-D, outside the default range.
Flow = projection in camera 1 of the back-projected pixels minus the pixel grid (exact, float32);
valid = the point is in front of camera 1 and lands inside image 1 (occlusion is not tested unless
`occlusion=True`, which z-buffers the moved points onto the target grid: nearest pixel, 2 % tolerance).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from cuvo.data.sample import PairSample
from cuvo.synthetic import render as _render
from cuvo.synthetic.render import SKY_DEPTH
from cuvo.synthetic.trajectories import euler_to_matrix

MOTIONS = ("tartanair", "kitti", "driving", "highway", "handheld", "mixed")
LAYOUTS = ("room", "canyon", "open", "planes", "smooth")
_LAYOUT_P = {"tartanair": (0.3, 0.2, 0.15, 0.25, 0.1), "kitti": (0.0, 0.65, 0.35, 0.0, 0.0)}
_LAYOUT_P["driving"] = _LAYOUT_P["highway"] = _LAYOUT_P["kitti"]
_LAYOUT_P["handheld"] = (0.45, 0.0, 0.0, 0.35, 0.2)
_OUTDOOR = ("kitti", "driving", "highway")
"""The motions with outdoor road scenes (layouts, camera height and orientation)."""
MIXED = {"driving": 0.35, "highway": 0.25, "handheld": 0.4}
"""The motions of `mixed` and the share of pairs each gets."""


def pick_motion(rng: np.random.Generator, motion: str) -> str:
    """The motion of one pair: `motion` itself, or for "mixed" one of `MIXED` (drawn from `rng`; the other
    motions draw nothing, so their samples are those of earlier versions)."""
    if motion != "mixed":
        return motion
    names = list(MIXED)
    return names[int(rng.choice(len(names), p=list(MIXED.values())))]


def _rotvec_to_matrix(r: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(r))
    if theta < 1e-12:
        return np.eye(3)
    k = r / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def sample_motion(rng: np.random.Generator, motion: str) -> np.ndarray:
    """A random pair motion `T_c0_c1` (4,4) float64 (OpenCV frame) from the named distribution."""
    T = np.eye(4)
    if motion == "tartanair":
        d = rng.standard_normal(3) + np.array([0.0, 0.0, 1.0])
        d /= max(np.linalg.norm(d), 1e-9)
        T[:3, 3] = d * rng.uniform(0.0, 0.3)
        r = np.clip(rng.normal(0, np.radians(1.2), 3), -np.radians(5), np.radians(5))
    elif motion == "kitti":
        T[:3, 3] = [rng.normal(0, 0.03), rng.normal(0, 0.02), rng.uniform(0.5, 1.5)]
        r = np.array([rng.normal(0, np.radians(0.25)), np.clip(rng.normal(0, np.radians(1.5)), -np.radians(6),
                                                                np.radians(6)), rng.normal(0, np.radians(0.25))])
    elif motion == "driving":
        turning = rng.random() < 0.5
        yaw = rng.uniform(-np.radians(15), np.radians(15)) if turning else rng.normal(0, np.radians(1.5))
        t_z = rng.uniform(0.5, 1.5)
        T[:3, 3] = [t_z * np.sin(yaw / 2) + rng.normal(0, 0.03), rng.normal(0, 0.02), t_z]
        r = np.array([rng.normal(0, np.radians(0.25)), yaw, rng.normal(0, np.radians(0.25))])
    elif motion == "highway":
        yaw = np.clip(rng.normal(0, np.radians(2.0)), -np.radians(5), np.radians(5))
        t_z = rng.uniform(1.0, 3.0)
        T[:3, 3] = [t_z * np.sin(yaw / 2) + rng.normal(0, 0.03), rng.normal(0, 0.02), t_z]
        r = np.array([rng.normal(0, np.radians(0.3)), yaw, rng.normal(0, np.radians(0.3))])
    elif motion == "handheld":
        r = np.clip(rng.normal(0, np.radians(4.0), 3), -np.radians(15), np.radians(15))
        d = rng.standard_normal(3)
        d /= max(np.linalg.norm(d), 1e-9)
        T[:3, 3] = d * np.exp(rng.uniform(np.log(0.005), np.log(0.4)))
    else:
        raise ValueError(f"unknown motion {motion!r}; expected one of {MOTIONS}")
    T[:3, :3] = _rotvec_to_matrix(r)
    return T


def check_focal_range(focal_range) -> tuple[float, float] | None:
    """`focal_range` as (lo, hi) floats, or None; raises ValueError unless 0 < lo <= hi < 100."""
    if focal_range is None:
        return None
    try:
        lo, hi = (float(v) for v in focal_range)
    except (TypeError, ValueError):
        raise ValueError(f"focal_range must be (lo, hi), got {focal_range!r}") from None
    if not 0 < lo <= hi < 100:
        raise ValueError(f"focal_range must be (lo, hi) with 0 < lo <= hi < 100, got {focal_range}")
    return lo, hi


def sample_intrinsics(rng: np.random.Generator, H: int, W: int,
                      focal_range: tuple[float, float] | None = None) -> np.ndarray:
    """(4,) fx, fy, cx, cy: fx / (W/2) from U(0.7, 1.5), or log-uniform in `focal_range` (module docstring)."""
    if focal_range is None:
        f = rng.uniform(0.7, 1.5) * W / 2
    else:
        f = np.exp(rng.uniform(np.log(focal_range[0]), np.log(focal_range[1]))) * W / 2
    cx = W / 2 + np.clip(rng.normal(0, 0.02 * W), -0.05 * W, 0.05 * W)
    cy = H / 2 + np.clip(rng.normal(0, 0.02 * H), -0.05 * H, 0.05 * H)
    return np.array([f, f, cx, cy], np.float64)


def _smooth_1d(rng: np.random.Generator, n: int, knots: int) -> torch.Tensor:
    """(n,) smooth random curve with unit-ish amplitude (cubic interpolation of random knots)."""
    import cv2

    k = rng.standard_normal((knots, 1)).astype(np.float32)
    return torch.from_numpy(cv2.resize(k, (1, n), interpolation=cv2.INTER_CUBIC)[:, 0].copy())


def _cell_planes(rng: np.random.Generator, layout: str, motion: str) -> list[tuple[np.ndarray, float]]:
    """Planes (outward unit normal n in the scene frame (y down), distance d > 0 from the camera)."""
    planes = []
    if layout == "room":
        half = rng.uniform([1.5, 1.2, 1.5], [6.0, 2.5, 12.0])
        pos = rng.uniform(-half + 0.5, half - 0.5)
        for axis in range(3):
            for sign in (-1.0, 1.0):
                n = np.zeros(3)
                n[axis] = sign
                planes.append((n, float(half[axis] - sign * pos[axis])))
    elif layout in ("canyon", "open"):
        h = rng.uniform(1.4, 1.9) if motion in _OUTDOOR else rng.uniform(0.5, 3.0)
        planes.append((np.array([0.0, 1.0, 0.0]), h))  # ground below (y down)
        if layout == "canyon":
            for sign in (-1.0, 1.0):
                yaw = rng.normal(0, np.radians(5))
                planes.append((np.array([sign * np.cos(yaw), 0.0, np.sin(yaw)]), float(rng.uniform(3, 15))))
    elif layout == "planes":
        for _ in range(int(rng.integers(1, 6))):
            n = rng.standard_normal(3)
            n /= np.linalg.norm(n)
            planes.append((n, float(np.exp(rng.uniform(np.log(1.0), np.log(30.0))))))
    return planes


class FlowSampler(Dataset):
    """Random exact ground-truth flow pairs for stage-1 training (see the module docstring).

    Args:
        size: (H, W) of the flow.
        length: number of items.
        seed: base seed; item i depends only on (seed, i).
        motion: one of `MOTIONS`: the motion and scene distribution.
        intrinsics: None (random per item) or fixed (fx, fy, cx, cy).
        focal_range: (lo, hi) of fx / (W/2) for random intrinsics (log-uniform); None: U(0.7, 1.5).
        occlusion: also mark occluded pixels invalid (slower).
        max_boxes: upper bound of the number of boxes per depth field.
    """

    def __init__(self, size: tuple[int, int] = (448, 640), length: int = 10000, seed: int = 0,
                 motion: str = "tartanair", intrinsics=None, occlusion: bool = False, max_boxes: int = 4,
                 focal_range: tuple[float, float] | None = None):
        H, W = (int(s) for s in size)
        if H < 1 or W < 1:
            raise ValueError(f"size must be positive, got {size}")
        if length < 0:
            raise ValueError(f"length must be >= 0, got {length}")
        if motion not in MOTIONS:
            raise ValueError(f"unknown motion {motion!r}; expected one of {MOTIONS}")
        self.size = (H, W)
        self.length = int(length)
        self.seed = int(seed)
        self.motion = motion
        self.intrinsics = None if intrinsics is None else np.asarray(intrinsics, np.float64).reshape(4)
        self.focal_range = check_focal_range(focal_range)
        self.occlusion = bool(occlusion)
        self.max_boxes = int(max_boxes)
        self._u = torch.arange(W, dtype=torch.float32)
        self._v = torch.arange(H, dtype=torch.float32)
        self._work: list[torch.Tensor] | None = None  # scratch buffers, allocated on first use

    def _scratch(self) -> list[torch.Tensor]:
        if self._work is None:
            self._work = [torch.empty(self.size, dtype=torch.float32) for _ in range(3)]
        return self._work

    def __getstate__(self):  # scratch buffers are not pickled to DataLoader workers
        state = self.__dict__.copy()
        state["_work"] = None
        return state

    def __len__(self) -> int:
        return self.length

    def rng(self, index: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([self.seed, int(index)]))

    def __getitem__(self, index: int) -> PairSample:
        with _render.torch_threads(_render.THREADS):
            return self._item(index)

    def _item(self, index: int) -> PairSample:
        if not -self.length <= index < self.length:
            raise IndexError(f"index {index} out of range for FlowSampler of length {self.length}")
        index = int(index) % self.length
        rng = self.rng(index)
        H, W = self.size
        motion = pick_motion(rng, self.motion)
        intr = sample_intrinsics(rng, H, W, self.focal_range) if self.intrinsics is None else self.intrinsics.copy()
        T = sample_motion(rng, motion)
        w, layout = self._inverse_depth(rng, intr, motion)
        flow, valid = self._flow(w, intr, T)
        depth = w.reciprocal_()
        if self.occlusion:
            valid &= self._visible(flow, depth, T, intr)
        meta = {"dataset": "flow_sampler", "index": index, "seed": self.seed, "motion": motion,
                "layout": layout}
        return PairSample(image0=None, image1=None, intrinsics=torch.from_numpy(intr), T_c0_c1=torch.from_numpy(T),
                          flow=flow, valid=valid, depth0=depth, dynamic=torch.zeros(H, W, dtype=torch.bool),
                          meta=meta)

    # -------------------------------------------------------------------------------------------- depth
    def _inverse_depth(self, rng: np.random.Generator, intr: np.ndarray, motion: str) -> tuple[torch.Tensor, str]:
        H, W = self.size
        fx, fy, cx, cy = intr
        xs = (self._u - float(cx)) / float(fx)
        ys = (self._v - float(cy)) / float(fy)
        layout = str(rng.choice(LAYOUTS, p=_LAYOUT_P[motion]))
        # camera orientation in the scene
        if motion in _OUTDOOR:
            pitch, roll, yaw = rng.normal(0, np.radians(3)), rng.normal(0, np.radians(2)), rng.normal(0, np.radians(8))
        else:
            pitch, roll, yaw = rng.uniform(-0.5, 0.5), rng.uniform(-0.35, 0.35), rng.uniform(-np.pi, np.pi)
        R_s_c = euler_to_matrix(yaw, pitch, roll)[0]  # camera -> scene
        if layout == "smooth":
            mu = rng.uniform(np.log(1.5), np.log(40.0))
            sig = rng.uniform(0.2, 0.8)
            # w = exp(-(mu + sig (a(v) + b(u)))) = exp(-mu - sig a(v)) exp(-sig b(u)): an outer product
            ev = torch.exp_(_smooth_1d(rng, H, int(rng.integers(2, 6))).mul_(-sig).sub_(mu))
            eu = torch.exp_(_smooth_1d(rng, W, int(rng.integers(2, 8))).mul_(-sig))
            w = torch.outer(ev, eu)
        else:
            w = None
            tmp = self._scratch()[0]
            for n_s, d in _cell_planes(rng, layout, motion):
                n = R_s_c.T @ n_s  # normal in the camera frame
                row = (xs * float(n[0] / d)).unsqueeze(0)
                col = (ys * float(n[1] / d) + float(n[2] / d)).unsqueeze(1)
                if w is None:
                    w = col + row
                else:
                    torch.maximum(w, torch.add(col, row, out=tmp), out=w)
        # boxes in view
        n_boxes = int(rng.integers(0, self.max_boxes + 1))
        hfov = np.arctan(W / 2 / fx)
        vfov = np.arctan(H / 2 / fy)
        for _ in range(n_boxes):
            z = float(np.exp(rng.uniform(np.log(1.5), np.log(40.0 if motion in _OUTDOOR else 25.0))))
            x = z * np.tan(rng.uniform(-hfov, hfov))
            y = z * np.tan(rng.uniform(-vfov, vfov))
            half = z * rng.uniform(0.05, 0.3, 3)
            centre = np.array([x, y, z])
            Rb = euler_to_matrix(rng.uniform(-np.pi, np.pi), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))[0]
            if np.linalg.norm(centre) - np.linalg.norm(half) < 0.5:
                continue
            self._draw_box(w, centre, half, Rb, intr)
        # smooth multiplicative perturbation of depth
        if rng.random() < 0.5:
            s1, s2, s3 = rng.uniform(0, 0.15, 3)
            w.mul_(torch.exp_(_smooth_1d(rng, H, int(rng.integers(2, 6))).mul_(s1)).unsqueeze(1))
            w.mul_(torch.exp_(_smooth_1d(rng, W, int(rng.integers(2, 8))).mul_(s2)).unsqueeze(0))
            # and a product term, to first order: w *= 1 + s3 a(v) b(u)
            prod = torch.mul(_smooth_1d(rng, H, int(rng.integers(2, 5))).mul_(s3).unsqueeze(1),
                             _smooth_1d(rng, W, int(rng.integers(2, 5))).unsqueeze(0), out=self._scratch()[0])
            w.mul_(prod.add_(1.0))
        w.clamp_min_(1.0 / SKY_DEPTH)  # sky
        return w, layout

    def _draw_box(self, w: torch.Tensor, centre: np.ndarray, half: np.ndarray, R: np.ndarray, intr) -> None:
        """Z-buffer a box (camera frame, the camera outside it) into inverse depth w, slab method: along a ray the
        box is entered at the farthest front plane and left at the nearest back plane, so in inverse depth
        A_k = n_k.r / d_k the hit is inv_in = min(front A_k) where inv_in > 0 and inv_in >= max(back A_k)."""
        H, W = self.size
        fx, fy, cx, cy = (float(v) for v in intr)
        corners = centre + (np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half) @ R.T
        if corners[:, 2].min() > 1e-3:
            u, v = fx * corners[:, 0] / corners[:, 2] + cx, fy * corners[:, 1] / corners[:, 2] + cy
            u0, u1 = max(int(np.floor(u.min())), 0), min(int(np.ceil(u.max())) + 1, W)
            v0, v1 = max(int(np.floor(v.min())), 0), min(int(np.ceil(v.max())) + 1, H)
        else:
            u0, u1, v0, v1 = 0, W, 0, H
        if u1 <= u0 or v1 <= v0:
            return
        xs = (self._u[u0:u1] - cx) / fx
        ys = (self._v[v0:v1] - cy) / fy
        shape = (v1 - v0, u1 - u0)
        bufs = [b[: shape[0] * shape[1]].view(shape) for b in _render._scratch(H * W, 4)]
        inv_in, inv_out, tmp = bufs[0], bufs[1], bufs[2]
        first_front = first_back = True
        for k in range(3):
            for sign in (-1.0, 1.0):
                n = sign * R[:, k]
                d = float(n @ centre + half[k])  # plane n.X = d, outward normal n
                col = (ys * float(n[1] / d)).add_(float(n[2] / d)).unsqueeze(1)
                row = (xs * float(n[0] / d)).unsqueeze(0)
                if d < 0:  # front plane (the camera is outside it)
                    if first_front:
                        torch.add(col, row, out=inv_in)
                        first_front = False
                    else:
                        torch.minimum(inv_in, torch.add(col, row, out=tmp), out=inv_in)
                else:
                    if first_back:
                        torch.add(col, row, out=inv_out)
                        first_back = False
                    else:
                        torch.maximum(inv_out, torch.add(col, row, out=tmp), out=inv_out)
        if first_front:  # the camera is inside the box: not drawn
            return
        if not first_back:
            inv_in.masked_fill_(inv_in < inv_out, 0.0)
        target = w[v0:v1, u0:u1]
        torch.maximum(target, inv_in, out=target)

    # --------------------------------------------------------------------------------------------- flow
    def _flow(self, w: torch.Tensor, intr: np.ndarray, T_c0_c1: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Flow and validity from inverse depth w: X1 = z (R r + t w) with R, t of T_c1_c0, projected as
        u1 = (fx X1 + cx Z1) / Z1; every term is an affine map of the pixel grid plus a multiple of w."""
        H, W = self.size
        fx, fy, cx, cy = (float(v) for v in intr)
        T10 = np.linalg.inv(T_c0_c1)
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
        M, m = K @ T10[:3, :3], K @ T10[:3, 3]  # rows: numerators of u1, v1 and the denominator Z1 / z
        xs = (self._u - cx) / fx
        ys = (self._v - cy) / fy

        def affine(i: int, out: torch.Tensor) -> torch.Tensor:  # M_i . r + m_i w
            col = (ys * float(M[i, 1])).add_(float(M[i, 2])).unsqueeze(1)
            row = (xs * float(M[i, 0])).unsqueeze(0)
            return torch.add(col, row, out=out).add_(w, alpha=float(m[i]))

        flow = torch.empty(2, H, W, dtype=torch.float32)
        tmp0, tmp1, tmp2 = self._scratch()
        nz = affine(2, tmp0)
        inv = torch.reciprocal(nz, out=tmp1)
        u1 = affine(0, flow[0]).mul_(inv)
        v1 = affine(1, flow[1]).mul_(inv)
        # valid <=> in front of camera 1 (nz > 0, as z1 = z * nz) and inside [0, W-1] x [0, H-1]
        cu, cv = (W - 1) / 2, (H - 1) / 2
        d = torch.sub(u1, cu, out=tmp1).abs_().mul_(1 / cu)
        torch.maximum(d, torch.sub(v1, cv, out=tmp2).abs_().mul_(1 / cv), out=d)
        valid = (d <= 1.0).logical_and_(nz > 1e-6)
        u1.sub_(self._u.unsqueeze(0))
        v1.sub_(self._v.unsqueeze(1))
        return flow, valid

    def _visible(self, flow: torch.Tensor, depth: torch.Tensor, T_c0_c1: np.ndarray, intr: np.ndarray) -> torch.Tensor:
        """Z-buffer test: the moved point is not behind another moved point landing on the same pixel."""
        H, W = self.size
        fx, fy, cx, cy = (float(v) for v in intr)
        T10 = np.linalg.inv(T_c0_c1)
        xs = ((self._u - cx) / fx).unsqueeze(0)
        ys = ((self._v - cy) / fy).unsqueeze(1)
        z1 = depth * (float(T10[2, 0]) * xs + float(T10[2, 1]) * ys + float(T10[2, 2])) + float(T10[2, 3])
        iu = torch.round(flow[0] + self._u.unsqueeze(0)).clamp_(0, W - 1).long()
        iv = torch.round(flow[1] + self._v.unsqueeze(1)).clamp_(0, H - 1).long()
        target = (iv * W + iu).reshape(-1)
        zbuf = torch.full((H * W,), float("inf"))
        zbuf.scatter_reduce_(0, target, torch.where(z1 > 0, z1, float("inf")).reshape(-1), reduce="amin")
        return (z1.reshape(-1) <= zbuf[target] * 1.02).reshape(H, W)
