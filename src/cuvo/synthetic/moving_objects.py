"""Independently moving boxes: their own rigid motion, placed where the camera sees them and never hits them.

A `MovingObject` is a textured box in its own frame o with a pose `T_w_o(t)` that is a function of the
(possibly fractional) frame time t: constant velocity in the ground plane, constant yaw rate and, for
floating objects, a vertical sinusoidal bob. The renderer moves the box's rectangles to `T_w_o(t)`; the flow
of its pixels comes from its own motion `T_w_o(t1) inv(T_w_o(t0))`, and the flow mask marks them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cuvo.synthetic.scene import QuadSet, Scene, SceneBuilder, TexturePool, box_faces, rot_y
from cuvo.synthetic.trajectories import CameraPath


@dataclass
class MovingObject:
    index: int  # owner id >= 1 (seg id = 1 + index)
    local: QuadSet  # rectangles in the object frame
    half: np.ndarray  # (3,) half extents
    p0: np.ndarray  # (3,) position at frame t0
    velocity: np.ndarray  # (3,) metres per frame
    yaw0: float
    yaw_rate: float  # radians per frame
    t0: float
    bob_amplitude: float = 0.0
    bob_period: float = 40.0

    def pose(self, t: float) -> np.ndarray:
        """T_w_o (4,4) at frame time t."""
        dt = float(t) - self.t0
        T = np.eye(4)
        T[:3, :3] = rot_y(self.yaw0 + self.yaw_rate * dt)
        T[:3, 3] = self.p0 + self.velocity * dt
        if self.bob_amplitude:
            T[1, 3] += self.bob_amplitude * np.sin(2 * np.pi * dt / self.bob_period)
        return T

    def quads_at(self, t: float) -> QuadSet:
        return self.local.transformed(self.pose(t))

    def to_json(self) -> dict:
        return {"index": self.index, "half_extents": self.half.tolist(), "p0": self.p0.tolist(),
                "velocity": self.velocity.tolist(), "yaw0": self.yaw0, "yaw_rate": self.yaw_rate, "t0": self.t0,
                "bob_amplitude": self.bob_amplitude, "bob_period": self.bob_period}


def _distance_to_moving_box(points: np.ndarray, obj: MovingObject, times: np.ndarray) -> np.ndarray:
    d = np.empty(len(points))
    for i, (p, t) in enumerate(zip(points, times)):
        T = obj.pose(t)
        local = (p - T[:3, 3]) @ T[:3, :3]
        q = np.abs(local) - obj.half
        d[i] = np.linalg.norm(np.maximum(q, 0)) + min(q.max(), 0)
    return d


def add_moving_objects(scene: Scene, path: CameraPath, count: int, rng: np.random.Generator,
                       pool: TexturePool) -> list[MovingObject]:
    """Place `count` moving boxes (fewer if no clear placement is found) and append them to `scene.movers`."""
    n = len(path.T_w_c)
    pos = path.positions
    times = np.arange(n, dtype=np.float64)
    first_group = scene.group_count() + 1000  # distinct from every static group
    bounds = scene.info.get("bounds")
    builder = SceneBuilder(rng, pool)
    placed: list[MovingObject] = []
    for k in range(count):
        for _attempt in range(80):
            ts = int(rng.integers(0, max(1, int(0.6 * n))))
            T = path.T_w_c[ts]
            fwd = T[:3, 2].copy()
            fwd[1] = 0
            fwd = fwd / max(np.linalg.norm(fwd), 1e-9) if np.linalg.norm(fwd) > 1e-6 else np.array([0, 0, 1.0])
            right = np.array([fwd[2], 0, -fwd[0]])
            preset = scene.preset
            floating = False
            if preset == "street":
                if rng.random() < 0.6:  # a car
                    half = np.array([0.9, 0.75, 2.1]) * rng.uniform(0.9, 1.1, 3)
                else:  # a pedestrian-like box
                    half = np.array([0.3, 0.85, 0.25]) * rng.uniform(0.8, 1.2, 3)
                dist, lateral, speed = rng.uniform(6, 25), rng.uniform(-6, 6), rng.uniform(0.1, 1.2)
            elif preset == "open":
                half = rng.uniform(0.3, 1.2, 3)
                dist, lateral, speed = rng.uniform(3, 15), rng.uniform(-6, 6), rng.uniform(0.05, 0.5)
                floating = rng.random() < 0.25
            else:  # room, corridor
                half = rng.uniform(0.12, 0.4, 3)
                dist, lateral, speed = rng.uniform(1.5, 5), rng.uniform(-1.0, 1.0), rng.uniform(0.02, 0.12)
                floating = rng.random() < 0.5
            heading = rng.uniform(-np.pi, np.pi)
            velocity = speed * np.array([np.sin(heading), 0.0, np.cos(heading)])
            p0 = T[:3, 3] + dist * fwd + lateral * right
            p0[1] = -half[1]
            if floating:
                p0[1] = -half[1] - rng.uniform(0.2, 1.5)
            obj = MovingObject(index=len(placed) + 1, local=QuadSet.empty(), half=half, p0=p0, velocity=velocity,
                               yaw0=float(rng.uniform(-np.pi, np.pi)), yaw_rate=float(np.radians(rng.uniform(-3, 3))),
                               t0=float(ts), bob_amplitude=float(rng.uniform(0.05, 0.2)) if floating else 0.0,
                               bob_period=float(rng.uniform(20, 60)))
            if _distance_to_moving_box(pos, obj, times).min() < 0.8:
                continue
            if bounds is not None:  # stay inside the room
                lo, hi = np.asarray(bounds[0]) + 0.1, np.asarray(bounds[1]) - 0.1
                centres = np.array([obj.pose(t)[:3, 3] for t in (0.0, n - 1.0)])
                r = np.linalg.norm(half)
                if (centres - r < lo).any() or (centres + r > hi).any():
                    continue
            tex = pool.get("poster" if rng.random() < 0.4 else "object", new=True)
            tint = np.clip(rng.uniform(0.7, 1.4, 3), 0.5, 1.5)
            group = first_group + k
            rows = []
            for o, ea, eb in box_faces(np.zeros(3), half, np.eye(3)):
                builder.rows = []
                builder.quad(o, ea, eb, tex=tex, texels_per_m=rng.uniform(100, 250), group=group, tint=tint)
                rows.append(builder.rows[0])
            local = QuadSet.concat(rows)
            local.owner = np.full(len(local), obj.index, np.int64)
            obj.local = local
            placed.append(obj)
            break
    scene.movers.extend(placed)
    return placed
