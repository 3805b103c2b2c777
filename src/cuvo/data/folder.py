"""An image folder plus intrinsics as a sequence (for `cuvo run` on your own frames).

Frames: the image files directly in the folder, in natural order (`2.png` before `10.png`).
Intrinsics: a `Camera`, a string `"fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]"`, or an intrinsics file (see
`cameras.read_intrinsics_file`); without one, a file named like `INTRINSICS_FILES` inside the folder is used.
Distorted cameras are undistorted to the same `fx, fy, cx, cy`.
Timestamps, first that applies: a timestamps file (one number per line, or `timestamp filename` lines), the
frame rate (`fps`: t = index / fps), file names that are all numbers (TUM-style `1341847980.722988.png`),
else the frame index.
Ground truth (optional): a trajectory file (`cuvo.trajectory.io` formats); files without time (KITTI,
TartanAir) must have one pose per frame, timed ones are matched to the frame timestamps.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cuvo.data.cameras import Camera, parse_intrinsics, read_intrinsics_file
from cuvo.data.images import DecodedCache, decode_image, list_images
from cuvo.data.sequence import FrameSequence, ImageFiles, filter_readable, poses_at_times
from cuvo.errors import DataFormatError, UserError

NAME = "folder"
DESCRIPTION = "a folder of image files plus intrinsics"
LAYOUT = """DIR/
    <frame>.png|jpg ...   frames in natural (numeric) order
    intrinsics.txt        'fx fy cx cy [k1 k2 p1 p2 [k3]]' (or camera.yaml / calibration.txt; or pass --intrinsics)
    times.txt             optional: one timestamp per frame"""

INTRINSICS_FILES = ("intrinsics.txt", "intrinsics.yaml", "intrinsics.json", "camera.yaml", "camera.txt",
                    "calibration.txt", "calib.yaml")
TIMESTAMP_FILES = ("times.txt", "timestamps.txt")


def resolve_camera(camera: Camera | str | os.PathLike | None, folder: Path | None = None) -> Camera:
    """A `Camera` from a Camera, an `fx,fy,cx,cy` string, an intrinsics file, or a file found in `folder`."""
    if isinstance(camera, Camera):
        return camera
    if camera is not None:
        text = str(camera)
        if Path(text).is_file():
            return read_intrinsics_file(text)
        try:
            return parse_intrinsics(text)
        except UserError:
            raise UserError(f"intrinsics '{text}': neither an existing file nor numbers 'fx,fy,cx,cy'") from None
    if folder is not None:
        for name in INTRINSICS_FILES:
            if (folder / name).is_file():
                return read_intrinsics_file(folder / name)
    where = f" (none of {', '.join(INTRINSICS_FILES)} in {folder})" if folder is not None else ""
    raise UserError(f"intrinsics needed: pass 'fx,fy,cx,cy' or an intrinsics file{where}")


def read_timestamps(path: str | os.PathLike, count: int) -> np.ndarray:
    """A timestamps file: `count` lines of `t` or `t filename` ('#' comments)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: timestamps file not found")
    values = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            values.append(float(line.split()[0]))
        except ValueError:
            raise DataFormatError(path, f"timestamp is not a number: {line.split()[0]!r}", number) from None
    if len(values) != count:
        raise DataFormatError(path, f"has {len(values)} timestamps for {count} frames")
    return np.array(values, dtype=np.float64)


def _numeric_stems(paths: list[Path]) -> np.ndarray | None:
    try:
        t = np.array([float(p.stem) for p in paths], dtype=np.float64)
    except ValueError:
        return None
    return t if len(t) < 2 or np.all(np.diff(t) > 0) else None


def list_sequences(root: str | os.PathLike) -> list[str]:
    """An image folder is one sequence ('.') when it holds images."""
    return ["."] if list_images(root) else []


def open_sequence(root: str | os.PathLike, sequence: str | None = None, camera: Camera | str | os.PathLike | None = None,
                  fps: float | None = None, timestamps: str | os.PathLike | None = None,
                  ground_truth: str | os.PathLike | None = None, ground_truth_format: str | None = None,
                  undistort: bool = True, skip_bad: bool = False, cache: DecodedCache | None = None) -> FrameSequence:
    """The folder `root` (or `root/sequence`) as a `FrameSequence` (see the module docstring)."""
    folder = Path(root) if sequence in (None, ".") else Path(root) / sequence
    paths = list_images(folder)
    if not paths:
        raise UserError(f"{folder}: no image files (.png, .jpg, ...)")
    cam = resolve_camera(camera, folder)
    if timestamps is None:
        for name in TIMESTAMP_FILES:
            if (folder / name).is_file():
                timestamps = folder / name
                break
    if timestamps is not None:
        times, how = read_timestamps(timestamps, len(paths)), f"file {timestamps}"
    elif fps is not None:
        if not fps > 0:
            raise UserError(f"fps must be positive, got {fps}")
        times, how = np.arange(len(paths), dtype=np.float64) / float(fps), f"index / {fps} fps"
    else:
        numeric = _numeric_stems(paths)
        times, how = (numeric, "file names") if numeric is not None else (np.arange(len(paths), dtype=np.float64), "frame index")
    keep, skipped = filter_readable(paths, skip_bad)
    times, paths = times[keep], [p for p, k in zip(paths, keep) if k]
    if cam.size is None:
        cam = cam.with_size(*decode_image(paths[0]).shape[:2])
    undistorter = cam.undistorter() if undistort else None
    poses = valid = None
    if ground_truth is not None:
        poses, valid = _ground_truth(Path(ground_truth), ground_truth_format, times, len(paths) + len(skipped), keep)
    return FrameSequence(NAME, folder.resolve().name, times, ImageFiles(paths, cache),
                         cam.undistorted() if undistorter is not None else cam, poses, valid, undistorter=undistorter,
                         ground_truth_path=Path(ground_truth) if ground_truth is not None else None, skipped=skipped,
                         meta={"timestamps": how})


def _ground_truth(path: Path, fmt: str | None, times: np.ndarray, total: int, keep: np.ndarray):
    from cuvo.trajectory.io import guess_format, read_trajectory, timestamps_are_frame_indices

    fmt = fmt or guess_format(path)
    if fmt is None:
        raise UserError(f"{path}: cannot tell the trajectory format from its content; give it with --gt-format")
    traj = read_trajectory(path, fmt)
    if timestamps_are_frame_indices(path, fmt):
        if len(traj) != total:
            raise DataFormatError(path, f"has {len(traj)} poses (one per frame expected) but the folder has {total} frames")
        return np.array(traj.T_w_c)[keep], None
    return poses_at_times(traj, times)
