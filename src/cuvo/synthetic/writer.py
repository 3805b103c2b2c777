"""Write a synthetic sequence to disk in TartanAir's layout (default) or the KITTI odometry / TUM RGB-D layouts.

TartanAir (`layout="tartanair"`), in `out_dir`:
```
image_left/000000_left.png            RGB, 8 bit
depth_left/000000_left_depth.npy      (H,W) float32 z-depth in metres (sky: 1000)
flow/000000_000001_flow.npy           (H,W,2) float32 flow i -> i+1, u then v (pixels)
flow/000000_000001_mask.npy           (H,W) uint8: 0 valid, 1 cross-occlusion, 10 self-occlusion,
                                      100 out of view; + 128 on moving-object pixels
seg_left/000000_left_seg.npy          (H,W) uint8 object ids: 0 sky, 1 static scene, 1 + k moving object k
pose_left.txt                         tx ty tz qx qy qz qw per frame, NED, camera-to-world
camera.yaml                           fx, fy, cx, cy, width, height
scene.json                            seed, configuration, scene, lighting, textures, moving objects
```
KITTI odometry (`layout="kitti"`), in `out_dir` (the dataset root): `sequences/SS/image_2/000000.png`
(colour) and `image_0/` (grey), `sequences/SS/calib.txt` (P0..P3 = K [I | 0], no stereo baseline),
`sequences/SS/times.txt`, `poses/SS.txt` (12 numbers per line, `T_w_c` relative to the first camera, so
the first pose is the identity, as in KITTI), plus `sequences/SS/scene.json`.
TUM RGB-D (`layout="tum"`), in `out_dir`: `rgb/<t>.png`, `rgb.txt`, `depth/<t>.png` (uint16, metres x
5000, 0 = no depth) with `depth.txt`, `groundtruth.txt` (`t tx ty tz qx qy qz qw`, camera-to-world,
OpenCV axes), `camera.yaml`, `scene.json`; timestamps 1305031102.0 + i / fps. (TUM's adapter picks the
camera from the folder name; pass it the one in camera.yaml.)
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from cuvo.synthetic.world import SynthConfig, World, build_world, iter_frames
from cuvo.errors import UserError

LAYOUTS = ("tartanair", "kitti", "tum")
TUM_TIME0 = 1305031102.0

# what each layout writes at the top of out_dir (removed first by overwrite=True; nothing else is touched)
_OWNED = {
    "tartanair": ("image_left", "depth_left", "flow", "seg_left", "pose_left.txt", "camera.yaml", "scene.json"),
    "kitti": ("sequences", "poses"),
    "tum": ("rgb", "depth", "rgb.txt", "depth.txt", "groundtruth.txt", "camera.yaml", "scene.json"),
}


def _prepare(out_dir: Path, layout: str, overwrite: bool) -> None:
    from cuvo.output_folder import prepare_output_dir

    prepare_output_dir(out_dir, _OWNED[layout], overwrite, "cuvo synth")


def _write_png(path: Path, image: np.ndarray) -> None:
    bgr = image[..., ::-1] if image.ndim == 3 else image
    if not cv2.imwrite(str(path), np.ascontiguousarray(bgr), [cv2.IMWRITE_PNG_COMPRESSION, 1]):
        raise UserError(f"{path}: cannot write image")


def _camera_yaml(world: World) -> str:
    fx, fy, cx, cy = (float(v) for v in world.intrinsics)
    H, W = world.size
    return (f"# pinhole camera of this synthetic sequence (pixel centres at integer coordinates)\n"
            f"camera_model: pinhole\nfx: {fx!r}\nfy: {fy!r}\ncx: {cx!r}\ncy: {cy!r}\nwidth: {W}\nheight: {H}\n")


def _trajectory(world: World, T_w_c: np.ndarray, timestamps: np.ndarray):
    from cuvo.trajectory.trajectory import Trajectory

    return Trajectory(timestamps, T_w_c)


def generate_sequence(out_dir, config: SynthConfig | World, layout: str = "tartanair", overwrite: bool = False,
                      sequence: str = "00", progress: bool = False) -> Path:
    """Render a sequence and write it in `layout`; returns the folder holding the frames (TartanAir and TUM:
    `out_dir`; KITTI: `out_dir/sequences/<sequence>`). Frames are rendered and written one at a time."""
    from cuvo.trajectory.io import write_kitti, write_tartanair, write_tum

    if layout not in LAYOUTS:
        raise UserError(f"unknown layout {layout!r}; expected one of {', '.join(LAYOUTS)}")
    world = config if isinstance(config, World) else build_world(config.validate())
    out_dir = Path(out_dir)
    _prepare(out_dir, layout, overwrite)
    n = len(world.path.T_w_c)
    description = world.description()
    description["layout"] = layout
    if layout == "tartanair":
        seq_dir = out_dir
        for sub in ("image_left", "depth_left", "flow", "seg_left"):
            (seq_dir / sub).mkdir()
    elif layout == "kitti":
        seq_dir = out_dir / "sequences" / sequence
        (seq_dir / "image_2").mkdir(parents=True)
        (seq_dir / "image_0").mkdir()
        (out_dir / "poses").mkdir()
    else:
        seq_dir = out_dir
        (seq_dir / "rgb").mkdir()
        (seq_dir / "depth").mkdir()
    tum_times = np.array([float(f"{t:.6f}") for t in TUM_TIME0 + np.arange(n) / world.config.fps])
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="frame", desc=f"synth {layout}")
    for rec in iter_frames(world):
        i, view = rec.index, rec.view
        if layout == "tartanair":
            _write_png(seq_dir / "image_left" / f"{i:06d}_left.png", view.image)
            np.save(seq_dir / "depth_left" / f"{i:06d}_left_depth.npy", view.depth.astype(np.float32))
            np.save(seq_dir / "seg_left" / f"{i:06d}_left_seg.npy", view.seg)
            if rec.flow is not None:
                np.save(seq_dir / "flow" / f"{i:06d}_{i + 1:06d}_flow.npy", rec.flow.astype(np.float32))
                np.save(seq_dir / "flow" / f"{i:06d}_{i + 1:06d}_mask.npy", rec.mask.astype(np.uint8))
        elif layout == "kitti":
            _write_png(seq_dir / "image_2" / f"{i:06d}.png", view.image)
            _write_png(seq_dir / "image_0" / f"{i:06d}.png", cv2.cvtColor(view.image, cv2.COLOR_RGB2GRAY))
        else:
            stamp = f"{tum_times[i]:.6f}"
            _write_png(seq_dir / "rgb" / f"{stamp}.png", view.image)
            depth = np.where(view.depth >= 1000.0 - 1e-3, 0.0, view.depth * 5000.0)
            cv2.imwrite(str(seq_dir / "depth" / f"{stamp}.png"), np.clip(np.rint(depth), 0, 65535).astype(np.uint16))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    T_w_c = world.path.T_w_c
    if layout == "tartanair":
        write_tartanair(seq_dir / "pose_left.txt", _trajectory(world, T_w_c, np.arange(n, dtype=np.float64)))
        (seq_dir / "camera.yaml").write_text(_camera_yaml(world))
    elif layout == "kitti":
        fx, fy, cx, cy = (float(v) for v in world.intrinsics)
        P = f"{fx:.12e} 0.000000000000e+00 {cx:.12e} 0.000000000000e+00 0.000000000000e+00 {fy:.12e} {cy:.12e} " \
            f"0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00"
        (seq_dir / "calib.txt").write_text("".join(f"P{k}: {P}\n" for k in range(4)))
        rel = np.linalg.inv(T_w_c[0]) @ T_w_c  # KITTI: poses relative to the first camera
        write_kitti(out_dir / "poses" / f"{sequence}.txt", _trajectory(world, rel, world.timestamps),
                    times_path=seq_dir / "times.txt")
        description["kitti_world"] = "first camera frame (poses/XX.txt = inv(T_w_c0) @ T_w_ci)"
    else:
        stamps = [f"{t:.6f}" for t in tum_times]
        header = "# color images\n# file: 'cuvo synthetic'\n# timestamp filename\n"
        (seq_dir / "rgb.txt").write_text(header + "".join(f"{s} rgb/{s}.png\n" for s in stamps))
        (seq_dir / "depth.txt").write_text(header.replace("color", "depth") +
                                           "".join(f"{s} depth/{s}.png\n" for s in stamps))
        write_tum(seq_dir / "groundtruth.txt", _trajectory(world, T_w_c, tum_times))
        (seq_dir / "camera.yaml").write_text(_camera_yaml(world))
        description["tum_time0"] = TUM_TIME0
    (seq_dir / "scene.json").write_text(json.dumps(description, indent=1))
    return seq_dir
