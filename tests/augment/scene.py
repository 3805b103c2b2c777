"""A tiny analytic ray-cast scene for the geometric proofs of the analogy transforms (the tests of `cuvo.augment`).

Not a dataset (that is `cuvo.synthetic`): a ground plane, walls and boxes with smooth procedural colour,
rendered per pixel by exact ray casting. It takes any linear camera-to-world map, including the reflected
(improper) cameras that a mirrored image corresponds to, so the "transformed scene" of every transform can be
rendered directly: mirrored camera `C M`, rolled camera `C Qᵀ` with the transformed intrinsics.

World axes are OpenCV-like (y down): the ground is the plane y = +ground (below a camera at the origin).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from cuvo.augment.functional import backward_flow_from_depth
from cuvo.data.sample import PairSample
from cuvo.geometry.se3 import se3_inverse


@dataclass
class AnalyticScene:
    """Planes `n·X = d` and axis-aligned boxes `(lo, hi)`, each with a colour phase."""

    planes: list[tuple[tuple[float, float, float], float]] = field(default_factory=list)
    boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]] = field(default_factory=list)
    seed: int = 0

    ref_focal: float = 320.0
    """Focal (pixels) at which the texture is band-limited: every sinusoid fades out where its period, seen
    from the world origin, would drop below a few pixels, so images can be resampled without aliasing. The
    fade depends only on the world point, so all views of a point agree."""

    def _colour(self, points: torch.Tensor, surface: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
        """(N,3) world points, (N,) surface ids, (N,3) unit normals -> (N,3) RGB in [0,255]."""
        g = torch.Generator().manual_seed(self.seed)
        n_surf = len(self.planes) + len(self.boxes) + 1
        sid = surface.clamp(0, n_surf - 1)
        base = 60 + 140 * torch.rand(n_surf, 3, generator=g, dtype=torch.float64)
        out = base[sid]
        dist = points.norm(dim=1).clamp_min(1e-6)
        cos = (points * normals).sum(1).abs() / dist  # foreshortening seen from the origin
        for k in range(4):
            wavelength = 0.5 * 2.0**k
            w = torch.randn(3, 3, generator=g, dtype=torch.float64)
            w = w / w.norm(dim=1, keepdim=True) * (2 * math.pi / wavelength)
            phase = 2 * math.pi * torch.rand(n_surf, 3, generator=g, dtype=torch.float64)
            period_px = wavelength * self.ref_focal * cos.clamp_min(0.05) / dist
            fade = torch.exp(-((8.0 / period_px) ** 2))
            amp = 40.0 / (1 + 0.5 * k)
            out = out + amp * fade.unsqueeze(1) * torch.sin(points @ w.T + phase[sid])
        return out.clamp(0, 255)

    def render(self, C_w_c: torch.Tensor, o_w: torch.Tensor, K, size: tuple[int, int], shade: bool = True):
        """Ray-cast one view.

        Args:
            C_w_c: (3,3) camera-to-world linear map (a rotation, or a rotation times a reflection).
            o_w: (3,) camera centre in the world. K: (4,) `fx, fy, cx, cy`. size: (H, W).
        Returns:
            (depth (H,W) float64 z-depth, inf where nothing is hit; image (3,H,W) float32 in [0,255]).
        """
        H, W = size
        fx, fy, cx, cy = (float(x) for x in torch.as_tensor(K).reshape(-1))
        v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64), indexing="ij")
        rays_c = torch.stack([(u - cx) / fx, (v - cy) / fy, torch.ones_like(u)], -1).reshape(-1, 3)
        C = torch.as_tensor(C_w_c, dtype=torch.float64)
        o = torch.as_tensor(o_w, dtype=torch.float64)
        d = rays_c @ C.T  # world direction with camera-z component 1: the hit parameter is the z-depth
        best = torch.full((d.shape[0],), float("inf"), dtype=torch.float64)
        surface = torch.full((d.shape[0],), -1, dtype=torch.long)
        normals = torch.zeros_like(d)
        eye = torch.eye(3, dtype=torch.float64)
        for i, (n, dist) in enumerate(self.planes):
            n = torch.tensor(n, dtype=torch.float64)
            denom = d @ n
            t = (dist - o @ n) / torch.where(denom.abs() < 1e-12, torch.full_like(denom, 1e-12), denom)
            hit = (t > 1e-6) & (t < best)
            best = torch.where(hit, t, best)
            surface = torch.where(hit, torch.full_like(surface, i), surface)
            normals = torch.where(hit.unsqueeze(1), n.expand_as(normals), normals)
        for j, (lo, hi) in enumerate(self.boxes):
            lo_t, hi_t = torch.tensor(lo, dtype=torch.float64), torch.tensor(hi, dtype=torch.float64)
            safe = torch.where(d.abs() < 1e-12, torch.full_like(d, 1e-12), d)
            t1, t2 = (lo_t - o) / safe, (hi_t - o) / safe
            near = torch.minimum(t1, t2)
            tmin, axis = near.max(1)
            tmax = torch.maximum(t1, t2).amin(1)
            hit = (tmax >= tmin) & (tmin > 1e-6) & (tmin < best)
            best = torch.where(hit, tmin, best)
            surface = torch.where(hit, torch.full_like(surface, len(self.planes) + j), surface)
            normals = torch.where(hit.unsqueeze(1), eye[axis], normals)
        points = o + best.clamp(max=1e6).unsqueeze(1) * d
        colour = self._colour(points, surface, normals)
        if shade:  # gentle distance fog so depth edges stay visible
            colour = colour * (0.75 + 0.25 * torch.exp(-best.clamp(max=1e3) / 30.0)).unsqueeze(1)
        colour = torch.where((surface >= 0).unsqueeze(1), colour, torch.full_like(colour, 200.0))
        depth = torch.where(surface >= 0, best, torch.full_like(best, float("inf"))).reshape(H, W)
        image = colour.T.reshape(3, H, W).to(torch.float32)
        return depth, image


def default_scene(seed: int = 0) -> AnalyticScene:
    """A street-like box world: ground, far wall, side walls, and boxes at 3-20 m in front of the origin."""
    g = torch.Generator().manual_seed(seed)
    boxes = []
    for _ in range(7):
        x = float(torch.empty(1).uniform_(-6, 6, generator=g))
        z = float(torch.empty(1).uniform_(4, 22, generator=g))
        sx, sy, sz = (float(torch.empty(1).uniform_(0.4, 1.6, generator=g)) for _ in range(3))
        boxes.append(((x - sx, 1.5 - 2 * sy, z - sz), (x + sx, 1.5, z + sz)))
    planes = [((0.0, 1.0, 0.0), 1.5), ((0.0, 0.0, 1.0), 60.0), ((1.0, 0.0, 0.0), -12.0), ((1.0, 0.0, 0.0), 12.0),
              ((0.0, 0.0, 1.0), -30.0)]
    return AnalyticScene(planes=planes, boxes=boxes, seed=seed)


def pose(R: torch.Tensor, t) -> torch.Tensor:
    T = torch.eye(4, dtype=torch.float64)
    T[:3, :3] = torch.as_tensor(R, dtype=torch.float64)
    T[:3, 3] = torch.as_tensor(t, dtype=torch.float64)
    return T


def render_pair(
    scene: AnalyticScene,
    T_w_c0: torch.Tensor,
    T_w_c1: torch.Tensor,
    K,
    size: tuple[int, int],
    images: bool = True,
    flow: bool = True,
    meta: dict | None = None,
) -> PairSample:
    """Render a pair and its ground truth: images, depth of both frames, rigid flow with a valid mask
    (in front, in view, visible in frame 1 by a z-test), `T_c0_c1 = inv(T_w_c0) T_w_c1`.

    `T_w_c*` may carry an improper 3x3 block (mirrored cameras); `T_c0_c1` is then still a rigid motion.
    """
    K = torch.as_tensor(K, dtype=torch.float64)
    depth0, image0 = scene.render(T_w_c0[:3, :3], T_w_c0[:3, 3], K, size)
    depth1, image1 = scene.render(T_w_c1[:3, :3], T_w_c1[:3, 3], K, size)
    T = torch.linalg.inv(T_w_c0) @ T_w_c1
    T[3] = torch.tensor([0, 0, 0, 1], dtype=torch.float64)
    f, v = None, None
    if flow:
        f, v = backward_flow_from_depth(depth0[None], se3_inverse(T[None]), K[None], depth1[None])
        f, v = f[0].to(torch.float32), v[0]
    return PairSample(
        image0=image0 if images else None,
        image1=image1 if images else None,
        intrinsics=K.clone(),
        T_c0_c1=T,
        flow=f,
        valid=v,
        depth0=depth0.to(torch.float32),
        depth1=depth1.to(torch.float32),
        meta=dict(meta or {}),
    )


def look_pose(yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0, position=(0.0, 0.0, 0.0)) -> torch.Tensor:
    """T_w_c of a camera at `position` turned by yaw (about y, down), pitch (about x), roll (about z)."""
    def rot(axis, a):
        c, s = math.cos(a), math.sin(a)
        R = torch.eye(3, dtype=torch.float64)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        return R

    return pose(rot(1, yaw) @ rot(0, pitch) @ rot(2, roll), position)


def mirrored_pose(T_w_c: torch.Tensor, axis: str) -> torch.Tensor:
    """Camera-to-world map of the mirrored camera: `T_w_c M` (improper), M = diag(-1,1,1) or diag(1,-1,1)."""
    M = torch.eye(4, dtype=torch.float64)
    i = 0 if axis == "horizontal" else 1
    M[i, i] = -1
    return T_w_c @ M


def rolled_pose(T_w_c: torch.Tensor, theta: float) -> torch.Tensor:
    """Pose of the camera rolled for a picture turned by `theta` (counter-clockwise as displayed): X' = Q X, so
    `T_w_c' = T_w_c Qᵀ`."""
    c, s = math.cos(theta), math.sin(theta)
    Q = torch.eye(4, dtype=torch.float64)
    Q[0, 0], Q[0, 1], Q[1, 0], Q[1, 1] = c, s, -s, c
    return T_w_c @ Q.T


def standard_setup(size: tuple[int, int] = (224, 320), kind: str = "mixed", seed: int = 0):
    """(scene, T_w_c0, T_w_c1, K) of a test pair: f = 0.5 W (TartanAir's 320 at 640), principal point at the
    image centre. `kind`: ``"mixed"`` (translation and rotation about all axes), ``"forward"`` (driving-like),
    ``"rotation"`` (nearly pure rotation)."""
    H, W = size
    K = torch.tensor([0.5 * W, 0.5 * W, (W - 1) / 2, (H - 1) / 2], dtype=torch.float64)
    T0 = look_pose(0.02, -0.03, 0.01, (0.1, 0.0, 0.0))
    if kind == "mixed":
        T1 = look_pose(0.07, -0.01, 0.04, (0.3, -0.05, 0.45))
    elif kind == "forward":
        T1 = look_pose(0.05, -0.03, 0.01, (0.12, 0.0, 1.0))
    elif kind == "rotation":
        T1 = look_pose(0.08, 0.02, 0.03, (0.11, 0.005, 0.01))
    else:
        raise ValueError(f"unknown kind {kind!r}")
    scene = default_scene(seed)
    scene.ref_focal = float(K[0])  # band-limit the texture for this camera
    return scene, T0, T1, K
