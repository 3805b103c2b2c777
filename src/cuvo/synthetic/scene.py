"""Scenes of textured planes and boxes: primitives, lighting and the four presets.

World frame: OpenCV-like with gravity along +y (x right, y down, z forward at the start of a trajectory);
the ground (or floor) is the plane y = 0, so points above it have y < 0. Every surface is a one-sided
rectangle (`QuadSet` row): corner `origin`, edges `edge_a`, `edge_b` (orthogonal), front normal
`normalize(edge_a x edge_b)`; a box is six rectangles facing out (or in, for a room seen from inside).

Presets (`SCENE_PRESETS`), each built around a camera path so the camera never passes through geometry:
- `room`: a closed room (floor, ceiling, four walls) enclosing the path, furniture, posters, ceiling lamps
  with point lights;
- `corridor`: walls following the (smoothed) path, floor, ceiling, doors, pipes and lamps;
- `street`: a street canyon: ground, sky, buildings on both sides of the path, sidewalks, parked cars,
  poles and trees;
- `open`: open ground under the sky with scattered obstacles (crates, walls, pillars, trees) and far
  large structures.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

from cuvo.synthetic.textures import TEX_SIZE, TextureBank, make_cloud_texture, make_detail_bank, make_texture

SCENE_PRESETS = ("room", "corridor", "street", "open")


def rot_y(yaw: float) -> np.ndarray:
    """Rotation about the world y (gravity) axis; yaw > 0 turns the z axis towards +x (a right turn)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)


@dataclass
class QuadSet:
    """Rectangles as parallel arrays (Q rows)."""

    origin: np.ndarray  # (Q,3) float64 corner
    edge_a: np.ndarray  # (Q,3) first edge (texture u)
    edge_b: np.ndarray  # (Q,3) second edge (texture v); front normal = a x b
    tex: np.ndarray  # (Q,) int64 texture index
    uv_scale: np.ndarray  # (Q,2) texels spanned by the full edge a and edge b
    uv_offset: np.ndarray  # (Q,2) texel offset
    tint: np.ndarray  # (Q,3) albedo multiplier
    emissive: np.ndarray  # (Q,) bool: colour = texture * tint, unlit
    group: np.ndarray  # (Q,) int64 object (box / plane) the rectangle belongs to: self- vs cross-occlusion
    owner: np.ndarray  # (Q,) int64 0 = static scene, k >= 1 = moving object k
    detail: np.ndarray | None = None  # (Q,2) detail layer: coordinate scale over the texture's, strength

    def __post_init__(self):
        if self.detail is None:
            self.detail = np.tile(np.array([1.0, 0.0]), (len(self.tex), 1))

    @classmethod
    def empty(cls) -> "QuadSet":
        z3 = np.zeros((0, 3))
        return cls(z3, z3, z3, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2)), z3,
                   np.zeros(0, bool), np.zeros(0, np.int64), np.zeros(0, np.int64))

    def __len__(self) -> int:
        return len(self.tex)

    @property
    def normal(self) -> np.ndarray:
        n = np.cross(self.edge_a, self.edge_b)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    @staticmethod
    def concat(sets: list["QuadSet"]) -> "QuadSet":
        sets = [s for s in sets if len(s)] or [QuadSet.empty()]
        return QuadSet(*(np.concatenate([getattr(s, f) for s in sets]) for f in QuadSet.__dataclass_fields__))

    def transformed(self, T: np.ndarray) -> "QuadSet":
        """The rectangles moved by the rigid transform T (4,4) (applied to points)."""
        R, t = T[:3, :3], T[:3, 3]
        return QuadSet(self.origin @ R.T + t, self.edge_a @ R.T, self.edge_b @ R.T, self.tex, self.uv_scale,
                       self.uv_offset, self.tint, self.emissive, self.group, self.owner, self.detail)


@dataclass
class Lighting:
    """Per-sequence lighting: a sun (directional), ambient light, optional point lights, sky colours."""

    sun_dir: np.ndarray  # (3,) unit vector towards the light, world frame
    sun_colour: np.ndarray  # (3,)
    ambient: np.ndarray  # (3,)
    point_lights: list[tuple[np.ndarray, np.ndarray, float]] = field(default_factory=list)  # (pos, colour, radius)
    sky_zenith: np.ndarray = field(default_factory=lambda: np.array([70.0, 120.0, 210.0]))
    sky_horizon: np.ndarray = field(default_factory=lambda: np.array([200.0, 215.0, 235.0]))
    cloud_tex: int = -1
    cloud_scale: float = 120.0  # texels per unit of the sky-plane coordinate (direction / elevation)
    exposure: float = 1.0

    def to_json(self) -> dict:
        return {
            "sun_dir": self.sun_dir.tolist(), "sun_colour": self.sun_colour.tolist(), "ambient": self.ambient.tolist(),
            "point_lights": [{"position": p.tolist(), "colour": c.tolist(), "radius": r}
                             for p, c, r in self.point_lights],
            "sky_zenith": self.sky_zenith.tolist(), "sky_horizon": self.sky_horizon.tolist(),
            "cloud_tex": self.cloud_tex, "exposure": self.exposure,
        }


@dataclass
class Scene:
    """Static rectangles, lighting, textures, and the moving objects (see `moving_objects`)."""

    preset: str
    static: QuadSet
    lighting: Lighting
    textures: TextureBank | None  # packed by `build_scene` (again after moving objects add textures)
    outdoor: bool  # rays that hit nothing see the sky
    movers: list = field(default_factory=list)  # list[MovingObject]
    info: dict = field(default_factory=dict)
    detail: TextureBank | None = None  # grey fine-grain textures (row 0 used), see `make_detail_bank`

    def quads_at(self, t: float) -> QuadSet:
        """All rectangles at (possibly fractional) frame time t: static ones, then each moving object's."""
        return QuadSet.concat([self.static] + [m.quads_at(t) for m in self.movers])

    def group_count(self) -> int:
        return int(self.static.group.max(initial=-1)) + 1


class TexturePool:
    """Draws textures on demand per surface kind, reusing some, and packs them into a `TextureBank`."""

    def __init__(self, rng: np.random.Generator, max_per_kind: int = 3):
        self.rng = rng
        self.max_per_kind = max_per_kind
        self.images: list[np.ndarray] = []
        self.recipes: list[str] = []
        self.by_kind: dict[str, list[int]] = {}

    def add_image(self, image: np.ndarray, recipe: str) -> int:
        self.images.append(image)
        self.recipes.append(recipe)
        return len(self.images) - 1

    def get(self, kind: str, new: bool = False) -> int:
        ids = self.by_kind.setdefault(kind, [])
        if ids and not new and (len(ids) >= self.max_per_kind or self.rng.random() < 0.5):
            return int(self.rng.choice(ids))
        image, recipe = make_texture(self.rng, kind)
        ids.append(self.add_image(image, f"{kind}:{recipe}"))
        return ids[-1]

    def bank(self) -> TextureBank:
        if not self.images:
            self.get("object")
        return TextureBank.from_images(self.images, self.recipes)


class SceneBuilder:
    """Accumulates rectangles with texture and material settings."""

    def __init__(self, rng: np.random.Generator, pool: TexturePool):
        self.rng = rng
        self.pool = pool
        self.rows: list[QuadSet] = []
        self.groups = 0

    def _tint(self, strength: float = 0.15) -> np.ndarray:
        return np.clip(1 + self.rng.normal(0, strength, 3), 0.6, 1.4) * self.rng.uniform(0.85, 1.15)

    def new_group(self) -> int:
        self.groups += 1
        return self.groups - 1

    def quad(self, origin, edge_a, edge_b, tex: int, texels_per_m: float | None = None, group: int | None = None,
             tint=None, emissive: bool = False, fit: bool = False, detail: tuple[float, float] | None = None) -> None:
        """Add one rectangle. `fit`: the texture spans the rectangle exactly once (posters). `detail`: (scale,
        strength) of the fine grain layer (default: random, none on emissive or fitted surfaces)."""
        origin, edge_a, edge_b = (np.asarray(v, np.float64) for v in (origin, edge_a, edge_b))
        la, lb = np.linalg.norm(edge_a), np.linalg.norm(edge_b)
        if fit:
            scale, offset = np.array([TEX_SIZE, TEX_SIZE], float), np.zeros(2)
        else:
            tpm = texels_per_m if texels_per_m is not None else self.rng.uniform(60, 160)
            scale = np.array([la * tpm, lb * tpm])
            offset = self.rng.uniform(0, 2 * TEX_SIZE, 2)
        self.rows.append(QuadSet(
            origin[None], edge_a[None], edge_b[None], np.array([tex], np.int64), scale[None], offset[None],
            np.asarray(self._tint() if tint is None else tint, np.float64)[None], np.array([emissive]),
            np.array([self.new_group() if group is None else group], np.int64), np.zeros(1, np.int64),
            np.array([self._detail(emissive, fit) if detail is None else detail], np.float64)))

    def _detail(self, emissive: bool, fit: bool) -> tuple[float, float]:
        if emissive:
            return (1.0, 0.0)
        scale = float(self.rng.uniform(3.0, 8.0))
        return (scale, float(self.rng.uniform(0.03, 0.08) if fit else self.rng.uniform(0.08, 0.22)))

    def box(self, centre, half, yaw: float = 0.0, kind: str = "object", tex: int | None = None,
            texels_per_m: float | None = None, inward: bool = False, emissive: bool = False, tint=None,
            faces: tuple[int, ...] = (0, 1, 2, 3, 4, 5), R: np.ndarray | None = None) -> int:
        """Add a box (six rectangles, one group) centred at `centre` with half extents `half` (local x, y, z)
        rotated by `yaw` about the vertical (or by R). Faces 0..5 = -x, +x, -y (top, since y is down), +y, -z,
        +z. Returns the group id."""
        tex = self.pool.get(kind) if tex is None else tex
        if texels_per_m is None:  # objects: the texture spans about one face (no visible repetition)
            tpm = TEX_SIZE / (2 * float(np.max(half))) * self.rng.uniform(0.6, 1.0) if kind == "object" \
                else self.rng.uniform(60, 160)
        else:
            tpm = texels_per_m
        group = self.new_group()
        tint = self._tint() if tint is None else tint
        for q in box_faces(np.asarray(centre, float), np.asarray(half, float), rot_y(yaw) if R is None else R,
                           inward, faces):
            self.quad(*q, tex=tex, texels_per_m=tpm, group=group, tint=tint, emissive=emissive)
        return group

    def build(self) -> QuadSet:
        return QuadSet.concat(self.rows)


def box_faces(centre: np.ndarray, half: np.ndarray, R: np.ndarray, inward: bool = False,
              faces: tuple[int, ...] = (0, 1, 2, 3, 4, 5)) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(origin, edge_a, edge_b) of the faces of a box, normals pointing out (or in)."""
    out = []
    for f in faces:
        axis, sign = f // 2, (-1.0 if f % 2 == 0 else 1.0)
        j, k = (axis + 1) % 3, (axis + 2) % 3  # e_j x e_k = e_axis
        ej, ek, ei = R[:, j] * half[j], R[:, k] * half[k], R[:, axis] * half[axis]
        face_centre = centre + sign * ei
        outward = sign > 0
        a, b = (2 * ej, 2 * ek) if outward != inward else (2 * ek, 2 * ej)
        out.append((face_centre - ej - ek, a, b))
    return out


def box_distance(points: np.ndarray, centre, half, yaw: float = 0.0) -> np.ndarray:
    """Euclidean distance (N,) from points (N,3) to a box (0 inside)."""
    local = (np.asarray(points) - np.asarray(centre)) @ rot_y(yaw)
    q = np.abs(local) - np.asarray(half)
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def _clear(points: np.ndarray, centre, half, yaw: float, clearance: float) -> bool:
    return bool(box_distance(points, centre, half, yaw).min() > clearance)


def _ground(b: SceneBuilder, lo: np.ndarray, hi: np.ndarray, margin: float, kind: str = "ground",
            y: float = 0.0, facing_down: bool = False, tpm: float | None = None) -> None:
    x0, z0 = lo[0] - margin, lo[2] - margin
    x1, z1 = hi[0] + margin, hi[2] + margin
    ea, eb = np.array([x1 - x0, 0, 0]), np.array([0, 0, z1 - z0])
    if facing_down:  # ceiling: normal +y (down)
        ea, eb = eb, ea
    b.quad([x0, y, z0], ea, eb, tex=b.pool.get(kind), texels_per_m=tpm or b.rng.uniform(50, 110))


def _centreline(positions: np.ndarray, yaw0: float, spacing: float, extend: float):
    """Smoothed path in the ground plane, extended at both ends, resampled every `spacing` metres.
    Returns points (M,2) (x, z), unit tangents (M,2) and right normals (M,2)."""
    xz = positions[:, [0, 2]]
    if len(xz) > 3:
        xz = gaussian_filter1d(xz, sigma=min(12.0, len(xz) / 4), axis=0, mode="nearest")
    seg = np.linalg.norm(np.diff(xz, axis=0), axis=1)
    s = np.concatenate([[0], np.cumsum(seg)])
    heading0 = np.array([np.sin(yaw0), np.cos(yaw0)])

    def direction(i0, i1):
        d = xz[i1] - xz[i0]
        n = np.linalg.norm(d)
        return d / n if n > 1.0 else None

    total = s[-1]
    k0 = int(np.searchsorted(s, min(3.0, total)))
    k1 = int(np.searchsorted(s, max(total - 3.0, 0)))
    d0 = direction(0, min(k0, len(xz) - 1))
    d1 = direction(min(k1, len(xz) - 1), len(xz) - 1)
    d0 = heading0 if d0 is None else d0
    d1 = d0 if d1 is None else d1
    pts = [xz[0] - d0 * e for e in np.arange(extend, 0, -spacing / 2)]
    pts += list(xz)
    pts += [xz[-1] + d1 * e for e in np.arange(spacing / 2, extend + spacing, spacing / 2)]
    pts = np.array(pts)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6])
    pts = pts[keep]
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    grid = np.arange(0, s[-1] + 1e-9, spacing)
    res = np.stack([np.interp(grid, s, pts[:, 0]), np.interp(grid, s, pts[:, 1])], axis=1)
    tang = np.gradient(res, axis=0)
    tang /= np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-9)
    normal = np.stack([tang[:, 1], -tang[:, 0]], axis=1)  # right of the direction of travel
    return res, tang, normal


def _yaw_of(t2: np.ndarray) -> float:
    return float(np.arctan2(t2[0], t2[1]))


def _sun(rng: np.random.Generator, outdoor: bool) -> Lighting:
    elevation = rng.uniform(np.radians(20), np.radians(75))
    azimuth = rng.uniform(0, 2 * np.pi)
    sun_dir = np.array([np.cos(elevation) * np.sin(azimuth), -np.sin(elevation), np.cos(elevation) * np.cos(azimuth)])
    warm = rng.uniform(-0.1, 0.15)
    sun_colour = np.array([1 + warm, 1.0, 1 - warm]) * (rng.uniform(0.55, 0.85) if outdoor else rng.uniform(0.15, 0.35))
    ambient = np.array([1 - warm / 2, 1.0, 1 + warm / 2]) * (rng.uniform(0.4, 0.6) if outdoor
                                                               else rng.uniform(0.35, 0.55))
    light = Lighting(sun_dir=sun_dir, sun_colour=sun_colour, ambient=ambient, exposure=float(rng.uniform(0.85, 1.15)))
    light.sky_zenith = np.clip(np.array([70.0, 120.0, 210.0]) + rng.normal(0, 10, 3), 10, 250)
    light.sky_horizon = np.clip(np.array([205.0, 215.0, 230.0]) + rng.normal(0, 12, 3), 10, 250)
    return light


def _path_bounds(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return positions.min(axis=0), positions.max(axis=0)


def build_room(rng, pool, positions, yaws) -> Scene:
    b = SceneBuilder(rng, pool)
    lo, hi = _path_bounds(positions)
    margin = rng.uniform(1.5, 4.0, size=4)
    x0, x1 = lo[0] - margin[0], hi[0] + margin[1]
    z0, z1 = lo[2] - margin[2], hi[2] + margin[3]
    for lo_, hi_, i in ((x0, x1, 0), (z0, z1, 2)):
        if hi_ - lo_ < 4.0:
            pad = (4.0 - (hi_ - lo_)) / 2
            if i == 0:
                x0, x1 = x0 - pad, x1 + pad
            else:
                z0, z1 = z0 - pad, z1 + pad
    height = max(rng.uniform(2.6, 4.0), -positions[:, 1].min() + 0.7)
    centre = np.array([(x0 + x1) / 2, -height / 2, (z0 + z1) / 2])
    half = np.array([(x1 - x0) / 2, height / 2, (z1 - z0) / 2])
    wall_tex = [pool.get("wall"), pool.get("wall", new=True)]
    group = b.new_group()
    faces = box_faces(centre, half, np.eye(3), inward=True)
    for f, (o, ea, eb) in enumerate(faces):
        kind_tex = {2: pool.get("ceiling"), 3: pool.get("floor")}.get(f, wall_tex[f % 2])
        b.quad(o, ea, eb, tex=kind_tex, texels_per_m=rng.uniform(50, 120), group=group)
    # furniture and posters, clear of the camera path
    area = (x1 - x0) * (z1 - z0)
    for _ in range(int(np.clip(area / 2.5, 6, 60))):
        kind = rng.choice(["table", "cabinet", "crate", "crate", "pillar", "poster", "poster", "shelf"])
        yaw = rng.uniform(-np.pi, np.pi)
        if kind == "table":
            hx, hz, hy = rng.uniform(0.35, 0.9), rng.uniform(0.3, 0.6), rng.uniform(0.34, 0.42)
            h = np.array([hx, hy, hz])
            c = np.array([rng.uniform(x0 + hx, x1 - hx), -hy, rng.uniform(z0 + hz, z1 - hz)])
        elif kind == "crate":
            s = rng.uniform(0.15, 0.5)
            h = np.array([s, s, s]) * rng.uniform(0.7, 1.3, 3)
            c = np.array([rng.uniform(x0 + 0.5, x1 - 0.5), -h[1], rng.uniform(z0 + 0.5, z1 - 0.5)])
            if rng.random() < 0.3:  # floating crate: a hand-held camera sees it from all sides
                c[1] = -rng.uniform(h[1] + 0.3, height - h[1] - 0.1)
        elif kind == "pillar":
            h = np.array([0.25, height / 2, 0.25])
            c = np.array([rng.uniform(x0 + 0.5, x1 - 0.5), -height / 2, rng.uniform(z0 + 0.5, z1 - 0.5)])
            yaw = 0.0
        else:  # against a wall: cabinet, shelf, poster
            wall = int(rng.integers(4))
            # random depths: two overlapping items against a wall must not have coplanar fronts (z-fighting)
            depth = {"cabinet": 0.3, "shelf": 0.2, "poster": 0.01}[kind] * rng.uniform(0.7, 1.3)
            width = rng.uniform(0.4, 1.2) if kind != "shelf" else rng.uniform(0.8, 2.0)
            tall = {"cabinet": rng.uniform(0.6, 1.1), "shelf": rng.uniform(0.8, 1.2),
                    "poster": rng.uniform(0.25, 0.6)}[kind]
            y = -tall if kind != "poster" else -rng.uniform(1.1, min(2.0, height - 0.7))
            if wall < 2:  # walls at x0 / x1, width along z
                cx = x0 + depth if wall == 0 else x1 - depth
                c = np.array([cx, y, rng.uniform(z0 + width, max(z1 - width, z0 + width + 1e-3))])
                h = np.array([depth, tall, width])
            else:
                cz = z0 + depth if wall == 2 else z1 - depth
                c = np.array([rng.uniform(x0 + width, max(x1 - width, x0 + width + 1e-3)), y, cz])
                h = np.array([width, tall, depth])
            yaw = 0.0
        if not _clear(positions, c, h, yaw, 0.5):
            continue
        if kind == "poster":
            g = b.new_group()
            for o, ea, eb in box_faces(c, h, rot_y(yaw)):
                b.quad(o, ea, eb, tex=pool.get("poster", new=rng.random() < 0.7), group=g, fit=True,
                       tint=np.ones(3))
        else:
            b.box(c, h, yaw, kind="object")
    # ceiling lamps with point lights
    light = _sun(rng, outdoor=False)
    for _ in range(int(rng.integers(1, 3))):
        p = np.array([rng.uniform(x0 + 0.5, x1 - 0.5), -height + 0.03, rng.uniform(z0 + 0.5, z1 - 0.5)])
        lamp_tex = pool.get("ceiling")
        b.box(p, [0.3, 0.03, 0.3], 0.0, tex=lamp_tex, emissive=True, tint=np.full(3, 1.9), texels_per_m=20)
        colour = np.array([1.0, 0.95, 0.85]) * rng.uniform(0.5, 0.9)
        radius = float(max(half[0], half[2]) * rng.uniform(0.7, 1.2))
        light.point_lights.append((p + np.array([0, 0.2, 0]), colour, radius))
    info = {"bounds": [[x0, -height, z0], [x1, 0.0, z1]]}
    return Scene("room", b.build(), light, None, outdoor=False, info=info)


def build_corridor(rng, pool, positions, yaws) -> Scene:
    b = SceneBuilder(rng, pool)
    spacing = 2.0
    cl, tang, normal = _centreline(positions, float(yaws[0]), spacing, extend=rng.uniform(15, 30))
    # half width: wide enough for the path's lateral wander around the centreline
    xz = positions[:, [0, 2]]
    dev = np.min(np.linalg.norm(xz[:, None] - cl[None], axis=2), axis=1).max()
    w = max(rng.uniform(1.1, 2.0), dev + 0.7)
    height = max(rng.uniform(2.6, 3.6), -positions[:, 1].min() + 0.6)
    lo = np.array([cl[:, 0].min(), 0, cl[:, 1].min()])
    hi = np.array([cl[:, 0].max(), 0, cl[:, 1].max()])
    _ground(b, lo, hi, 30.0, kind="floor")
    _ground(b, lo, hi, 30.0, kind="ceiling", y=-height, facing_down=True)
    wall_tex = [pool.get("wall"), pool.get("wall", new=True)]
    thick = 0.25
    for side in (-1.0, 1.0):
        tex = wall_tex[int(side > 0)]
        tpm = rng.uniform(60, 110)
        for i in range(len(cl)):
            yaw = _yaw_of(tang[i])
            # consecutive segments overlap; alternate their offset by 3 mm so overlapping faces are not coplanar
            c2 = cl[i] + side * normal[i] * (w + thick + 0.003 * (i % 2))
            c = np.array([c2[0], -height / 2, c2[1]])
            h = np.array([thick, height / 2, spacing / 2 + 0.35])
            if not _clear(positions, c, h, yaw, 0.35):
                continue
            b.box(c, h, yaw, tex=tex, texels_per_m=tpm, tint=np.ones(3), faces=(0, 1, 4, 5))
            r = rng.random()
            if r < 0.12:  # a door
                d2 = cl[i] + side * normal[i] * (w - 0.02)
                b.box([d2[0], -1.0, d2[1]], [0.03, 1.0, 0.45], yaw, kind="object")
            elif r < 0.22:  # a cabinet / crate along the wall
                s = rng.uniform(0.2, 0.5)
                d2 = cl[i] + side * normal[i] * (w - s)
                c = np.array([d2[0], -s * rng.uniform(1, 2.5), d2[1]])
                h = np.array([s, -c[1], s * rng.uniform(0.8, 1.5)])
                if _clear(positions, c, h, yaw, 0.4):
                    b.box(c, h, yaw, kind="object")
            elif r < 0.3:  # a poster
                d2 = cl[i] + side * normal[i] * (w - 0.01)
                g = b.new_group()
                for o, ea, eb in box_faces(np.array([d2[0], -1.5, d2[1]]), np.array([0.01, 0.35, 0.5]), rot_y(yaw)):
                    b.quad(o, ea, eb, tex=pool.get("poster", new=rng.random() < 0.3), group=g, fit=True,
                           tint=np.ones(3))
        if rng.random() < 0.6:  # a pipe along the ceiling
            for i in range(len(cl)):
                p2 = cl[i] + side * normal[i] * (w - 0.25 - 0.003 * (i % 2))
                c = np.array([p2[0], -height + 0.2, p2[1]])
                h = np.array([0.06 + 0.002 * (i % 2), 0.06 + 0.002 * (i % 2), spacing / 2 + 0.05])
                if _clear(positions, c, h, _yaw_of(tang[i]), 0.3):
                    b.box(c, h, _yaw_of(tang[i]), kind="object", texels_per_m=200)
    lamp_tex = pool.get("ceiling")
    for i in range(0, len(cl), int(rng.integers(2, 4))):
        c = np.array([cl[i][0], -height + 0.03, cl[i][1]])
        if _clear(positions, c, [0.25, 0.03, 0.6], _yaw_of(tang[i]), 0.3):
            b.box(c, [0.25, 0.03, 0.6], _yaw_of(tang[i]), tex=lamp_tex, emissive=True, tint=np.full(3, 1.8),
                  texels_per_m=20, faces=(3,))
    # enclosure: far walls so that gaps between wall segments never show the void
    enc_c = (lo + hi) / 2
    enc_h = (hi - lo) / 2 + 25.0
    b.box([enc_c[0], -height / 2, enc_c[2]], [enc_h[0], height / 2 + 0.01, enc_h[2]], 0.0, kind="wall", inward=True,
          faces=(0, 1, 4, 5))
    light = _sun(rng, outdoor=False)
    light.ambient *= 1.3
    return Scene("corridor", b.build(), light, None, outdoor=False,
                 info={"half_width": float(w), "height": float(height)})


def build_street(rng, pool, positions, yaws) -> Scene:
    b = SceneBuilder(rng, pool)
    cl, tang, normal = _centreline(positions, float(yaws[0]), 1.0, extend=rng.uniform(60, 120))
    xz = positions[:, [0, 2]]
    dev = np.min(np.linalg.norm(xz[:, None] - cl[None], axis=2), axis=1).max() if len(cl) < 20000 else 0.0
    w = max(rng.uniform(5.0, 9.0), dev + 3.0)
    lo = np.array([cl[:, 0].min(), 0, cl[:, 1].min()])
    hi = np.array([cl[:, 0].max(), 0, cl[:, 1].max()])
    _ground(b, lo, hi, 300.0, kind="ground", tpm=rng.uniform(60, 120))
    facade = [pool.get("facade", new=True) for _ in range(3)]
    s_total = len(cl) - 1  # spacing 1 m: index = arclength
    sidewalk = rng.uniform(1.5, 3.0)
    walk_tex = pool.get("floor")
    for side in (-1.0, 1.0):
        s = rng.uniform(0, 5)
        while s < s_total:
            length = rng.uniform(6, 22)
            mid = int(min(s + length / 2, s_total))
            yaw = _yaw_of(tang[mid])
            depth = rng.uniform(6, 15)
            height = float(np.clip(rng.lognormal(np.log(10), 0.55), 3.5, 45))
            setback = rng.uniform(0, 1.5)
            c2 = cl[mid] + side * normal[mid] * (w + setback + depth / 2)
            c = np.array([c2[0], -height / 2, c2[1]])
            h = np.array([depth / 2, height / 2, length / 2])
            if _clear(positions, c, h, yaw, 2.5):
                b.box(c, h, yaw, tex=facade[int(rng.integers(3))], texels_per_m=rng.uniform(25, 60),
                      faces=(0, 1, 2, 4, 5))
            s += length + (0 if rng.random() < 0.6 else rng.uniform(2, 10))
        for i in range(0, s_total, 6):  # sidewalk, parked cars, poles and trees
            yaw = _yaw_of(tang[i])
            c2 = cl[i] + side * normal[i] * (w - sidewalk / 2)
            hs = 0.07 + 0.003 * ((i // 6) % 2)  # overlapping segments in turns: tops not coplanar
            c, h = np.array([c2[0], -hs, c2[1]]), np.array([sidewalk / 2, hs, 3.0])
            if _clear(positions, c, h, yaw, 1.0):
                b.box(c, h, yaw, tex=walk_tex, texels_per_m=80, faces=(0, 1, 2, 4, 5))
            r = rng.random()
            if r < 0.3:
                c2 = cl[i] + side * normal[i] * (w - sidewalk - 1.1)
                c, h = np.array([c2[0], -0.75, c2[1]]), np.array([0.9, 0.75, 2.2])
                if _clear(positions, c, h, yaw, 1.5):
                    b.box(c, h, yaw + rng.normal(0, 0.05), kind="object")
            elif r < 0.45:
                c2 = cl[i] + side * normal[i] * (w - 0.5)
                tall = rng.uniform(2.5, 5.0)
                c, h = np.array([c2[0], -tall / 2, c2[1]]), np.array([0.12, tall / 2, 0.12])
                if _clear(positions, c, h, 0.0, 1.0):
                    b.box(c, h, 0.0, kind="object", texels_per_m=150)
                    if rng.random() < 0.5:
                        crown = rng.uniform(0.8, 1.6)
                        cc = np.array([c2[0], -tall - crown * 0.8, c2[1]])
                        if _clear(positions, cc, [crown, crown * 0.8, crown], yaw, 1.0):
                            b.box(cc, [crown, crown * 0.8, crown], rng.uniform(0, np.pi), kind="ground")
    light = _sun(rng, outdoor=True)
    light.cloud_tex = pool.add_image(make_cloud_texture(rng), "clouds")
    return Scene("street", b.build(), light, None, outdoor=True, info={"half_width": float(w)})


def build_open(rng, pool, positions, yaws) -> Scene:
    b = SceneBuilder(rng, pool)
    lo, hi = _path_bounds(positions)
    _ground(b, lo, hi, 400.0, kind="ground", tpm=rng.uniform(60, 130))
    region = 35.0
    area = (hi[0] - lo[0] + 2 * region) * (hi[2] - lo[2] + 2 * region)
    count = int(np.clip(area / 50, 25, 220))
    for _ in range(count):
        kind = rng.choice(["crate", "crate", "block", "wall", "pillar", "tree"])
        x = rng.uniform(lo[0] - region, hi[0] + region)
        z = rng.uniform(lo[2] - region, hi[2] + region)
        yaw = rng.uniform(-np.pi, np.pi)
        if kind == "crate":
            h = rng.uniform(0.2, 1.0, 3)
        elif kind == "block":
            h = rng.uniform(1.0, 4.0, 3)
        elif kind == "wall":
            h = np.array([rng.uniform(1.5, 6), rng.uniform(0.5, 2.0), rng.uniform(0.1, 0.3)])
        elif kind == "pillar":
            r = rng.uniform(0.15, 0.5)
            h = np.array([r, rng.uniform(1.5, 5), r])
        else:
            tall = rng.uniform(1.5, 4)
            trunk = np.array([0.15, tall / 2, 0.15])
            crown = rng.uniform(0.8, 2.0)
            if _clear(positions, [x, -tall / 2, z], trunk, 0.0, 1.2) and \
                    _clear(positions, [x, -tall - crown * 0.7, z], [crown, crown * 0.7, crown], yaw, 1.2):
                b.box([x, -tall / 2, z], trunk, 0.0, kind="object", texels_per_m=150)
                b.box([x, -tall - crown * 0.7, z], [crown, crown * 0.7, crown], yaw, kind="ground")
            continue
        c = np.array([x, -h[1], z])
        if _clear(positions, c, h, yaw, 1.2):
            b.box(c, h, yaw, kind="object")
    # far structures: give depth variety towards the horizon
    centre = (lo + hi) / 2
    for _ in range(int(rng.integers(6, 16))):
        ang = rng.uniform(0, 2 * np.pi)
        dist = rng.uniform(80, 250)
        h = np.array([rng.uniform(5, 30), rng.uniform(5, 40), rng.uniform(5, 30)])
        c = np.array([centre[0] + dist * np.sin(ang), -h[1], centre[2] + dist * np.cos(ang)])
        if _clear(positions, c, h, ang, 5.0):
            b.box(c, h, ang, kind="facade", texels_per_m=rng.uniform(8, 25))
    light = _sun(rng, outdoor=True)
    light.cloud_tex = pool.add_image(make_cloud_texture(rng), "clouds")
    return Scene("open", b.build(), light, None, outdoor=True, info={})


_BUILDERS = {"room": build_room, "corridor": build_corridor, "street": build_street, "open": build_open}


def build_scene(preset: str, rng: np.random.Generator, positions: np.ndarray, yaws: np.ndarray,
                pool: TexturePool | None = None, pack: bool = True) -> Scene:
    """Build a scene preset around a camera path (`positions` (N,3) world, `yaws` (N,) headings).
    `pack=False` leaves `scene.textures` to be packed later (`scene.textures = pool.bank()`), e.g. after moving
    objects added their textures to the pool."""
    if preset not in _BUILDERS:
        raise ValueError(f"unknown scene preset {preset!r}; expected one of {SCENE_PRESETS}")
    pool = pool or TexturePool(rng)
    scene = _BUILDERS[preset](rng, pool, np.asarray(positions, np.float64), np.asarray(yaws, np.float64))
    if pack:
        scene.textures = pool.bank()
    scene.detail = make_detail_bank(rng)
    return scene
