"""A video file plus intrinsics as a sequence (OpenCV/FFmpeg decoding).

Opening a video scans it once (frames are grabbed, not converted) to count the frames exactly and read
each frame's presentation time (`CAP_PROP_POS_MSEC`), so timestamps are the container's; when the container
gives none (or they do not increase) they are `index / fps`. Frames are then decoded on demand: reading in
order is sequential decoding, going back reopens the file. The capture is opened lazily in each process,
so a `VideoFrames` can be sent to DataLoader workers. A video that decodes fewer frames than its container
promises gives those frames, a warning and `meta["incomplete"]` (so a run over it is not called complete).
Intrinsics as for image folders (`folder.resolve_camera`); distorted cameras are undistorted.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import cv2
import numpy as np

from cuvo.data.cameras import Camera
from cuvo.data.folder import resolve_camera
from cuvo.data.images import to_rgb
from cuvo.data.sequence import FrameSequence
from cuvo.errors import DataFormatError, UserError

NAME = "video"
DESCRIPTION = "a video file (anything FFmpeg reads) plus intrinsics"
LAYOUT = """FILE.mp4|avi|mkv|mov ...   plus intrinsics ('fx,fy,cx,cy' or a file, e.g. FILE.intrinsics.txt / intrinsics.txt beside it)"""
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mkv", ".mov", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")


def _open(path: Path) -> cv2.VideoCapture:
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise DataFormatError(path, "cannot open video (unknown container or codec, or not a video)")
    return cap


class VideoFrames:
    """Random access to the frames of a video file (sequential decoding underneath)."""

    def __init__(self, path: str | os.PathLike, count: int):
        self.path = Path(path)
        self.count = int(count)
        self._cap: cv2.VideoCapture | None = None
        self._next = 0

    def __getstate__(self):
        return {"path": self.path, "count": self.count}

    def __setstate__(self, state):
        self.__init__(state["path"], state["count"])

    def __len__(self) -> int:
        return self.count

    def describe(self, index: int) -> str:
        return f"{self.path}#{index}"

    def read(self, index: int) -> np.ndarray:
        if not 0 <= index < self.count:
            raise IndexError(f"frame {index} out of range for {self.count} frames")
        if self._cap is None or index < self._next:
            if self._cap is not None:
                self._cap.release()
            self._cap = _open(self.path)
            self._next = 0
        while self._next < index:
            if not self._cap.grab():
                raise DataFormatError(self.describe(self._next), "video ended early (corrupt or truncated file)")
            self._next += 1
        ok, frame = self._cap.read()
        self._next += 1
        if not ok or frame is None:
            raise DataFormatError(self.describe(index), "cannot decode video frame (corrupt or truncated file)")
        return to_rgb(frame, self.describe(index))

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


def scan_video(path: str | os.PathLike,
               max_frames: int | None = None) -> tuple[np.ndarray, float, tuple[int, int], int]:
    """(timestamps (N,) s, fps, (H, W), frames the container promises (0 = unknown)) of a video, counting its
    frames by grabbing them all."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: video file not found")
    cap = _open(path)
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        size = (int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)))
        promised = max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0), 0)
        stamps = []
        while max_frames is None or len(stamps) < max_frames:
            if not cap.grab():
                break
            stamps.append(float(cap.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0)
    finally:
        cap.release()
    if not stamps:
        raise DataFormatError(path, "video has no decodable frames")
    t = np.array(stamps, dtype=np.float64)
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        if fps <= 0:
            raise DataFormatError(path, "video has neither frame times nor a frame rate; pass fps")
        t = np.arange(len(t), dtype=np.float64) / fps
    return t - t[0], fps, size, promised


def list_sequences(root: str | os.PathLike) -> list[str]:
    """A video file is one sequence ('.'); a folder lists its video files."""
    root = Path(root)
    if root.is_file():
        return ["."]
    if root.is_dir():
        return sorted(p.name for p in root.iterdir() if p.suffix.lower() in VIDEO_EXTENSIONS)
    raise UserError(f"{root}: video file not found")


def open_sequence(root: str | os.PathLike, sequence: str | None = None, camera: Camera | str | os.PathLike | None = None,
                  fps: float | None = None, undistort: bool = True, max_frames: int | None = None,
                  skip_bad: bool = False, cache=None) -> FrameSequence:
    """The video `root` (or `root/sequence`) as a `FrameSequence`; `fps` overrides the container's times."""
    path = Path(root) if sequence in (None, ".") else Path(root) / sequence
    times, container_fps, (h, w), promised = scan_video(path, max_frames)
    meta = {}
    if len(times) < promised and (max_frames is None or len(times) < max_frames):
        # a truncated file: what decodes is used, but the result must not claim to be the whole video
        meta["incomplete"] = f"{path}: the container promises {promised} frames but only {len(times)} decode"
        warnings.warn(f"{meta['incomplete']} (truncated or corrupt file); using those", stacklevel=2)
    if fps is not None:
        if not fps > 0:
            raise UserError(f"fps must be positive, got {fps}")
        times = np.arange(len(times), dtype=np.float64) / float(fps)
    if camera is None:
        beside = [path.with_suffix(".intrinsics.txt"), path.parent / "intrinsics.txt", path.with_suffix(".yaml")]
        camera = next((str(p) for p in beside if p.is_file()), None)
    cam = resolve_camera(camera, None)
    if cam.size is None:
        cam = cam.with_size(h, w)
    elif cam.size != (h, w):
        raise UserError(f"{path}: video is {w}x{h} but the intrinsics are for {cam.width}x{cam.height}")
    undistorter = cam.undistorter() if undistort else None
    return FrameSequence(NAME, path.stem, times, VideoFrames(path, len(times)),
                         cam.undistorted() if undistorter is not None else cam, undistorter=undistorter,
                         meta={"fps": fps or container_fps, "timestamps": "fps" if fps else "container", **meta})
