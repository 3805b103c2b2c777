"""CPU renderer: vectorised ray casting of textured rectangles, exact flow and TartanAir occlusion codes.

Ray casting. For a pinhole camera a pixel (u, v) has the ray r = ((u - cx)/fx, (v - cy)/fy, 1) (z-depth
parametrisation X = z r). For a rectangle on the plane n.X = d (camera frame) the inverse depth
1/z = n.r / d is an affine function of (u, v), and so are the rectangle coordinates multiplied by it, so
the hit test of one rectangle over its screen bounding box is three affine maps and a few comparisons; a
z-buffer over inverse depth keeps the nearest. Back faces and rectangles outside the view are culled.

Shading: mip-mapped texture lookup at each hit's (u, v) surface coordinates (trilinear, level from the
pixel footprint), Lambert lighting from a sun and point lights plus ambient light, emissive lamps, and a
sky (gradient + cloud layer, a function of the ray direction only) behind everything outdoors, at z-depth
`SKY_DEPTH`.

Flow (frame 0 -> frame 1): every pixel's 3D point (from its rendered depth) is moved with the camera
motion `T_c1_c0 = inv(T_w_c1) T_w_c0` (static scene and sky) or with its object's own motion
(`inv(T_w_c1) T_w_o(t1) inv(T_w_o(t0)) T_w_c0`) and projected into camera 1: exact by construction.
Mask codes (TartanAir): 0 valid, 1 cross-occlusion (hidden in frame 1 behind another object), 10
self-occlusion (hidden behind the same object), 100 out of view (outside image 1 or behind camera 1).
Hidden = a rectangle other than the point's own covers its exact (sub-pixel) target position in frame 1,
nearer than the point (relative tolerance 1 %); the candidates are the rectangles seen at the 4 pixels
around the target, and the nearest occluder's object decides self vs cross;
pixels of moving objects additionally carry the flag `MASK_MOVING` (128), so `mask == 0` means "valid and
static" and `mask & 127` is TartanAir's code.
"""

from __future__ import annotations

import functools
import threading
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch

from cuvo.synthetic.scene import QuadSet, Scene

SKY_DEPTH = 1000.0
"""z-depth (m) written for sky pixels."""
MASK_VALID, MASK_CROSS_OCCLUSION, MASK_SELF_OCCLUSION, MASK_OUT_OF_VIEW = 0, 1, 10, 100
MASK_MOVING = 128
"""Flag bit OR-ed into the code of pixels that belong to an independently moving object."""
OCCLUSION_TOLERANCE = 0.01
"""A point is hidden in frame 1 if another rectangle covers its exact target position at a depth below
(1 - tol) times its own depth there (relative: it absorbs float rounding and near-coplanar neighbours)."""
NEAR = 1e-3
THREADS: int | None = 1
"""torch intra-op threads while rendering, computing flow and sampling (restored afterwards; None = leave torch's
setting). The work is many frame-sized elementwise ops, where intra-op threads gain little and, on a busy
machine, lose a lot; parallelise by running sequences or DataLoader workers side by side instead."""


@contextmanager
def torch_threads(n: int | None):
    """Run a block with `n` torch intra-op threads (None: unchanged)."""
    old = torch.get_num_threads()
    if n is None or n == old:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _threaded(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with torch_threads(THREADS):
            return fn(*args, **kwargs)
    return wrapper


def decode_mask(mask) -> tuple[np.ndarray, np.ndarray]:
    """TartanAir-style mask (H,W) uint8 -> (valid (H,W) bool: code 0 ignoring the moving flag,
    dynamic (H,W) bool: the moving flag)."""
    mask = np.asarray(mask)
    return (mask & 127) == 0, (mask & MASK_MOVING) != 0


@dataclass
class View:
    """One rendered frame (numpy)."""

    image: np.ndarray  # (H,W,3) uint8 RGB
    depth: np.ndarray  # (H,W) float32 z-depth in metres (sky: SKY_DEPTH)
    prim: np.ndarray  # (H,W) int32 rectangle index in `scene.quads_at(time)`, -1 = sky / nothing
    group: np.ndarray  # (H,W) int32 object group, -1 = sky
    owner: np.ndarray  # (H,W) int32 0 = static (or sky), k = moving object k
    T_w_c: np.ndarray  # (4,4) float64 camera-to-world (OpenCV camera)
    intrinsics: np.ndarray  # (4,) float64 fx, fy, cx, cy
    time: float
    coef: np.ndarray | None = None  # (Q,9) float64 per-rectangle affine maps (inverse depth A, S*A, R*A) in (u, v)
    quad_group: np.ndarray | None = None  # (Q,) int64 object group of each rectangle

    @property
    def size(self) -> tuple[int, int]:
        return self.depth.shape

    @property
    def seg(self) -> np.ndarray:
        """(H,W) uint8 object ids: 0 = sky, 1 = static scene, 1 + k = moving object k."""
        seg = np.where(self.prim < 0, 0, 1 + self.owner)
        return np.clip(seg, 0, 255).astype(np.uint8)


def _clip_near(poly: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex polygon (k,3) to z >= near."""
    out = []
    k = len(poly)
    for i in range(k):
        p, q = poly[i], poly[(i + 1) % k]
        pin, qin = p[2] >= near, q[2] >= near
        if pin:
            out.append(p)
        if pin != qin:
            s = (near - p[2]) / (q[2] - p[2])
            out.append(p + s * (q - p))
    return np.array(out).reshape(-1, 3)


@dataclass
class _Raster:
    inv_z: torch.Tensor  # (H,W) float32, 0 where nothing was hit
    prim: torch.Tensor | None  # (H,W) int64, -1 where nothing was hit
    coef: np.ndarray  # (Q,9) affine coefficients of A (inverse depth), S, R (surface coordinates times A)
    dn: np.ndarray  # (Q,) plane offsets n.X = dn in the camera frame
    n_cam: np.ndarray  # (Q,3)


def rasterize(quads: QuadSet, T_c_w: np.ndarray, intr, H: int, W: int, background_inv_z: float = 0.0,
              target: torch.Tensor | None = None, with_prim: bool = True) -> _Raster:
    """Z-buffer of rectangles seen by a camera (OpenCV, `T_c_w` world-to-camera) with intrinsics (fx, fy, cx, cy).

    `target`: an (H,W) float32 inverse-depth buffer to draw into in place (instead of a new one filled with
    `background_inv_z`); `with_prim=False` skips the rectangle-index map (then `prim` is None)."""
    fx, fy, cx, cy = (float(v) for v in intr)
    R, t = T_c_w[:3, :3], T_c_w[:3, 3]
    o = quads.origin @ R.T + t
    a = quads.edge_a @ R.T
    b = quads.edge_b @ R.T
    n = np.cross(a, b)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    dn = np.einsum("qi,qi->q", n, o)
    Q = len(o)
    # affine coefficients in (u, v): value = cu * u + cv * v + c0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dn
        Au, Av = n[:, 0] / fx * inv, n[:, 1] / fy * inv
        A0 = (n[:, 2] - n[:, 0] * cx / fx - n[:, 1] * cy / fy) * inv
        coef = np.empty((Q, 9))
        coef[:, 0], coef[:, 1], coef[:, 2] = Au, Av, A0
        for k, e in ((3, a), (6, b)):
            e2 = np.einsum("qi,qi->q", e, e)
            eo = np.einsum("qi,qi->q", e, o)
            coef[:, k] = (e[:, 0] / fx - eo * Au) / e2
            coef[:, k + 1] = (e[:, 1] / fy - eo * Av) / e2
            coef[:, k + 2] = (e[:, 2] - e[:, 0] * cx / fx - e[:, 1] * cy / fy - eo * A0) / e2
    corners = np.stack([o, o + a, o + a + b, o + b], axis=1)  # (Q,4,3) polygon order
    z = corners[..., 2]
    visible = (dn < -1e-9) & (z.max(axis=1) > NEAR)
    inv_z = torch.full((H, W), float(background_inv_z), dtype=torch.float32) if target is None else target
    prim = torch.full((H, W), -1, dtype=torch.int64) if with_prim else None
    if not visible.any():
        return _Raster(inv_z, prim, coef, dn, n)
    idx = np.nonzero(visible)[0]
    # screen bounding boxes: project corners directly where all are in front, clip the others
    bbox = np.empty((len(idx), 4))
    allfront = z[idx].min(axis=1) > NEAR
    pc = corners[idx]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = fx * pc[..., 0] / pc[..., 2] + cx
        v = fy * pc[..., 1] / pc[..., 2] + cy
    bbox[:, 0], bbox[:, 1], bbox[:, 2], bbox[:, 3] = u.min(1), u.max(1), v.min(1), v.max(1)
    for j in np.nonzero(~allfront)[0]:
        poly = _clip_near(pc[j], NEAR)
        if len(poly) < 3:
            bbox[j] = (1, 0, 1, 0)
            continue
        pu = fx * poly[:, 0] / poly[:, 2] + cx
        pv = fy * poly[:, 1] / poly[:, 2] + cy
        bbox[j] = (pu.min(), pu.max(), pv.min(), pv.max())
    u0 = np.clip(np.floor(bbox[:, 0]), 0, W).astype(np.int64)
    u1 = np.clip(np.ceil(bbox[:, 1]) + 1, 0, W).astype(np.int64)
    v0 = np.clip(np.floor(bbox[:, 2]), 0, H).astype(np.int64)
    v1 = np.clip(np.ceil(bbox[:, 3]) + 1, 0, H).astype(np.int64)
    us, vs = _aranges(W), _aranges(H)
    coefs = coef.astype(np.float32).tolist()
    scratch = _scratch(H * W, 4)
    # front-to-back order (by nearest corner) lets later, farther rectangles fail the depth test early
    order = np.argsort(-np.where(allfront, 1.0 / np.maximum(z[idx].min(axis=1), NEAR), 1.0 / NEAR))
    boxes = np.stack([u0, u1, v0, v1], axis=1)[order].tolist()
    for j, (a0, a1, b0, b1) in zip(order.tolist(), boxes):
        if a1 <= a0 or b1 <= b0:
            continue
        q = int(idx[j])
        c = coefs[q]
        uu, vv = us[a0:a1], vs[b0:b1]
        shape = (b1 - b0, a1 - a0)
        bufA, bufS, bufR, bufT = (b[: shape[0] * shape[1]].view(shape) for b in scratch)
        A = torch.add((vv * c[1]).add_(c[2]).unsqueeze(1), uu * c[0], out=bufA)
        S = torch.add((vv * c[4]).add_(c[5]).unsqueeze(1), uu * c[3], out=bufS)
        Rr = torch.add((vv * c[7]).add_(c[8]).unsqueeze(1), uu * c[6], out=bufR)
        # inside the rectangle <=> min(S, A - S, R, A - R) >= 0 (with A > 0)
        torch.minimum(S, torch.sub(A, S, out=bufT), out=S)
        torch.minimum(Rr, torch.sub(A, Rr, out=bufT), out=Rr)
        torch.minimum(S, Rr, out=S)
        A.masked_fill_(S < 0, 0.0)
        best = inv_z[b0:b1, a0:a1]
        if prim is not None:
            prim[b0:b1, a0:a1].masked_fill_(A > best, q)
        torch.maximum(best, A, out=best)
    return _Raster(inv_z, prim, coef, dn, n)


_LOCAL = threading.local()


@functools.lru_cache(maxsize=16)
def _aranges(n: int) -> torch.Tensor:
    return torch.arange(n, dtype=torch.float32)


def _scratch(numel: int, count: int) -> list[torch.Tensor]:
    """Per-thread float32 scratch buffers of at least `numel` elements (reused across calls)."""
    bufs = getattr(_LOCAL, "bufs", None)
    if bufs is None or len(bufs) < count or bufs[0].numel() < numel:
        bufs = _LOCAL.bufs = [torch.empty(numel, dtype=torch.float32) for _ in range(count)]
    return bufs


class _PixelGrid:
    """Per-pixel constants of a camera (flattened H*W): u, v, ray x/y (float32 and float64), log2 |ray|."""

    def __init__(self, H: int, W: int, intr):
        fx, fy, cx, cy = (float(v) for v in intr)
        v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64),
                              indexing="ij")
        self.u64, self.v64 = u.reshape(-1), v.reshape(-1)
        self.rx64, self.ry64 = (self.u64 - cx) / fx, (self.v64 - cy) / fy
        self.u, self.v = self.u64.float(), self.v64.float()
        self.rx, self.ry = self.rx64.float(), self.ry64.float()
        self.log2_r = (0.5 * torch.log2(self.rx64 ** 2 + self.ry64 ** 2 + 1)).float()


_GRID_CACHE: dict = {}


def _pixel_grid(H: int, W: int, intr) -> _PixelGrid:
    key = (H, W) + tuple(float(v) for v in intr)
    grid = _GRID_CACHE.get(key)
    if grid is None:
        if len(_GRID_CACHE) > 8:
            _GRID_CACHE.clear()
        grid = _GRID_CACHE[key] = _PixelGrid(H, W, intr)
    return grid


def _shade_table(quads: QuadSet, ras: _Raster, light, intr, lod_bias: float) -> torch.Tensor:
    """(20,Q+1) float32 per-rectangle constants gathered per pixel by the shader (rows documented inline);
    the extra last column (all zeros) serves the pixels that hit nothing."""
    fx, fy = float(intr[0]), float(intr[1])
    Q = len(quads)
    la = np.linalg.norm(quads.edge_a, axis=1)
    lb = np.linalg.norm(quads.edge_b, axis=1)
    tpm = 0.5 * (quads.uv_scale[:, 0] / la + quads.uv_scale[:, 1] / lb)
    n_w = quads.normal
    gain = quads.tint * light.exposure
    lit = ~quads.emissive
    sun = np.maximum(n_w @ light.sun_dir, 0.0)[:, None] * light.sun_colour + light.ambient
    gain[lit] = gain[lit] * sun[lit]
    table = np.zeros((20, Q + 1))
    table[0:3, :Q] = (ras.coef[:, 3:6] * quads.uv_scale[:, :1]).T  # texel u = (c0 u + c1 v + c2) z + off_u
    table[3, :Q] = quads.uv_offset[:, 0]
    table[4:7, :Q] = (ras.coef[:, 6:9] * quads.uv_scale[:, 1:2]).T
    table[7, :Q] = quads.uv_offset[:, 1]
    table[8, :Q] = np.log2(tpm) - 0.5 * np.log2(fx * fy) + lod_bias  # level of detail constant
    with np.errstate(divide="ignore"):
        table[9, :Q] = np.log2(np.abs(ras.dn))
    table[10:13, :Q] = gain.T
    table[13:16, :Q] = ras.n_cam.T
    table[16, :Q] = lit
    table[17, :Q] = np.log2(quads.detail[:, 0])  # detail layer: coordinate scale (log2) and strength / 128
    table[18, :Q] = quads.detail[:, 0]
    table[19, :Q] = quads.detail[:, 1] / 128.0
    return torch.from_numpy(np.nan_to_num(table, posinf=0.0, neginf=0.0).astype(np.float32))


_LOG2_MIN_COS = float(np.log2(0.02))


def _shade_points(scene: Scene, quads: QuadSet, table: torch.Tensor, q: torch.Tensor, A: torch.Tensor,
                  u: torch.Tensor, v: torch.Tensor, rx: torch.Tensor, ry: torch.Tensor, lr: torch.Tensor,
                  T_c_w: np.ndarray) -> torch.Tensor:
    """Colours (3,P) of surface hits: rectangle q (P,) (Q = none: black), inverse depth A, pixel position
    (u, v), ray (rx, ry, 1) and log2 |ray| `lr` of each point."""
    light = scene.lighting
    z = torch.reciprocal(A)
    T = table.index_select(1, q)
    tu = torch.addcmul(T[2], T[0], u).addcmul_(T[1], v).mul_(z).add_(T[3])
    tv = torch.addcmul(T[6], T[4], u).addcmul_(T[5], v).mul_(z).add_(T[7])
    la = torch.log2(A)
    # footprint of a pixel in texels: tpm * range / f, stretched by 1/sqrt(cos) at oblique incidence
    log_cos = (T[9] + la).sub_(lr).clamp_(_LOG2_MIN_COS, 0.0)
    lod = (T[8] - la).add_(lr).sub_(log_cos, alpha=0.5)
    tex = torch.from_numpy(np.append(quads.tex, 0)).index_select(0, q)
    image = scene.textures.sample(tex, tu, tv, lod)
    if scene.detail is not None:  # fine grain: colour *= 1 + strength * (grain / 128 - 1)
        k = T[18]
        grain = scene.detail.sample(torch.zeros_like(tex), tu.mul_(k), tv.mul_(k), lod.add_(T[17]))[0]
        image.mul_(grain.sub_(128.0).mul_(T[19]).add_(1.0))
    shade = T[10:13]
    if light.point_lights:
        X = torch.stack([rx * z, ry * z, z])
        extra = torch.zeros_like(X)
        for pos, col, radius in light.point_lights:
            Lc = torch.from_numpy((T_c_w[:3, :3] @ pos + T_c_w[:3, 3]).astype(np.float32)).view(3, 1)
            d = Lc - X
            dist2 = (d * d).sum(0)
            ndl = (T[13:16] * d).sum(0).mul_(torch.rsqrt(dist2)).clamp_min_(0)
            ndl.div_(dist2.mul_(1.0 / float(radius) ** 2).add_(1.0)).mul_(light.exposure)
            extra.addcmul_(torch.from_numpy(np.asarray(col, np.float32)).view(3, 1), ndl.unsqueeze(0))
        tint = torch.from_numpy(np.append(quads.tint.T, np.zeros((3, 1)), axis=1).astype(np.float32))
        shade = shade + extra.mul_(T[16]).mul_(tint.index_select(1, q))
    return image.mul_(shade)


def _sky_colour(scene: Scene, rx: torch.Tensor, ry: torch.Tensor, T_w_c: np.ndarray, f: float,
                lod_bias: float) -> torch.Tensor:
    """Colours (3,P) of rays (rx, ry, 1) that hit nothing: outdoors a sky (a function of the world direction
    only: gradient + clouds), indoors a dark void."""
    light = scene.lighting
    if not scene.outdoor:
        return torch.full((3, rx.shape[0]), 20.0)
    R = torch.from_numpy(T_w_c[:3, :3].astype(np.float32))
    d_w = R[:, 0:1] * rx + R[:, 1:2] * ry + R[:, 2:3]  # (3,P) world direction
    d_w.mul_(torch.rsqrt((d_w * d_w).sum(0, keepdim=True)))
    elev = -d_w[1]
    zen = torch.from_numpy(light.sky_zenith.astype(np.float32)).view(3, 1)
    hor = torch.from_numpy(light.sky_horizon.astype(np.float32)).view(3, 1)
    colour = hor + (zen - hor) * elev.clamp(0, 1).sqrt()
    colour = torch.where(elev < 0, hor * 0.8, colour)
    if light.cloud_tex >= 0:
        e = elev.clamp_min(0.03)
        scale = light.cloud_scale
        cu, cv = d_w[0] / e * scale, d_w[2] / e * scale
        lod = torch.log2(scale / (f * e * e)) + lod_bias
        tex = torch.full(rx.shape, light.cloud_tex, dtype=torch.int64)
        cloud = scene.textures.sample(tex, cu, cv, lod)[0] / 255.0
        cloud.mul_((elev / 0.08).clamp_(0, 1)).mul_(0.85)
        colour = colour * (1 - cloud) + 245.0 * cloud
    return colour.mul_(light.exposure)


# rotated-grid 4x supersampling pattern (offsets in pixels from the pixel centre)
_AA_OFFSETS = ((-0.125, -0.375), (0.375, -0.125), (0.125, 0.375), (-0.375, 0.125))


def _edge_pixels(prim: torch.Tensor) -> torch.Tensor:
    """Flat indices of pixels whose rectangle differs from a 4-neighbour's (silhouettes and creases)."""
    edge = torch.zeros_like(prim, dtype=torch.bool)
    d = prim[:, 1:] != prim[:, :-1]
    edge[:, 1:] |= d
    edge[:, :-1] |= d
    d = prim[1:] != prim[:-1]
    edge[1:] |= d
    edge[:-1] |= d
    return torch.nonzero(edge.view(-1)).squeeze(1)


def _antialias_edges(scene, quads, ras: _Raster, table, image, T_w_c, T_c_w, intr, H, W, lod_bias) -> None:
    """Replace the colour of edge pixels by the mean of 4 subsamples (rotated grid). Each subsample is ray cast
    against the rectangles seen in the pixel's 3x3 neighbourhood. Depth, ids and flow stay point samples at
    the pixel centre."""
    Q = len(quads)
    prim = ras.prim
    idx = _edge_pixels(prim)
    if not len(idx):
        return
    fx, fy, cx, cy = (float(x) for x in intr)
    bg = 1.0 / SKY_DEPTH
    padded = torch.full((H + 2, W + 2), Q, dtype=torch.int64)
    padded[1:-1, 1:-1] = torch.where(prim < 0, Q, prim)
    ue, ve = idx % W, idx // W
    flat = padded.view(-1)
    cand = torch.stack([flat.index_select(0, (ve + 1 + dy) * (W + 2) + ue + 1 + dx)
                        for dy in (-1, 0, 1) for dx in (-1, 0, 1)])  # (9,P)
    coef = np.nan_to_num(np.vstack([ras.coef, np.zeros((1, 9))]), nan=0.0, posinf=0.0, neginf=0.0)
    C = torch.from_numpy(coef.astype(np.float32)).T.contiguous()  # (9 coefficients, Q+1)
    Cc = [C[k].index_select(0, cand.view(-1)).view(cand.shape) for k in range(9)]
    uf, vf = ue.to(torch.float32), ve.to(torch.float32)
    qs, As, us, vs = [], [], [], []
    for ox, oy in _AA_OFFSETS:
        u, v = uf + ox, vf + oy
        A = Cc[0] * u + Cc[1] * v + Cc[2]
        S = Cc[3] * u + Cc[4] * v + Cc[5]
        R = Cc[6] * u + Cc[7] * v + Cc[8]
        inside = (S >= 0) & (S <= A) & (R >= 0) & (R <= A) & (A > bg)
        best, arg = torch.where(inside, A, 0.0).max(dim=0)
        q = cand.gather(0, arg.unsqueeze(0))[0]
        hit = best > 0
        qs.append(torch.where(hit, q, Q))
        As.append(torch.where(hit, best, bg))
        us.append(u)
        vs.append(v)
    q, A, u, v = torch.cat(qs), torch.cat(As), torch.cat(us), torch.cat(vs)
    rx, ry = (u - cx) / fx, (v - cy) / fy
    lr = torch.log2(rx * rx + ry * ry + 1).mul_(0.5)
    colour = _shade_points(scene, quads, table, q, A, u, v, rx, ry, lr, T_c_w)
    sky = torch.nonzero(q == Q).squeeze(1)
    if len(sky):
        colour.index_copy_(1, sky, _sky_colour(scene, rx.index_select(0, sky), ry.index_select(0, sky), T_w_c,
                                               float(np.sqrt(fx * fy)), lod_bias))
    image.index_copy_(1, idx, colour.view(3, len(_AA_OFFSETS), -1).mean(dim=1))


@_threaded
def render_view(scene: Scene, T_w_c: np.ndarray, intrinsics, size: tuple[int, int], time: float = 0.0,
                lod_bias: float = 0.75, noise_sigma: float = 0.0, noise_seed: int | None = None,
                quads: QuadSet | None = None, antialias: bool = True) -> View:
    """Render `scene` at frame time `time` from camera pose `T_w_c` (4,4) with intrinsics (fx, fy, cx, cy) and
    size (H, W): image, depth and object ids. Works for any pose and intrinsics (e.g. a transformed scene).
    `antialias`: 4x supersample the pixels on silhouettes and creases (colour only)."""
    H, W = int(size[0]), int(size[1])
    T_w_c = np.asarray(T_w_c, np.float64)
    intr = np.asarray(intrinsics, np.float64)
    fx, fy = float(intr[0]), float(intr[1])
    quads = scene.quads_at(time) if quads is None else quads
    Q = len(quads)
    T_c_w = np.linalg.inv(T_w_c)
    ras = rasterize(quads, T_c_w, intr, H, W, background_inv_z=1.0 / SKY_DEPTH)
    A, prim = ras.inv_z.view(-1), ras.prim.view(-1)
    is_sky = prim < 0
    grid = _pixel_grid(H, W, intr)
    table = _shade_table(quads, ras, scene.lighting, intr, lod_bias)
    # geometry: shade every pixel (sky pixels use the table's zero column and are overwritten below)
    image = _shade_points(scene, quads, table, torch.where(is_sky, Q, prim), A, grid.u, grid.v, grid.rx, grid.ry,
                          grid.log2_r, T_c_w)
    depth = torch.where(is_sky, SKY_DEPTH, torch.reciprocal(A))
    sky = torch.nonzero(is_sky).squeeze(1)
    if len(sky):
        image.index_copy_(1, sky, _sky_colour(scene, grid.rx.index_select(0, sky), grid.ry.index_select(0, sky),
                                              T_w_c, float(np.sqrt(fx * fy)), lod_bias))
    if antialias:
        _antialias_edges(scene, quads, ras, table, image, T_w_c, T_c_w, intr, H, W, lod_bias)
    if noise_sigma > 0:
        gen = torch.Generator().manual_seed(int(noise_seed or 0))
        image += torch.randn(image.shape, generator=gen) * noise_sigma
    img = image.clamp_(0, 255).round_().to(torch.uint8).T.reshape(H, W, 3).numpy()
    prim_np = ras.prim.numpy().astype(np.int32)
    safe = np.maximum(prim_np, 0)
    group = np.where(prim_np >= 0, quads.group[safe], -1).astype(np.int32)
    owner = np.where(prim_np >= 0, quads.owner[safe], 0).astype(np.int32)
    return View(img, depth.view(H, W).numpy(), prim_np, group, owner, T_w_c, intr, float(time),
                np.nan_to_num(ras.coef, nan=0.0, posinf=0.0, neginf=0.0), quads.group.copy())


def _transform_rows(T: np.ndarray, x: torch.Tensor, y: torch.Tensor, z: torch.Tensor):
    """Apply a 4x4 rigid transform to points given as three coordinate rows."""
    out = []
    for i in range(3):
        r = x * float(T[i, 0])
        r.add_(y, alpha=float(T[i, 1])).add_(z, alpha=float(T[i, 2])).add_(float(T[i, 3]))
        out.append(r)
    return out


@_threaded
def exact_flow(scene: Scene, view0: View, view1: View,
              tolerance: float = OCCLUSION_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """Exact flow (H,W,2) float32 (u, v) from view0 to view1 and the mask (H,W) uint8 (codes in the module
    docstring). The views may differ in pose, time, intrinsics and size. Computed in float64."""
    H, W = view0.size
    H1, W1 = view1.size
    fx1, fy1, cx1, cy1 = (float(v) for v in view1.intrinsics)
    grid = _pixel_grid(H, W, view0.intrinsics)
    z0 = torch.from_numpy(view0.depth).reshape(-1).double()
    x0, y0 = grid.rx64 * z0, grid.ry64 * z0
    T_c1_w = np.linalg.inv(view1.T_w_c)
    x1, y1, z1 = _transform_rows(T_c1_w @ view0.T_w_c, x0, y0, z0)
    owner = torch.from_numpy(view0.owner).reshape(-1)
    moving = owner > 0
    if bool(moving.any()):
        for k in torch.unique(owner[moving]).tolist():
            obj = scene.movers[int(k) - 1]
            T_k = T_c1_w @ obj.pose(view1.time) @ np.linalg.inv(obj.pose(view0.time)) @ view0.T_w_c
            sel = torch.nonzero(owner == k).squeeze(1)
            for dst, src in zip((x1, y1, z1), _transform_rows(T_k, x0[sel], y0[sel], z0[sel])):
                dst[sel] = src
    safe = torch.where(z1.abs() < 1e-12, torch.full_like(z1, 1e-12), z1)
    inv = torch.reciprocal(safe)
    u1 = x1.mul_(inv).mul_(fx1).add_(cx1)
    v1 = y1.mul_(inv).mul_(fy1).add_(cy1)
    flow = torch.stack([u1 - grid.u64, v1 - grid.v64], dim=1).float().reshape(H, W, 2).numpy()
    out = (z1 <= 1e-6) | (u1 < 0) | (u1 > W1 - 1) | (v1 < 0) | (v1 > H1 - 1)
    # visibility in frame 1. The point is hidden if a rectangle other than its own covers its exact target
    # (u1, v1) nearer than (1 - tolerance) times its depth; candidates are the rectangles seen at the 4 pixels
    # around the target (sub-pixel occluders are ignored). Where all 4 show its own rectangle it is visible.
    prim0 = torch.from_numpy(view0.prim).reshape(-1)
    prim1 = torch.from_numpy(view1.prim).reshape(-1)
    fu = torch.floor(u1).clamp_(0, W1 - 1)
    fv = torch.floor(v1).clamp_(0, H1 - 1)
    neighbours = []
    boundary = torch.zeros(H * W, dtype=torch.bool)
    for du, dv in ((0, 0), (1, 0), (0, 1), (1, 1)):
        t = ((fv + dv).clamp_(max=H1 - 1) * W1 + (fu + du).clamp_(max=W1 - 1)).long()
        n = prim1.index_select(0, t)
        boundary |= n != prim0
        neighbours.append(n)
    boundary &= ~out
    sel = torch.nonzero(boundary).squeeze(1)
    occluded = torch.zeros(H * W, dtype=torch.bool)
    same_object = torch.zeros(H * W, dtype=torch.bool)
    if len(sel):
        Q1 = len(view1.coef)
        coef = torch.from_numpy(np.vstack([view1.coef, np.zeros((1, 9))])).T.contiguous()  # (9, Q1+1)
        qgroup = torch.from_numpy(np.append(view1.quad_group, -1))
        us, vs, p0 = u1.index_select(0, sel), v1.index_select(0, sel), prim0.index_select(0, sel)
        A_pt = torch.reciprocal(z1.index_select(0, sel)).mul_(1 + tolerance)
        best = torch.zeros(len(sel), dtype=torch.float64)
        best_q = torch.full((len(sel),), Q1, dtype=torch.int64)
        for n in neighbours:
            c = n.index_select(0, sel).long()
            c = torch.where((c < 0) | (c == p0), Q1, c)
            k = [coef[i].index_select(0, c) for i in range(9)]
            A = k[0] * us + k[1] * vs + k[2]
            S = k[3] * us + k[4] * vs + k[5]
            R = k[6] * us + k[7] * vs + k[8]
            hit = (S >= 0) & (S <= A) & (R >= 0) & (R <= A) & (A > A_pt) & (A > best)
            best = torch.where(hit, A, best)
            best_q = torch.where(hit, c, best_q)
        occ = best > 0
        occluded.index_copy_(0, sel, occ)
        same = qgroup.index_select(0, best_q) == torch.from_numpy(view0.group).reshape(-1).index_select(0, sel)
        same_object.index_copy_(0, sel, occ & same)
    same_object &= occluded
    mask = torch.zeros(H * W, dtype=torch.uint8)
    mask.masked_fill_(same_object, MASK_SELF_OCCLUSION)
    mask.masked_fill_(occluded & ~same_object, MASK_CROSS_OCCLUSION)
    mask.masked_fill_(out, MASK_OUT_OF_VIEW)
    mask[moving] |= MASK_MOVING
    return flow, mask.view(H, W).numpy()
