"""KITTI odometry: `sequences/XX/image_0|1|2|3`, `calib.txt`, `times.txt` and `poses/XX.txt`.

```
ROOT/                              (the `dataset/` folder of the odometry download)
    sequences/06/image_0/000000.png ...    left gray  (image_1 right gray, image_2 left colour, image_3 right colour)
    sequences/06/calib.txt                 P0: .. P3: (12 numbers each, rectified 3x4 projections)
    sequences/06/times.txt                 one timestamp (s) per frame
    poses/06.txt                           ground truth 00-10: 12 numbers per line, row-major 3x4 T_w_cam0
```

Intrinsics come from the projection matrix of the chosen camera: `fx = P[0,0]`, `fy = P[1,1]`,
`cx = P[0,2]`, `cy = P[1,2]` (P0 for image_0, P2 for image_2, ...).

Ground truth. `poses/XX.txt` holds the poses of the left gray camera cam0 (rectified frame). The rectified
cameras share one orientation and camera i sits at `X_i = X_0 + t_i` with `t_i` from `P_i = K [I | t_i]`
(image_2: t ≈ (0.06, 0, 0) m, image_1: (-0.54, 0, 0)). By default (`ground_truth_frame="camera"`) we
return the poses of the camera whose images are read, `T_w_ci = T_w_c0 @ [I | -t_i]`, so the pair motions
match the images exactly; `ground_truth_frame="cam0"` keeps the file's cam0 poses (KITTI's benchmark and
TartanVO use them with image_2 as they are; the difference is a 6 cm lever arm). For image_0 both agree.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cuvo.data.cameras import kitti_projection_camera, read_kitti_calib
from cuvo.data.images import DecodedCache, list_images
from cuvo.data.sequence import FrameSequence, ImageFiles, filter_readable
from cuvo.errors import DataFormatError, UserError
from cuvo.trajectory.io import read_kitti

NAME = "kitti"
DESCRIPTION = "KITTI odometry (sequences/XX/image_0|2, calib.txt, times.txt, poses/XX.txt)"
LAYOUT = """ROOT/
    sequences/XX/image_0/000000.png ...   (or image_2 for colour; image_1 / image_3 right cameras)
    sequences/XX/calib.txt                lines 'P0: 12 numbers' ... 'P3: ...'
    sequences/XX/times.txt                one timestamp per frame
    poses/XX.txt                          ground truth (00-10), 12 numbers per line, one line per frame"""

CAMERAS = ("image_0", "image_1", "image_2", "image_3")


def _sequences_dir(root: Path) -> Path:
    if (root / "sequences").is_dir():
        return root / "sequences"
    if (root / "dataset" / "sequences").is_dir():
        return root / "dataset" / "sequences"
    raise UserError(f"{root}: no 'sequences' folder; expected KITTI odometry layout:\n{LAYOUT}")


def _poses_dir(root: Path) -> Path:
    return (_sequences_dir(root)).parent / "poses"


def list_sequences(root: str | os.PathLike) -> list[str]:
    """Names of the folders under `sequences/` (e.g. '00' ... '21')."""
    return sorted(p.name for p in _sequences_dir(Path(root)).iterdir() if p.is_dir())


def open_sequence(root: str | os.PathLike, sequence: str, camera: str = "image_0",
                  ground_truth_frame: str = "camera", skip_bad: bool = False,
                  cache: DecodedCache | None = None) -> FrameSequence:
    """One KITTI odometry sequence (`sequence` like '06' or 6) from `camera` (image_0 .. image_3)."""
    root = Path(root)
    if camera not in CAMERAS:
        raise UserError(f"KITTI camera must be one of {', '.join(CAMERAS)}, got '{camera}'")
    if ground_truth_frame not in ("camera", "cam0"):
        raise UserError(f"ground_truth_frame must be 'camera' or 'cam0', got '{ground_truth_frame}'")
    name = f"{int(sequence):02d}" if str(sequence).isdigit() else str(sequence)
    seq_dir = _sequences_dir(root) / name
    if not seq_dir.is_dir():
        raise UserError(f"{seq_dir}: sequence folder not found (have: {', '.join(list_sequences(root)) or 'none'})")
    image_dir = seq_dir / camera
    if not image_dir.is_dir():
        other = [c for c in CAMERAS if (seq_dir / c).is_dir()]
        raise UserError(f"{image_dir}: image folder not found (this sequence has: {', '.join(other) or 'none'})")
    paths = list_images(image_dir)
    if not paths:
        raise UserError(f"{image_dir}: no images")
    calib_path = seq_dir / "calib.txt"
    calib = read_kitti_calib(calib_path)
    key = f"P{camera[-1]}"
    if key not in calib:
        raise DataFormatError(calib_path, f"no {key} row for {camera} (rows: {', '.join(calib)})")
    cam, t_i = kitti_projection_camera(calib[key], calib_path)
    times_path = seq_dir / "times.txt"
    if not times_path.is_file():
        raise UserError(f"{times_path}: timestamps file not found")
    try:
        times = np.loadtxt(times_path, dtype=np.float64, ndmin=1, comments="#")
    except ValueError as exc:
        raise DataFormatError(times_path, f"expected one number per line ({exc})") from None
    if times.ndim != 1 or times.shape[0] != len(paths):
        raise DataFormatError(times_path, f"has {times.reshape(-1).shape[0]} timestamps but {image_dir} has {len(paths)} frames")
    poses = None
    pose_path = _poses_dir(root) / f"{name}.txt"
    if pose_path.is_file():
        traj = read_kitti(pose_path)
        if len(traj) != len(paths):
            raise DataFormatError(pose_path, f"has {len(traj)} poses but {image_dir} has {len(paths)} frames")
        poses = np.array(traj.T_w_c)
        if ground_truth_frame == "camera" and np.any(t_i != 0):
            T_c0_ci = np.eye(4)
            T_c0_ci[:3, 3] = -t_i
            poses = poses @ T_c0_ci
    keep, skipped = filter_readable(paths, skip_bad)
    return FrameSequence(
        NAME, name, times[keep], ImageFiles(paths, cache).subset(keep), cam,
        None if poses is None else poses[keep],
        ground_truth_path=pose_path if poses is not None else None, skipped=skipped,
        meta={"camera": camera, "ground_truth_frame": ground_truth_frame if poses is not None else None,
              "t_cam0_to_camera": t_i.tolist()},
    )
