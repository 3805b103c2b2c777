"""CUVO next to the classical and constant-velocity baselines on a clip (a real KITTI clip or held-out
rendered sequences), under the same protocols.

Methods: each given CUVO model (`VORunner`, unit steps; optionally also refined on its flow, or on OpenCV's DIS
flow, in rows of their own: beyond the paper), a classical monocular VO (ORB + essential matrix +
`recoverPose`, `cuvo.vo.baselines.ClassicalVO`) and constant velocity (a fixed forward step). Monocular
estimates have no scale, so every method is evaluated with each step rescaled to the ground-truth step length
(`tartanvo` + `per-frame`: TartanVO's protocol) and under `sim3` (Umeyama with scale over the whole clip).

The clip folder holds `image_0/` (or `image_2/`) frames, `calib.txt` (P0 row, labelled or not), `poses.txt`
(KITTI 3x4 rows) and optionally `times*.txt`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cuvo.errors import UserError

PROTOCOLS = (("tartanvo", "per-frame"), ("sim3", "none"))
"""(protocol, gt_scale) pairs every method is evaluated under."""


@dataclass
class Clip:
    """A KITTI clip in memory."""

    frames: list
    """(H,W) uint8 grayscale or (H,W,3) RGB images, in order."""
    timestamps: np.ndarray
    """(N,) seconds."""
    intrinsics: tuple[float, float, float, float]
    """fx, fy, cx, cy of the frames."""
    gt: object
    """`Trajectory` of the N ground-truth poses (camera-to-world, OpenCV camera frame)."""
    name: str


def render_clip(seed: int, style: str = "driving", frames: int = 24, size: tuple[int, int] = (448, 640),
                moving_objects: int = 1) -> Clip:
    """A rendered synthetic sequence (`cuvo.synthetic`) as a clip: exact poses, a TartanAir-like camera."""
    from cuvo.synthetic import SynthConfig, build_world
    from cuvo.trajectory.trajectory import Trajectory

    config = SynthConfig(frames=frames, seed=seed, style=style, width=size[1], height=size[0],
                         moving_objects=moving_objects).validate()
    world = build_world(config)
    images = [world.render(i).image for i in range(frames)]
    return Clip(images, np.asarray(world.timestamps, dtype=np.float64), tuple(float(v) for v in world.intrinsics),
                Trajectory(world.timestamps, world.T_w_c), f"synthetic_{style}_seed{seed}")


def load_clip(folder: str | Path, max_frames: int | None = None) -> Clip:
    """Read a KITTI clip folder (see the module docstring)."""
    from cuvo.data.cameras import read_intrinsics_file
    from cuvo.data.images import decode_image
    from cuvo.trajectory.io import read_kitti
    from cuvo.trajectory.trajectory import Trajectory

    folder = Path(folder)
    image_dir = next((folder / d for d in ("image_0", "image_2") if (folder / d).is_dir()), None)
    if image_dir is None:
        raise UserError(f"{folder}: no image_0/ or image_2/ folder of frames")
    paths = sorted(image_dir.glob("*.png"))
    if max_frames is not None:
        paths = paths[:max_frames]
    if len(paths) < 3:
        raise UserError(f"{image_dir}: need at least 3 frames, found {len(paths)}")
    camera = read_intrinsics_file(folder / "calib.txt")
    poses = read_kitti(folder / "poses.txt").T_w_c
    if len(poses) < len(paths):
        raise UserError(f"{folder / 'poses.txt'}: {len(poses)} poses for {len(paths)} frames")
    times_file = next(iter(sorted(folder.glob("times*.txt"))), None)
    if times_file is not None:
        timestamps = np.loadtxt(times_file, dtype=np.float64).reshape(-1)[: len(paths)]
    else:
        timestamps = np.arange(len(paths)) / 10.0  # KITTI records at 10 Hz
    frames = [decode_image(p) for p in paths]
    return Clip(frames, timestamps, (camera.fx, camera.fy, camera.cx, camera.cy),
                Trajectory(timestamps, poses[: len(paths)]), folder.name)


DIS_ROW = "{name} + DIS flow"
"""The row of a model's pose network on OpenCV's DIS flow (`cuvo run --flow dis`, beyond the paper)."""
DIS_PRESET = "ultrafast"
"""The DIS preset of that row (`cuvo run`'s default, and `cuvo experiment error-sources`')."""
FULL_VIEW_ROW = "{name} full view"
"""The row of a model on the whole frame resized to the network size (`VORunner(view=frame size)`: the
intrinsics carry the anisotropy) instead of TartanVO's centre crop."""


def run_methods(clip: Clip, models: dict, device: str = "cpu", progress=None, refine: bool = False,
                flow_dis: bool = False, full_view: bool = False, uncertainty: dict | None = None) -> dict:
    """{method: (Trajectory, seconds)} for the given CUVO models ({name: model}) and the two baselines.
    `refine`: each model also gets a row "<name> + refine" (`cuvo.vo.refine`, beyond the paper); `flow_dis`:
    a row "<name> + DIS flow" (`VORunner(flow="dis")`, preset `DIS_PRESET`, beyond the paper); `full_view`: a
    row `FULL_VIEW_ROW`. The row `<name>` is always the pure CUVO model. `uncertainty`, when given, receives
    {row: (N-1,6) pose uncertainty} of every model row (NaN where the row has none)."""
    from cuvo.vo.baselines import ClassicalVO, constant_velocity_trajectory
    from cuvo.vo.runner import VORunner

    variants = [("{name}", {})]
    if refine:
        variants.append(("{name} + refine", {"refine": True}))
    if flow_dis:
        variants.append((DIS_ROW, {"flow": "dis", "dis_preset": DIS_PRESET}))
    if full_view:
        variants.append((FULL_VIEW_ROW, {"view": tuple(int(v) for v in np.asarray(clip.frames[0]).shape[:2])}))
    out = {}
    for name, model in models.items():
        for row, options in variants:
            start = time.perf_counter()
            # fp32 on every machine: the tables must not change with the CPU's bf16 units ("auto")
            runner = VORunner(model, intrinsics=clip.intrinsics, scale="unit", device=device, precision="fp32",
                              **options)
            result = runner.run(zip(clip.timestamps, clip.frames), progress=progress)
            out[row.format(name=name)] = (result.trajectory, time.perf_counter() - start)
            if uncertainty is not None:
                uncertainty[row.format(name=name)] = result.pose_uncertainty
    start = time.perf_counter()
    classical = ClassicalVO(clip.intrinsics).run(zip(clip.timestamps, clip.frames))
    out["classical (ORB + E)"] = (classical, time.perf_counter() - start)
    out["constant velocity"] = (constant_velocity_trajectory(clip.timestamps), 0.0)
    return out


def evaluate_methods(trajectories: dict, gt) -> dict:
    """{method: {"protocol+gt_scale": {"ate_rmse", "rpe_trans_rmse", "rpe_rot_deg_rmse"}}} (m, m, deg)."""
    from cuvo.trajectory.protocols import evaluate_pair

    table = {}
    for name, (traj, seconds) in trajectories.items():
        row = {"seconds": round(seconds, 2)}
        for protocol, gt_scale in PROTOCOLS:
            result = evaluate_pair(traj, gt, protocol=protocol, gt_scale=gt_scale, match="index")
            row[_key(protocol, gt_scale)] = {"ate_rmse": result.ate.rmse, "rpe_trans_rmse": result.rpe.trans.rmse,
                                             "rpe_rot_deg_rmse": result.rpe.rot_deg.rmse,
                                             "alignment_warning": result.alignment_warning}
        table[name] = row
    return table


def mean_table(tables: list[dict]) -> dict:
    """The element-wise mean of several `evaluate_methods` tables with the same methods (seconds summed)."""
    if not tables:
        raise ValueError("mean_table needs at least one table")
    out = {}
    for name in tables[0]:
        row = {"seconds": round(sum(t[name]["seconds"] for t in tables), 2)}
        for key in (k for k in tables[0][name] if k != "seconds"):
            values = tables[0][name][key]
            row[key] = {m: float(np.mean([t[name][key][m] for t in tables])) for m in values if m != "alignment_warning"}
            warnings = sorted({w for t in tables if (w := t[name][key].get("alignment_warning"))})
            row[key]["alignment_warning"] = "; ".join(warnings) if warnings else None
        out[name] = row
    return out


def _key(protocol: str, gt_scale: str) -> str:
    return protocol if gt_scale == "none" else f"{protocol}+gt-scale"


MARK = "†"
"""Marks an ATE whose alignment was degenerate or ill-conditioned (`cuvo.trajectory.align.alignment_condition`)."""


def markdown_table(table: dict) -> str:
    """One row per method: ATE and RPE (δ = 1 frame) under each protocol, and the run time."""
    keys = [_key(p, s) for p, s in PROTOCOLS]
    head = "| method | " + " | ".join(f"ATE [m] {k} | RPE trans [m] {k} | RPE rot [deg] {k}" for k in keys) + " | time [s] |"
    lines = [head, "|---|" + "---|---|---|" * len(keys) + "---|"]
    for name, row in table.items():
        cells = []
        for k in keys:
            r = row[k]
            mark = MARK if r.get("alignment_warning") else ""
            cells += [f"{r['ate_rmse']:.3f}{mark}", f"{r['rpe_trans_rmse']:.4f}", f"{r['rpe_rot_deg_rmse']:.3f}"]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {row['seconds']:.1f} |")
    warnings = sorted({r["alignment_warning"] for row in table.values() for k in keys
                       if (r := row[k]).get("alignment_warning")})
    lines += [""] + [f"{MARK} {w}" for w in warnings] if warnings else []
    return "\n".join(lines)
