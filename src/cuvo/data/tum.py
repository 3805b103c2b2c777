"""TUM RGB-D: `rgb.txt` frame list, `groundtruth.txt` (TUM trajectory), fr1/fr2/fr3 intrinsics, undistortion.

```
ROOT/rgbd_dataset_freiburg1_xyz/
    rgb.txt            '# comments', then 'timestamp rgb/timestamp.png' per frame
    rgb/1305031102.175304.png ...
    groundtruth.txt    'timestamp tx ty tz qx qy qz qw' (100 Hz motion capture, camera-to-world)
```

The camera follows the sequence name (`freiburg1` -> fr1, ...; `cameras.TUM_CAMERAS`) unless the folder holds a
`camera.yaml` (`cameras.read_intrinsics_file`; cuvo's synthetic TUM layout writes one): fr1 and fr2 images are
distorted and are undistorted here to the pinhole camera with the same `fx, fy, cx, cy`; fr3 images are
already undistorted. The ground truth is the pose of the colour camera's optical centre in the OpenCV
axes (x right, y down, z forward), read by `cuvo.trajectory.io.read_tum`; the pose of each frame is
interpolated between the two motion-capture poses around its timestamp (`association="nearest"` takes the
nearest within 0.02 s like TUM's `associate.py`). Frames outside the ground truth stay without a pose
(counted in `summary()['ground_truth']`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cuvo.data.cameras import TUM_CAMERAS, Camera, read_intrinsics_file, tum_camera_for
from cuvo.data.images import DecodedCache, decode_image
from cuvo.data.sequence import FrameSequence, ImageFiles, filter_readable, poses_at_times
from cuvo.errors import DataFormatError, UserError
from cuvo.trajectory.io import read_tum

NAME = "tum"
CAMERA_FILE = "camera.yaml"
"""A camera file in the sequence folder (cuvo's synthetic TUM layout writes one) overrides the name rule."""
DESCRIPTION = "TUM RGB-D (rgb.txt, rgb/, groundtruth.txt; fr1/fr2/fr3 cameras)"
LAYOUT = """ROOT/rgbd_dataset_freiburgN_NAME/     (N = 1, 2 or 3 selects the camera)
    rgb.txt              'timestamp rgb/<timestamp>.png' per line ('#' comments)
    rgb/<timestamp>.png
    groundtruth.txt      'timestamp tx ty tz qx qy qz qw' per line (optional)"""


def read_frame_list(path: str | os.PathLike) -> tuple[np.ndarray, list[Path]]:
    """A TUM/ETH3D `rgb.txt`: (timestamps (N,) float64, image paths relative to the file's folder)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: frame list not found")
    times, files = [], []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 2:
            raise DataFormatError(path, f"expected 'timestamp filename', found {len(parts)} fields", number)
        try:
            t = float(parts[0])
        except ValueError:
            raise DataFormatError(path, f"timestamp is not a number: {parts[0]!r}", number) from None
        if not np.isfinite(t):
            raise DataFormatError(path, f"timestamp is not finite: {parts[0]!r}", number)
        if times and t <= times[-1]:
            raise DataFormatError(path, f"timestamps must increase: {t!r} after {times[-1]!r}", number)
        times.append(t)
        files.append(path.parent / parts[1])
    if not files:
        raise DataFormatError(path, "no frames listed")
    return np.array(times, dtype=np.float64), files


def _sequence_dirs(root: Path, marker: str) -> list[Path]:
    if not root.is_dir():
        raise UserError(f"{root}: dataset root not found")
    if (root / marker).is_file():
        return [root]
    return sorted(p for p in root.iterdir() if p.is_dir() and (p / marker).is_file())


def list_sequences(root: str | os.PathLike) -> list[str]:
    """Sequence folders under `root` that hold an `rgb.txt` (or `root` itself)."""
    root = Path(root)
    return [p.name if p != root else "." for p in _sequence_dirs(root, "rgb.txt")]


def _resolve(root: Path, sequence: str | None) -> Path:
    folder = root if sequence in (None, ".") else root / sequence
    if not folder.is_dir():
        raise UserError(f"{folder}: sequence folder not found")
    return folder


def open_sequence(root: str | os.PathLike, sequence: str | None = None, camera: Camera | str | None = None,
                  undistort: bool = True, association: str = "interpolate", skip_bad: bool = False,
                  cache: DecodedCache | None = None) -> FrameSequence:
    """One TUM RGB-D sequence. `camera`: a `Camera`, 'fr1'/'fr2'/'fr3', or None to pick it from the name."""
    folder = _resolve(Path(root), sequence)
    name = folder.resolve().name
    if isinstance(camera, str):
        if camera not in TUM_CAMERAS:
            raise UserError(f"TUM camera must be one of {', '.join(TUM_CAMERAS)}, got '{camera}'")
        camera = TUM_CAMERAS[camera]
    if camera is None and (folder / CAMERA_FILE).is_file():
        camera = read_intrinsics_file(folder / CAMERA_FILE)
    if camera is None:
        camera = tum_camera_for(name)
        if camera is None:
            raise UserError(f"{folder}: cannot tell the camera (fr1/fr2/fr3) from the folder name '{name}'; "
                            f"pass camera='fr1' | 'fr2' | 'fr3' or a Camera, or put a {CAMERA_FILE} in the folder")
    times, paths = read_frame_list(folder / "rgb.txt")
    keep, skipped = filter_readable(paths, skip_bad)
    times, paths = times[keep], [p for p, k in zip(paths, keep) if k]
    return build_timed_sequence(NAME, name, folder, times, paths, camera, undistort, association, skipped, cache,
                              read_tum)


def build_timed_sequence(dataset, name, folder, times, paths, camera, undistort, association, skipped, cache, reader,
                       gt_file="groundtruth.txt", max_gap=0.05) -> FrameSequence:
    """A `FrameSequence` for timestamped frames (TUM, ETH3D): the camera's size from the first frame when the
    calibration does not give it, undistortion when asked and needed, and the ground truth `folder/gt_file`
    (read with `reader`) taken at the frame times by `poses_at_times(mode=association)`."""
    if camera.size is None:
        h, w = decode_image(paths[0]).shape[:2]
        camera = camera.with_size(h, w)
    undistorter = camera.undistorter() if undistort else None
    out_camera = camera.undistorted() if undistorter is not None else camera
    poses = valid = None
    gt_path = folder / gt_file
    if gt_path.is_file():
        poses, valid = poses_at_times(reader(gt_path), times, mode=association, max_gap=max_gap)
    return FrameSequence(dataset, name, times, ImageFiles(paths, cache), out_camera, poses, valid,
                         undistorter=undistorter, ground_truth_path=gt_path if poses is not None else None,
                         skipped=skipped, meta={"association": association if poses is not None else None,
                                                "distorted_source": camera.is_distorted})
