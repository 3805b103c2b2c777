"""The synthetic world: configuration, scene + trajectory + moving objects, and in-memory rendering.

    config = SynthConfig(frames=50, seed=3, style="handheld", moving_objects=2)
    seq = render_sequence(config)          # images, depths, flows, masks, poses (OpenCV T_w_c), intrinsics
    sample = seq.pair(0)                   # a PairSample (torch) for frames 0 -> 1
    world = build_world(config)            # to render any other camera pose in the same scene:
    views = render_views(world, T_w_c_list, intrinsics, (H, W), times)
    sample = render_pair(world, T_w_c0, T_w_c1, intrinsics, (H, W))

Everything is deterministic from `config.seed`: the trajectory, scene, textures, lighting, moving objects
and sensor noise each draw from their own child of `numpy.random.SeedSequence(seed)`, so e.g. adding moving
objects leaves the scene and the camera path unchanged.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np
import torch

from cuvo.synthetic.moving_objects import add_moving_objects
from cuvo.synthetic.render import View, decode_mask, exact_flow, render_view
from cuvo.synthetic.scene import SCENE_PRESETS, Scene, TexturePool, build_scene
from cuvo.synthetic.trajectories import MOTION_STYLES, CameraPath, make_trajectory
from cuvo.errors import UserError

GENERATOR_VERSION = 1

# scene presets chosen for each style when `scene="auto"` (drawn from the seed)
AUTO_SCENES = {
    "driving": ("street", "street", "open"),
    "handheld": ("room", "corridor", "street", "open"),
    "rotation": ("room", "street", "open"),
    "hover": ("room", "corridor", "open"),
}


@dataclass
class SynthConfig:
    """Parameters of one synthetic sequence. Intrinsics default to TartanAir's camera scaled to the size:
    fx = fy = 320 * width / 640, cx = width / 2, cy = height / 2 (640x480: 320, 320, 320, 240)."""

    frames: int = 100
    seed: int = 0
    style: str = "handheld"
    scene: str = "auto"
    width: int = 640
    height: int = 480
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    moving_objects: int = 0
    fps: float = 10.0
    lod_bias: float = 0.75
    noise_sigma: float = 0.0

    def validate(self) -> "SynthConfig":
        """Raise `UserError` with a clear message for any bad value; returns self."""
        if not isinstance(self.frames, (int, np.integer)) or self.frames < 1:
            raise UserError(f"frames must be a positive integer, got {self.frames!r}")
        if not isinstance(self.width, (int, np.integer)) or not isinstance(self.height, (int, np.integer)) \
                or self.width < 1 or self.height < 1:
            raise UserError(f"image size must be positive, got {self.width}x{self.height}")
        if self.width < 8 or self.height < 8:
            raise UserError(f"image size must be at least 8x8, got {self.width}x{self.height}")
        if self.style not in MOTION_STYLES:
            raise UserError(f"unknown style {self.style!r}; expected one of {', '.join(MOTION_STYLES)}")
        if self.scene != "auto" and self.scene not in SCENE_PRESETS:
            raise UserError(f"unknown scene {self.scene!r}; expected auto or one of {', '.join(SCENE_PRESETS)}")
        if not isinstance(self.moving_objects, (int, np.integer)) or not 0 <= self.moving_objects <= 200:
            raise UserError(f"moving objects must be an integer in 0..200, got {self.moving_objects!r}")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise UserError(f"seed must be a non-negative integer, got {self.seed!r}")
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise UserError(f"{name} must be positive, got {value}")
        if not self.fps > 0:
            raise UserError(f"fps must be positive, got {self.fps}")
        if self.noise_sigma < 0:
            raise UserError(f"noise sigma must be >= 0, got {self.noise_sigma}")
        return self

    @property
    def size(self) -> tuple[int, int]:
        """(H, W)."""
        return int(self.height), int(self.width)

    def intrinsics(self) -> np.ndarray:
        """(4,) float64 fx, fy, cx, cy."""
        f = 320.0 * self.width / 640.0
        return np.array([self.fx or f, self.fy or self.fx or f,
                         self.width / 2.0 if self.cx is None else self.cx,
                         self.height / 2.0 if self.cy is None else self.cy], dtype=np.float64)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class World:
    """A built world: the scene (with its moving objects), the camera path, the camera."""

    config: SynthConfig
    scene: Scene
    path: CameraPath
    intrinsics: np.ndarray
    size: tuple[int, int]
    noise_seeds: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def T_w_c(self) -> np.ndarray:
        return self.path.T_w_c

    @property
    def timestamps(self) -> np.ndarray:
        return np.arange(len(self.path.T_w_c), dtype=np.float64) / self.config.fps

    def render(self, index: int) -> View:
        """Render frame `index` of the sequence."""
        c = self.config
        return render_view(self.scene, self.path.T_w_c[index], self.intrinsics, self.size, float(index),
                           lod_bias=c.lod_bias, noise_sigma=c.noise_sigma,
                           noise_seed=int(self.noise_seeds[index]) if len(self.noise_seeds) else None)

    def object_poses(self) -> np.ndarray:
        """(K,N,4,4) float64 poses T_w_o of the moving objects at every frame."""
        n = len(self.path.T_w_c)
        return np.array([[m.pose(t) for t in range(n)] for m in self.scene.movers]).reshape(-1, n, 4, 4)

    def description(self) -> dict:
        """A JSON-ready description (written as scene.json)."""
        c = self.config
        s = self.scene
        return {
            "generator": "cuvo.synthetic", "version": GENERATOR_VERSION, "seed": int(c.seed),
            "config": c.to_dict(), "scene": s.preset, "style": self.path.style,
            "intrinsics": {"fx": float(self.intrinsics[0]), "fy": float(self.intrinsics[1]),
                           "cx": float(self.intrinsics[2]), "cy": float(self.intrinsics[3]),
                           "width": int(self.size[1]), "height": int(self.size[0])},
            "frames": int(len(self.path.T_w_c)), "fps": float(c.fps),
            "trajectory_params": _jsonable(self.path.params),
            "lighting": s.lighting.to_json(), "textures": list(s.textures.recipes),
            "scene_info": _jsonable(s.info), "rectangles": int(len(s.static)),
            "moving_objects": [m.to_json() for m in s.movers],
            "depth": {"kind": "z-depth (OpenCV z)", "unit": "m", "sky_depth": 1000.0},
            "mask_codes": {"valid": 0, "cross_occlusion": 1, "self_occlusion": 10, "out_of_view": 100,
                           "moving_object_flag": 128},
            "seg_ids": {"sky": 0, "static": 1, "moving_object_k": "1 + k (k = 1..K)"},
            "world_frame": "scene world: OpenCV-like, gravity along +y, ground at y = 0; pose files use the "
                           "layout's own convention (TartanAir: NED)",
        }


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def build_world(config: SynthConfig) -> World:
    """Build the scene, camera path and moving objects of a configuration (deterministic from its seed)."""
    config.validate()
    ss = np.random.SeedSequence(int(config.seed))
    s_traj, s_scene, s_pick, s_objects, s_noise = ss.spawn(5)
    path = make_trajectory(config.style, int(config.frames), np.random.default_rng(s_traj))
    preset = config.scene
    if preset == "auto":
        preset = str(np.random.default_rng(s_pick).choice(AUTO_SCENES[config.style]))
    rng_scene = np.random.default_rng(s_scene)
    pool = TexturePool(rng_scene)
    scene = build_scene(preset, rng_scene, path.positions, path.yaw, pool, pack=False)
    if config.moving_objects:
        rng_obj = np.random.default_rng(s_objects)
        pool.rng = rng_obj
        add_moving_objects(scene, path, int(config.moving_objects), rng_obj, pool)
    scene.textures = pool.bank()
    noise_seeds = np.random.default_rng(s_noise).integers(0, 2**62, size=int(config.frames))
    return World(config, scene, path, config.intrinsics(), config.size, noise_seeds)


@dataclass
class FrameRecord:
    """Frame `index` of a sequence and the flow/mask to the next frame (None for the last frame)."""

    index: int
    view: View
    flow: np.ndarray | None  # (H,W,2) float32
    mask: np.ndarray | None  # (H,W) uint8


def iter_frames(world: World) -> Iterator[FrameRecord]:
    """Render a sequence frame by frame (constant memory): each record holds frame i and flow i -> i+1."""
    n = len(world.path.T_w_c)
    previous = world.render(0)
    for i in range(1, n):
        current = world.render(i)
        flow, mask = exact_flow(world.scene, previous, current)
        yield FrameRecord(i - 1, previous, flow, mask)
        previous = current
    yield FrameRecord(n - 1, previous, None, None)


@dataclass
class SyntheticSequence:
    """A rendered sequence in memory (numpy; poses OpenCV camera-to-world in the scene world)."""

    images: np.ndarray  # (N,H,W,3) uint8 RGB
    depths: np.ndarray  # (N,H,W) float32 z-depth (m)
    flows: np.ndarray  # (N-1,H,W,2) float32 flow i -> i+1 (u, v)
    masks: np.ndarray  # (N-1,H,W) uint8 TartanAir codes (+128 on moving objects)
    seg: np.ndarray  # (N,H,W) uint8 0 sky, 1 static, 1+k moving object k
    T_w_c: np.ndarray  # (N,4,4) float64
    intrinsics: np.ndarray  # (4,) float64
    timestamps: np.ndarray  # (N,) float64 seconds
    object_poses: np.ndarray  # (K,N,4,4) float64 T_w_o of the moving objects
    world: World

    def __len__(self) -> int:
        return len(self.images)

    @property
    def motions(self) -> np.ndarray:
        """(N-1,4,4) pair motions T_ci_ci+1 = inv(T_w_ci) @ T_w_ci+1."""
        return np.linalg.inv(self.T_w_c[:-1]) @ self.T_w_c[1:]

    def image_tensor(self, i: int, image_dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """(3,H,W) RGB of frame i in [0,255], float32 or uint8 (a contiguous copy either way)."""
        from cuvo.data.images import image_to_tensor

        return image_to_tensor(self.images[i], image_dtype)

    def pair(self, i: int, image_dtype: torch.dtype = torch.float32):
        """`PairSample` (torch) of frames i -> i+1, with images (float32, or uint8 with `image_dtype`), flow,
        valid (mask == 0 ignoring the moving flag), dynamic, depths and the motion."""
        from cuvo.data.sample import PairSample

        valid, dynamic = decode_mask(self.masks[i])
        return PairSample(
            image0=self.image_tensor(i, image_dtype),
            image1=self.image_tensor(i + 1, image_dtype),
            intrinsics=torch.from_numpy(self.intrinsics.copy()),
            T_c0_c1=torch.from_numpy(self.motions[i].copy()),
            flow=torch.from_numpy(self.flows[i]).permute(2, 0, 1).contiguous(),
            valid=torch.from_numpy(valid), depth0=torch.from_numpy(self.depths[i].copy()),
            depth1=torch.from_numpy(self.depths[i + 1].copy()), dynamic=torch.from_numpy(dynamic),
            meta={"dataset": "synthetic", "sequence": f"seed{self.world.config.seed}", "indices": (i, i + 1),
                  "timestamps": (float(self.timestamps[i]), float(self.timestamps[i + 1]))})


def render_sequence(config: SynthConfig | World) -> SyntheticSequence:
    """Render a whole sequence in memory: images, depths, flows, masks, seg, poses (OpenCV `T_w_c`)."""
    world = config if isinstance(config, World) else build_world(config)
    images, depths, segs, flows, masks = [], [], [], [], []
    for rec in iter_frames(world):
        images.append(rec.view.image)
        depths.append(rec.view.depth)
        segs.append(rec.view.seg)
        if rec.flow is not None:
            flows.append(rec.flow)
            masks.append(rec.mask)
    H, W = world.size
    return SyntheticSequence(
        np.stack(images), np.stack(depths),
        np.stack(flows) if flows else np.zeros((0, H, W, 2), np.float32),
        np.stack(masks) if masks else np.zeros((0, H, W), np.uint8),
        np.stack(segs), world.path.T_w_c.copy(), world.intrinsics.copy(), world.timestamps, world.object_poses(),
        world)


def render_views(world: World | Scene, T_w_c, intrinsics=None, size: tuple[int, int] | None = None,
                 times=None, lod_bias: float = 0.75) -> list[View]:
    """Render arbitrary camera poses `T_w_c` (M,4,4) (OpenCV, scene world) in a world's scene at frame times
    `times` (default 0 for all; moving objects are placed at those times). `intrinsics` (4,) or (M,4) and
    `size` (H, W) default to the world's camera."""
    scene = world.scene if isinstance(world, World) else world
    T_w_c = np.asarray(T_w_c, np.float64).reshape(-1, 4, 4)
    M = len(T_w_c)
    if intrinsics is None:
        if not isinstance(world, World):
            raise ValueError("intrinsics are required when rendering a bare Scene")
        intrinsics = world.intrinsics
    if size is None:
        if not isinstance(world, World):
            raise ValueError("size is required when rendering a bare Scene")
        size = world.size
    intr = np.broadcast_to(np.asarray(intrinsics, np.float64), (M, 4))
    times = np.zeros(M) if times is None else np.broadcast_to(np.asarray(times, np.float64), (M,))
    return [render_view(scene, T_w_c[i], intr[i], size, float(times[i]), lod_bias=lod_bias) for i in range(M)]


def render_pair(world: World | Scene, T_w_c0, T_w_c1, intrinsics=None, size: tuple[int, int] | None = None,
                t0: float = 0.0, t1: float = 1.0, intrinsics1=None, size1: tuple[int, int] | None = None):
    """Render two arbitrary views and return their `PairSample` (torch): images, exact flow 0 -> 1, valid
    (mask code 0, moving objects included), dynamic, depths, intrinsics of view 0 and the motion
    `T_c0_c1 = inv(T_w_c0) @ T_w_c1`; `meta["mask"]` holds the raw mask codes."""
    from cuvo.data.sample import PairSample

    scene = world.scene if isinstance(world, World) else world
    v0 = render_views(world, T_w_c0, intrinsics, size, [t0])[0]
    v1 = render_views(world, T_w_c1, intrinsics if intrinsics1 is None else intrinsics1,
                      size if size1 is None else size1, [t1])[0]
    flow, mask = exact_flow(scene, v0, v1)
    valid, dynamic = decode_mask(mask)
    return PairSample(
        image0=torch.from_numpy(v0.image).permute(2, 0, 1).float(),
        image1=torch.from_numpy(v1.image).permute(2, 0, 1).float(),
        intrinsics=torch.from_numpy(v0.intrinsics.copy()),
        T_c0_c1=torch.from_numpy(np.linalg.inv(v0.T_w_c) @ v1.T_w_c),
        flow=torch.from_numpy(flow).permute(2, 0, 1).contiguous(), valid=torch.from_numpy(valid),
        depth0=torch.from_numpy(v0.depth.copy()), depth1=torch.from_numpy(v1.depth.copy()),
        dynamic=torch.from_numpy(dynamic),
        meta={"dataset": "synthetic", "mask": mask, "times": (t0, t1), "intrinsics1": v1.intrinsics.tolist()})
