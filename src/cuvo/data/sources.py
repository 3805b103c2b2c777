"""Any frame input as a `FrameSequence`: an image folder, a video, a ROS bag, a list of image paths, arrays.

    open_source("frames/", intrinsics=(fx, fy, cx, cy))          # folder (intrinsics may come from a file in it)
    open_source("drive.mp4", intrinsics="calib.yaml")            # video (container timestamps)
    open_source("log.bag", topic="/cam/image_raw")               # ROS 1 / ROS 2 bag (header stamps, CameraInfo)
    open_source(["a.png", "b.png"], intrinsics=K, fps=10)        # image paths, in the given order
    open_source(frames, intrinsics=K)                            # (N,H,W[,3]) array, (N,3,H,W) tensor, or a list of images
    open_source("kitti:06", root="data/kitti")                   # DATASET:SEQUENCE (root: argument, config or CUVO_DATA_ROOT)

Timestamps: the input's own (folder / video / bag rules), else `fps` (t = index / fps), else the frame index.
Intrinsics: a `Camera`, `(fx, fy, cx, cy)`, `"fx,fy,cx,cy[,k1,...]"` or an intrinsics file.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cuvo.data.cameras import Camera, make_camera
from cuvo.data.sequence import FrameSequence, ImageFiles
from cuvo.errors import UserError

ARRAYS = "arrays"
PATHS = "paths"


class ArrayFrames:
    """In-memory frames as a `FrameSource` ((H,W), (H,W,3) arrays or (3,H,W) tensors; read as given)."""

    def __init__(self, frames: Sequence):
        self.frames = frames

    def __len__(self) -> int:
        return len(self.frames)

    def read(self, index: int):
        return self.frames[index]

    def describe(self, index: int) -> str:
        return f"frame {index}"


def camera_from(intrinsics) -> Camera | None:
    """A `Camera` from a Camera, 4 numbers, `fx,fy,cx,cy` text or an intrinsics file; None for None."""
    from cuvo.data.folder import resolve_camera

    if intrinsics is None or isinstance(intrinsics, Camera):
        return intrinsics
    if isinstance(intrinsics, (str, os.PathLike)):
        return resolve_camera(intrinsics, None)
    values = np.asarray(intrinsics, dtype=np.float64).reshape(-1)
    if values.size < 4 or not np.isfinite(values).all():
        raise UserError(f"intrinsics must be fx, fy, cx, cy (optionally + distortion); got {values.tolist()}")
    return make_camera(*values[:4], distortion=tuple(values[4:]), path="intrinsics")


def _times(count: int, fps: float | None) -> tuple[np.ndarray, str]:
    if fps is None:
        return np.arange(count, dtype=np.float64), "frame index"
    if not fps > 0:
        raise UserError(f"fps must be positive, got {fps}")
    return np.arange(count, dtype=np.float64) / float(fps), f"index / {fps} fps"


def _in_memory_frames(source) -> Sequence | None:
    """A list-like of frames for arrays / tensors / lists of arrays; None when `source` is none of them."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a core dependency
        torch = None
    if torch is not None and isinstance(source, torch.Tensor):
        if source.ndim not in (3, 4):
            raise UserError(f"a frame tensor batch must be (N,3,H,W) or (N,H,W); got shape {tuple(source.shape)}")
        return [source[i] for i in range(source.shape[0])]
    if isinstance(source, np.ndarray):
        if source.ndim not in (3, 4):
            raise UserError(f"a frame array must be (N,H,W) or (N,H,W,3); got shape {source.shape}")
        return [source[i] for i in range(source.shape[0])]
    if isinstance(source, (list, tuple)) and source and not isinstance(source[0], (str, os.PathLike)):
        return list(source)
    return None


def open_source(source, intrinsics=None, fps: float | None = None, topic: str | None = None,
                timestamps=None, ground_truth=None, ground_truth_format: str | None = None,
                max_frames: int | None = None, skip_bad: bool = False, root=None) -> FrameSequence:
    """`source` (see the module docstring) as a `FrameSequence`.

    Args:
        intrinsics: of the input frames; optional for inputs that carry them (a folder's intrinsics file,
            a bag's CameraInfo, a video's `<name>.intrinsics.txt`); refused for a dataset sequence.
        fps: frame rate for inputs without timestamps (and overriding a video's).
        topic: the image topic of a ROS bag (optional when it has one image topic).
        timestamps: (N,) seconds for paths / arrays, or a timestamps file for a folder.
        ground_truth: a trajectory file (folders) for the sequence's ground truth.
        max_frames: read at most this many frames of a video or a bag.
        skip_bad: leave out frames that do not decode (folders, videos, dataset sequences) instead of stopping.
        root: the dataset root of a `DATASET:SEQUENCE` source.
    """
    if isinstance(source, FrameSequence):
        return source
    if isinstance(source, (str, os.PathLike)):
        return _open_path(source, intrinsics, fps, topic, timestamps, ground_truth, ground_truth_format,
                          max_frames, skip_bad, root)
    camera = camera_from(intrinsics)
    frames = _in_memory_frames(source)
    kind = ARRAYS
    if frames is None:
        if not isinstance(source, (list, tuple)) or not source:
            raise UserError(f"cannot read frames from {type(source).__name__}: pass a folder, a video, a bag, "
                            "a list of image paths or an array of frames")
        frames, kind = ImageFiles([Path(p) for p in source]), PATHS
    else:
        frames = ArrayFrames(frames)
    if camera is None:
        raise UserError("intrinsics needed: pass intrinsics=(fx, fy, cx, cy) (or a Camera / an intrinsics file)")
    if timestamps is not None:
        times, how = np.asarray(timestamps, dtype=np.float64).reshape(-1), "given"
    else:
        times, how = _times(len(frames), fps)
    if camera.size is None:
        first = np.asarray(frames.read(0)) if kind == PATHS else frames.read(0)
        shape = tuple(first.shape)
        h, w = (shape[1], shape[2]) if len(shape) == 3 and shape[0] in (1, 3) and shape[2] not in (1, 3) else shape[:2]
        camera = camera.with_size(h, w)
    undistorter = camera.undistorter()
    if undistorter is not None and kind == ARRAYS:
        raise UserError("distorted intrinsics need image files (undistort arrays yourself, or pass fx, fy, cx, cy)")
    return FrameSequence(kind, kind, times, frames, camera.undistorted() if undistorter is not None else camera,
                         undistorter=undistorter, meta={"timestamps": how})


def _open_path(source, intrinsics, fps, topic, timestamps, ground_truth, ground_truth_format, max_frames,
               skip_bad, root) -> FrameSequence:
    """A folder, a video, a bag or a `DATASET:SEQUENCE` spec as a `FrameSequence`."""
    from cuvo.data import registry, rosbag

    spec = str(source)
    path = Path(source)
    if rosbag.is_bag(path):
        return rosbag.open_sequence(path, camera=camera_from(intrinsics), topic=topic, max_frames=max_frames)
    if topic is not None:
        raise UserError(f"{path}: --topic applies to ROS bags; this is not one (.bag, or a folder with metadata.yaml)")
    if path.is_dir():
        from cuvo.data import folder

        return folder.open_sequence(path, camera=camera_from(intrinsics), fps=fps, timestamps=timestamps,
                                    ground_truth=ground_truth, ground_truth_format=ground_truth_format,
                                    skip_bad=skip_bad)
    if path.is_file():
        from cuvo.data import video

        # FFmpeg prints its own diagnostics ("moov atom not found") on stderr; our error says it in one line
        os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
        if timestamps is not None:
            raise UserError(f"{path}: --timestamps applies to image folders; a video has its own frame times (or use --fps)")
        return video.open_sequence(path, camera=camera_from(intrinsics), fps=fps, max_frames=max_frames,
                                   skip_bad=skip_bad)
    dataset, _, sequence = spec.partition(":")
    if ":" in spec and (dataset.lower() in registry.ADAPTERS or dataset.lower() in registry.ALIASES):
        from cuvo.data.roots import dataset_root

        if intrinsics is not None:
            raise UserError(f"{spec}: intrinsics do not apply to a dataset sequence (it has its own calibration)")
        options = {"skip_bad": True} if skip_bad else {}
        folder_root = dataset_root(registry.get_adapter(dataset).NAME, root)
        return registry.open_sequence(dataset, folder_root, sequence or None, **options)
    raise UserError(f"{spec}: no such folder or file, and not DATASET:SEQUENCE "
                    f"(datasets: {', '.join(registry.dataset_names())})")
