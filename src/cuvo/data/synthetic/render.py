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
self-occlusion (hidden behind the same object), 100 out of view (outside image 1 or behind camera 1);
pixels of moving objects additionally carry the flag `MASK_MOVING` (128), so `mask == 0` means "valid and
static" and `mask & 127` is TartanAir's code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from cuvo.data.synthetic.scene import QuadSet, Scene

SKY_DEPTH = 1000.0
"""z-depth (m) written for sky pixels."""
MASK_VALID, MASK_CROSS_OCCLUSION, MASK_SELF_OCCLUSION, MASK_OUT_OF_VIEW = 0, 1, 10, 100
MASK_MOVING = 128
"""Flag bit OR-ed into the code of pixels that belong to an independently moving object."""
OCCLUSION_TOLERANCE = 0.02
"""A point is hidden in frame 1 if the rendered depth at its target is below (1 - tol) * its own depth there
(and the target pixel shows a different rectangle)."""
NEAR = 1e-3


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

    @property
    def size(self) -> tuple[int, int]:
        return self.depth.shape

    @property
    def seg(self) -> np.ndarray:
        """(H,W) uint8 object ids: 0 = sky, 1 = static scene, 1 + k = moving object k."""
        seg = np.where(self.prim < 0, 0, 1 + self.owner)
        return np.clip(seg, 0, 255).astype(np.uint8)


def _pixel_rays(H: int, W: int, intr) -> tuple[torch.Tensor, torch.Tensor]:
    fx, fy, cx, cy = (float(v) for v in intr)
    x = (torch.arange(W, dtype=torch.float32) - cx) / fx
    y = (torch.arange(H, dtype=torch.float32) - cy) / fy
    return x, y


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
    prim: torch.Tensor  # (H,W) int64, -1 where nothing was hit
    coef: np.ndarray  # (Q,9) affine coefficients of A (inverse depth), S, R (surface coordinates times A)
    dn: np.ndarray  # (Q,) plane offsets n.X = dn in the camera frame
    n_cam: np.ndarray  # (Q,3)


def rasterize(quads: QuadSet, T_c_w: np.ndarray, intr, H: int, W: int, background_inv_z: float = 0.0) -> _Raster:
    """Z-buffer of rectangles seen by a camera (OpenCV, `T_c_w` world-to-camera) with intrinsics (fx, fy, cx, cy)."""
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
    inv_z = torch.full((H, W), float(background_inv_z), dtype=torch.float32)
    prim = torch.full((H, W), -1, dtype=torch.int64)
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
    us = torch.arange(W, dtype=torch.float32)
    vs = torch.arange(H, dtype=torch.float32)
    coef32 = coef.astype(np.float32)
    # front-to-back order (by nearest corner) lets later, farther rectangles fail the depth test early
    order = np.argsort(-np.where(allfront, 1.0 / np.maximum(z[idx].min(axis=1), NEAR), 1.0 / NEAR))
    for j in order:
        if u1[j] <= u0[j] or v1[j] <= v0[j]:
            continue
        q = int(idx[j])
        c = coef32[q]
        uu, vv = us[u0[j]:u1[j]], vs[v0[j]:v1[j]]
        A = (vv * c[1] + c[2]).unsqueeze(1) + uu * c[0]
        S = (vv * c[4] + c[5]).unsqueeze(1) + uu * c[3]
        Rr = (vv * c[7] + c[8]).unsqueeze(1) + uu * c[6]
        best = inv_z[v0[j]:v1[j], u0[j]:u1[j]]
        hit = (A > best) & (S >= 0) & (S <= A) & (Rr >= 0) & (Rr <= A)
        best.copy_(torch.where(hit, A, best))
        prim[v0[j]:v1[j], u0[j]:u1[j]].masked_fill_(hit, q)
    return _Raster(inv_z, prim, coef, dn, n)


def render_view(scene: Scene, T_w_c: np.ndarray, intrinsics, size: tuple[int, int], time: float = 0.0,
                lod_bias: float = 0.75, noise_sigma: float = 0.0, noise_seed: int | None = None,
                quads: QuadSet | None = None) -> View:
    """Render `scene` at frame time `time` from camera pose `T_w_c` (4,4) with intrinsics (fx, fy, cx, cy) and
    size (H, W): image, depth and object ids. Works for any pose and intrinsics (e.g. a transformed scene)."""
    H, W = int(size[0]), int(size[1])
    T_w_c = np.asarray(T_w_c, np.float64)
    intr = np.asarray(intrinsics, np.float64)
    fx, fy, cx, cy = intr
    quads = scene.quads_at(time) if quads is None else quads
    T_c_w = np.linalg.inv(T_w_c)
    bg = 1.0 / SKY_DEPTH
    ras = rasterize(quads, T_c_w, intr, H, W, background_inv_z=bg)
    inv_z, prim = ras.inv_z.reshape(-1), ras.prim.reshape(-1)
    hit = torch.nonzero(prim >= 0).squeeze(1)
    image = torch.zeros(H * W, 3, dtype=torch.float32)
    depth = torch.full((H * W,), SKY_DEPTH, dtype=torch.float32)
    xs, ys = _pixel_rays(H, W, intr)
    light = scene.lighting
    if len(hit):
        q = prim[hit]
        A = inv_z[hit]
        z = 1.0 / A
        depth[hit] = z
        u = (hit % W).to(torch.float32)
        v = (hit // W).to(torch.float32)
        # per-rectangle tables gathered per pixel
        la = np.linalg.norm(quads.edge_a, axis=1)
        lb = np.linalg.norm(quads.edge_b, axis=1)
        tpm = 0.5 * (quads.uv_scale[:, 0] / la + quads.uv_scale[:, 1] / lb)
        n_w = quads.normal
        gain = quads.tint * light.exposure
        lit = ~quads.emissive
        sun = np.maximum(n_w @ light.sun_dir, 0.0)[:, None] * light.sun_colour + light.ambient
        gain[lit] = gain[lit] * sun[lit]
        table = np.concatenate([
            ras.coef[:, 3:9], quads.uv_scale, quads.uv_offset, np.log2(tpm)[:, None], ras.dn[:, None], gain,
            ras.n_cam, lit[:, None].astype(np.float64)], axis=1).astype(np.float32)
        tab = torch.from_numpy(table)[q]
        su, sv, s0, ru, rv, r0 = tab[:, 0], tab[:, 1], tab[:, 2], tab[:, 3], tab[:, 4], tab[:, 5]
        s = (su * u + sv * v + s0) * z
        r = (ru * u + rv * v + r0) * z
        tu = s * tab[:, 6] + tab[:, 8]
        tv = r * tab[:, 7] + tab[:, 9]
        rx, ry = xs[hit % W], ys[hit // W]
        rnorm2 = rx * rx + ry * ry + 1
        cos = (A * tab[:, 11]).abs() * torch.rsqrt(rnorm2)
        # footprint of a pixel in texels: tpm * range / f, stretched by 1/cos at oblique incidence
        lod = tab[:, 10] + torch.log2(z * torch.sqrt(rnorm2) / float(np.sqrt(fx * fy))) \
            - 0.5 * torch.log2(cos.clamp_min(0.02)) + lod_bias
        tex = torch.from_numpy(quads.tex)[q]
        albedo = scene.textures.sample(tex, tu, tv, lod)
        shade = tab[:, 12:15]
        if light.point_lights:
            X = torch.stack([rx * z, ry * z, z], dim=1)
            n_c = tab[:, 15:18]
            extra = torch.zeros_like(X)
            for pos, colour, radius in light.point_lights:
                Lc = torch.from_numpy((T_c_w[:3, :3] @ pos + T_c_w[:3, 3]).astype(np.float32))
                d = Lc - X
                dist2 = (d * d).sum(1)
                ndl = ((n_c * d).sum(1) * torch.rsqrt(dist2)).clamp_min(0)
                fall = ndl / (1 + dist2 / float(radius) ** 2) * light.exposure
                extra += fall.unsqueeze(1) * torch.from_numpy(np.asarray(colour, np.float32))
            shade = shade + extra * tab[:, 18:19] * torch.from_numpy(quads.tint.astype(np.float32))[q]
        image[hit] = albedo * shade
    sky = torch.nonzero(prim < 0).squeeze(1)
    if len(sky):
        rx, ry = xs[sky % W], ys[sky // W]
        d_c = torch.stack([rx, ry, torch.ones_like(rx)], dim=1)
        d_w = d_c @ torch.from_numpy(T_w_c[:3, :3].T.astype(np.float32))
        d_w = d_w * torch.rsqrt((d_w * d_w).sum(1, keepdim=True))
        if scene.outdoor:
            elev = -d_w[:, 1]
            t = elev.clamp(0, 1).sqrt().unsqueeze(1)
            zen = torch.from_numpy(light.sky_zenith.astype(np.float32))
            hor = torch.from_numpy(light.sky_horizon.astype(np.float32))
            colour = hor + (zen - hor) * t
            colour = torch.where(elev.unsqueeze(1) < 0, hor * 0.8, colour)
            if light.cloud_tex >= 0:
                e = elev.clamp_min(0.03)
                scale = light.cloud_scale
                cu, cv = d_w[:, 0] / e * scale, d_w[:, 2] / e * scale
                lod = torch.log2(scale / (float(np.sqrt(fx * fy)) * e * e)) + lod_bias
                cloud = scene.textures.sample(torch.full_like(sky, light.cloud_tex), cu, cv, lod)[:, :1] / 255.0
                cloud = cloud * (elev.unsqueeze(1) > 0.0) * (elev.unsqueeze(1) / 0.08).clamp(0, 1)
                colour = colour * (1 - 0.85 * cloud) + 245.0 * 0.85 * cloud
            image[sky] = colour * light.exposure
        else:
            image[sky] = 20.0
    if noise_sigma > 0:
        gen = torch.Generator().manual_seed(int(noise_seed or 0))
        image += torch.randn(image.shape, generator=gen) * noise_sigma
    img = image.reshape(H, W, 3).clamp(0, 255).round().to(torch.uint8).numpy()
    prim_np = ras.prim.numpy().astype(np.int32)
    safe = np.maximum(prim_np, 0)
    group = np.where(prim_np >= 0, quads.group[safe], -1).astype(np.int32)
    owner = np.where(prim_np >= 0, quads.owner[safe], 0).astype(np.int32)
    return View(img, depth.reshape(H, W).numpy(), prim_np, group, owner, T_w_c, intr, float(time))


def pair_flow(scene: Scene, view0: View, view1: View,
              tolerance: float = OCCLUSION_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """Exact flow (H,W,2) float32 (u, v) from view0 to view1 and the mask (H,W) uint8 (codes in the module
    docstring). The views may differ in pose, time, intrinsics and size."""
    H, W = view0.size
    H1, W1 = view1.size
    fx, fy, cx, cy = view0.intrinsics
    fx1, fy1, cx1, cy1 = view1.intrinsics
    z0 = view0.depth.astype(np.float64)
    uu, vv = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    X0 = np.stack([(uu - cx) / fx * z0, (vv - cy) / fy * z0, z0], axis=-1)
    T_c1_w = np.linalg.inv(view1.T_w_c)
    T_static = T_c1_w @ view0.T_w_c
    X1 = X0 @ T_static[:3, :3].T + T_static[:3, 3]
    moving = view0.owner > 0
    for k in np.unique(view0.owner[moving]):
        obj = scene.movers[int(k) - 1]
        T_k = T_c1_w @ obj.pose(view1.time) @ np.linalg.inv(obj.pose(view0.time)) @ view0.T_w_c
        sel = view0.owner == k
        X1[sel] = X0[sel] @ T_k[:3, :3].T + T_k[:3, 3]
    z1 = X1[..., 2]
    safe = np.where(np.abs(z1) < 1e-12, 1e-12, z1)
    u1 = fx1 * X1[..., 0] / safe + cx1
    v1 = fy1 * X1[..., 1] / safe + cy1
    flow = np.stack([u1 - uu, v1 - vv], axis=-1).astype(np.float32)
    mask = np.zeros((H, W), np.uint8)
    out = (z1 <= 1e-6) | ~((u1 >= 0) & (u1 <= W1 - 1) & (v1 >= 0) & (v1 <= H1 - 1))
    inside = ~out
    iu = np.clip(np.rint(np.where(inside, u1, 0)), 0, W1 - 1).astype(np.int64)
    iv = np.clip(np.rint(np.where(inside, v1, 0)), 0, H1 - 1).astype(np.int64)
    prim_t = view1.prim[iv, iu]
    depth_t = view1.depth[iv, iu].astype(np.float64)
    visible = (prim_t == view0.prim) | (depth_t >= z1 * (1 - tolerance))
    occluded = inside & ~visible
    same_object = view1.group[iv, iu] == view0.group
    mask[occluded & same_object] = MASK_SELF_OCCLUSION
    mask[occluded & ~same_object] = MASK_CROSS_OCCLUSION
    mask[out] = MASK_OUT_OF_VIEW
    mask[moving] |= MASK_MOVING
    return flow, mask
