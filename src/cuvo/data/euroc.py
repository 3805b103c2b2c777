"""EuRoC MAV (ASL layout): `mav0/cam0/data.csv` frames, `sensor.yaml` calibration, body ground truth.

```
ROOT/MH_01_easy/mav0/
    cam0/data.csv                            '#timestamp [ns],filename' then 'ns,ns.png' per frame
    cam0/data/1403636579763555584.png ...    752x480 gray (repeated to 3 channels)
    cam0/sensor.yaml                         intrinsics [fu, fv, cu, cv], radial-tangential distortion, T_BS
    state_groundtruth_estimate0/data.csv     body (IMU) pose: 'ns, p_x, p_y, p_z, q_w, q_x, q_y, q_z, ...'
```

Timestamps are nanoseconds converted to seconds. The images are undistorted to the pinhole camera with the
same `fu, fv, cu, cv` (what TartanVO's EuRoC results use). The ground truth gives the body pose `T_w_b`;
the camera pose is `T_w_c = T_w_b @ T_BS` with `T_BS` (camera-to-body) from `sensor.yaml`
(`cuvo.trajectory.io.read_euroc_groundtruth`), interpolated at each image timestamp (200 Hz source;
frames outside the ground-truth time range stay without a pose).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cuvo.data.cameras import read_euroc_sensor
from cuvo.data.images import DecodedCache
from cuvo.data.sequence import FrameSequence, ImageFiles, filter_readable, poses_at_times
from cuvo.errors import DataFormatError, UserError
from cuvo.trajectory.io import read_euroc_groundtruth

NAME = "euroc"
DESCRIPTION = "EuRoC MAV, ASL layout (mav0/cam0/data.csv, sensor.yaml, state_groundtruth_estimate0)"
LAYOUT = """ROOT/SEQUENCE/mav0/
    cam0/data.csv                          '#timestamp [ns],filename', then one 'ns,ns.png' line per frame
    cam0/data/<ns>.png
    cam0/sensor.yaml                       camera_model pinhole, intrinsics, distortion, resolution, T_BS
    state_groundtruth_estimate0/data.csv   body ground truth (optional)"""

GROUND_TRUTH = "state_groundtruth_estimate0/data.csv"


def _mav0(folder: Path) -> Path:
    return folder / "mav0" if (folder / "mav0").is_dir() else folder


def list_sequences(root: str | os.PathLike) -> list[str]:
    """Folders under `root` holding `mav0/` (or `root` itself as '.')."""
    root = Path(root)
    if not root.is_dir():
        raise UserError(f"{root}: dataset root not found")
    if (root / "mav0").is_dir():
        return ["."]
    return sorted(p.name for p in root.iterdir() if (p / "mav0").is_dir())


def read_camera_csv(path: str | os.PathLike) -> tuple[np.ndarray, list[Path]]:
    """`cam0/data.csv` -> (timestamps (N,) s, image paths under `data/`)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: camera frame list not found")
    times, files = [], []
    previous = None
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = [p.strip() for p in line.split(",")]
        if len(parts) != 2:
            raise DataFormatError(path, f"expected 'timestamp_ns,filename', found {len(parts)} fields", number)
        try:
            ns = int(parts[0])
        except ValueError:
            raise DataFormatError(path, f"timestamp is not an integer number of nanoseconds: {parts[0]!r}", number) from None
        if previous is not None and ns <= previous:
            raise DataFormatError(path, f"timestamps must increase: {ns} after {previous}", number)
        previous = ns
        sec, rem = divmod(ns, 1_000_000_000)
        times.append(sec + rem * 1e-9)
        files.append(path.parent / "data" / parts[1])
    if not files:
        raise DataFormatError(path, "no frames listed")
    return np.array(times, dtype=np.float64), files


def open_sequence(root: str | os.PathLike, sequence: str | None = None, camera: str = "cam0",
                  undistort: bool = True, association: str = "interpolate", skip_bad: bool = False,
                  cache: DecodedCache | None = None) -> FrameSequence:
    """One EuRoC sequence (`MH_01_easy`, or `root` itself) from `camera` (cam0 = left, cam1 = right)."""
    root = Path(root)
    folder = root if sequence in (None, ".") else root / sequence
    if not folder.is_dir():
        raise UserError(f"{folder}: sequence folder not found")
    mav0 = _mav0(folder)
    cam_dir = mav0 / camera
    if not cam_dir.is_dir():
        raise UserError(f"{cam_dir}: camera folder not found (expected mav0/{camera}/data.csv, data/, sensor.yaml)")
    sensor_path = cam_dir / "sensor.yaml"
    cam, T_BS = read_euroc_sensor(sensor_path)
    times, paths = read_camera_csv(cam_dir / "data.csv")
    keep, skipped = filter_readable(paths, skip_bad)
    times, paths = times[keep], [p for p, k in zip(paths, keep) if k]
    undistorter = cam.undistorter() if undistort else None
    poses = valid = None
    gt_path = mav0 / GROUND_TRUTH
    if gt_path.is_file():
        poses, valid = poses_at_times(read_euroc_groundtruth(gt_path, T_B_S=T_BS), times, mode=association,
                                      max_gap=0.05)
    return FrameSequence(NAME, folder.resolve().name, times, ImageFiles(paths, cache),
                         cam.undistorted() if undistorter is not None else cam, poses, valid,
                         undistorter=undistorter, ground_truth_path=gt_path if poses is not None else None,
                         skipped=skipped, meta={"camera": camera, "T_BS": T_BS.tolist(),
                                                "association": association if poses is not None else None})
