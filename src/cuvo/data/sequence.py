"""The inference sequence: timestamps, frames, intrinsics and (optionally) ground truth, in our conventions.

Every dataset adapter opens a recording as a `FrameSequence`:

- `timestamps` (N,) float64 seconds, strictly increasing;
- frames read lazily through a `FrameSource` (image files or a video), returned as (H,W,3) uint8 RGB,
  already undistorted when the dataset's images are distorted;
- `camera`: the pinhole camera of the returned images (`intrinsics` = `fx, fy, cx, cy`);
- `poses` (N,4,4) float64 `T_w_c` camera-to-world in the OpenCV camera frame for the frames that have ground
  truth (`pose_valid` (N,) bool; rows of frames without ground truth are NaN), or None without ground truth;
- `skipped`: frames left out of the sequence on request (opt-in `skip_bad`), each with the reason.

`SequencePairs` turns sequences into a torch Dataset of `PairSample`s (images, intrinsics, `T_c0_c1`).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Protocol, Sequence

import numpy as np
import torch

from cuvo.data.cameras import Camera, Undistorter
from cuvo.data.images import DecodedCache, decode_image, image_to_tensor, read_image
from cuvo.data.sample import PairSample
from cuvo.errors import DataFormatError, UserError


class FrameSource(Protocol):
    """Random access to the frames of a recording."""

    def __len__(self) -> int: ...

    def read(self, index: int) -> np.ndarray:
        """(H,W,3) uint8 RGB of frame `index` (as stored; undistortion is the sequence's job)."""

    def describe(self, index: int) -> str:
        """Where frame `index` comes from (a path, `video.mp4#12`), for messages."""


class ImageFiles:
    """Frames stored as one image file each."""

    def __init__(self, paths: Sequence[str | os.PathLike], cache: DecodedCache | None = None):
        self.paths = [Path(p) for p in paths]
        self.cache = cache

    def __len__(self) -> int:
        return len(self.paths)

    def read(self, index: int) -> np.ndarray:
        return read_image(self.paths[index], self.cache)

    def describe(self, index: int) -> str:
        return str(self.paths[index])

    def subset(self, keep: np.ndarray) -> "ImageFiles":
        return ImageFiles([p for p, k in zip(self.paths, keep) if k], self.cache)


class FrameSizeError(DataFormatError):
    """A frame whose size is not the size of the sequence's camera (the intrinsics would not hold for it)."""


def frame_size(image) -> tuple[int, int]:
    """(H, W) of a frame: an (H,W) / (H,W,3) array, or a (3,H,W) / (1,H,W) tensor (in-memory frames)."""
    shape = tuple(image.shape)
    if hasattr(image, "detach") and len(shape) == 3 and shape[0] in (1, 3):
        return shape[1], shape[2]
    return shape[0], shape[1]


@dataclass
class FrameSequence:
    """One recording ready for inference; see the module docstring for the conventions."""

    dataset: str
    name: str
    timestamps: np.ndarray
    source: FrameSource
    camera: Camera
    poses: np.ndarray | None = None
    pose_valid: np.ndarray | None = None
    undistorter: Undistorter | None = None
    ground_truth_path: Path | None = None
    skipped: list[tuple[str, str]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        self.timestamps = np.asarray(self.timestamps, dtype=np.float64)
        n = len(self.source)
        if self.timestamps.shape != (n,):
            raise UserError(f"{self.dataset}/{self.name}: {self.timestamps.shape[0]} timestamps for {n} frames")
        if n > 1 and not np.all(np.diff(self.timestamps) > 0):
            bad = int(np.argmax(np.diff(self.timestamps) <= 0))
            raise UserError(f"{self.dataset}/{self.name}: timestamps are not strictly increasing "
                            f"(frame {bad + 1}: {self.timestamps[bad + 1]!r} after {self.timestamps[bad]!r})")
        if self.poses is not None:
            self.poses = np.array(self.poses, dtype=np.float64)  # our own writable copy
            if self.poses.shape != (n, 4, 4):
                raise UserError(f"{self.dataset}/{self.name}: poses {self.poses.shape} for {n} frames")
            if self.pose_valid is None:
                self.pose_valid = np.isfinite(self.poses).all(axis=(1, 2))
            self.pose_valid = np.asarray(self.pose_valid, dtype=bool)
            self.poses[~self.pose_valid] = np.nan
        if self.skipped:
            warnings.warn(f"{self.dataset}/{self.name}: skipped {len(self.skipped)} frame(s) on request "
                          f"(first: {self.skipped[0][0]}: {self.skipped[0][1]})", stacklevel=3)

    # --- frames ---------------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.source)

    @property
    def intrinsics(self) -> np.ndarray:
        """(4,) float64 `fx, fy, cx, cy` of the returned images."""
        return self.camera.intrinsics

    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W) of the returned images (decodes frame 0 when the calibration does not say)."""
        if self.camera.size is None:
            h, w = frame_size(self.image(0))
            self.camera = self.camera.with_size(h, w)
        return self.camera.size

    def image(self, index: int) -> np.ndarray:
        """(H,W,3) uint8 RGB of frame `index`, undistorted when the dataset's images are distorted."""
        if not -len(self) <= index < len(self):
            raise IndexError(f"frame {index} out of range for {len(self)} frames")
        image = self.source.read(index)
        size = frame_size(image)
        if self.camera.size is None:
            self.camera = self.camera.with_size(*size)
        elif size != self.camera.size:  # one camera per sequence: a frame of another size is another camera
            (h, w), (h0, w0) = size, self.camera.size
            raise FrameSizeError(self.source.describe(index), f"is {w}x{h} but the camera is {w0}x{h0} (width x "
                                                              f"height; every frame of a sequence has its camera's size)")
        if self.undistorter is not None:
            try:
                image = self.undistorter(image)
            except UserError as exc:
                raise DataFormatError(self.source.describe(index), str(exc)) from None
        return image

    def tensor(self, index: int) -> torch.Tensor:
        """(3,H,W) float32 RGB in [0,255] of frame `index`."""
        return image_to_tensor(self.image(index))

    def frames(self) -> Iterator[tuple[float, np.ndarray]]:
        """(timestamp, image) for every frame in order."""
        for i in range(len(self)):
            yield float(self.timestamps[i]), self.image(i)

    # --- ground truth ---------------------------------------------------------------------------------

    @property
    def has_ground_truth(self) -> bool:
        return self.poses is not None and bool(self.pose_valid.any())

    @property
    def ground_truth(self):
        """The ground truth at the frames that have it, as a `cuvo.trajectory.Trajectory` (None without)."""
        if self.poses is None:
            return None
        from cuvo.trajectory import Trajectory

        return Trajectory(self.timestamps[self.pose_valid], self.poses[self.pose_valid])

    def motion(self, i: int, j: int) -> np.ndarray:
        """(4,4) float64 `T_ci_cj = inv(T_w_ci) @ T_w_cj`; raises when either frame lacks ground truth."""
        if self.poses is None:
            raise UserError(f"{self.dataset}/{self.name} has no ground truth")
        for k in (i, j):
            if not self.pose_valid[k]:
                raise UserError(f"{self.dataset}/{self.name}: frame {k} ({self.source.describe(k)}) has no ground truth")
        return relative_pose(self.poses[i], self.poses[j])

    def pair_indices(self, gaps: Sequence[int] = (1,), require_ground_truth: bool = True) -> list[tuple[int, int]]:
        """All (i, i+gap) for the given gaps, keeping only pairs whose frames both have ground truth when asked."""
        out = []
        for gap in gaps:
            if gap < 1:
                raise UserError(f"frame gap must be >= 1, got {gap}")
            for i in range(len(self) - gap):
                if require_ground_truth and (self.poses is None or not (self.pose_valid[i] and self.pose_valid[i + gap])):
                    continue
                out.append((i, i + gap))
        return out

    def pair(self, i: int, j: int, require_ground_truth: bool = True) -> PairSample:
        """The `PairSample` of frames i and j (images, intrinsics, motion; identity motion without ground truth
        when `require_ground_truth` is False, flagged by `meta['has_motion'] = False`)."""
        has_motion = self.poses is not None and bool(self.pose_valid[i] and self.pose_valid[j])
        if require_ground_truth or has_motion:
            T = self.motion(i, j)
        else:
            T = np.eye(4)
        return PairSample(
            image0=self.tensor(i),
            image1=self.tensor(j),
            intrinsics=torch.from_numpy(self.intrinsics.copy()),
            T_c0_c1=torch.from_numpy(T.copy()),
            meta={"dataset": self.dataset, "sequence": self.name, "indices": (i, j),
                  "timestamps": (float(self.timestamps[i]), float(self.timestamps[j])), "has_motion": has_motion},
        )

    def summary(self) -> dict[str, Any]:
        """Counts for `cuvo data check` and logs."""
        return {
            "dataset": self.dataset,
            "sequence": self.name,
            "frames": len(self),
            "ground_truth": 0 if self.poses is None else int(self.pose_valid.sum()),
            "intrinsics": [round(float(v), 6) for v in self.intrinsics],
            "undistorted": self.undistorter is not None,
            "skipped": len(self.skipped),
            "duration_s": float(self.timestamps[-1] - self.timestamps[0]) if len(self) else 0.0,
        }


def relative_pose(T_w_ci: np.ndarray, T_w_cj: np.ndarray) -> np.ndarray:
    """`inv(T_w_ci) @ T_w_cj` for (4,4) float64 rigid transforms (exact rigid inverse)."""
    R, t = T_w_ci[:3, :3], T_w_ci[:3, 3]
    inv = np.eye(4)
    inv[:3, :3] = R.T
    inv[:3, 3] = -R.T @ t
    return inv @ T_w_cj


def filter_readable(paths: Sequence[Path], skip_bad: bool) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """Which of `paths` decode. With `skip_bad` False this only checks that the files exist (decoding errors
    surface when a frame is read); with `skip_bad` True every file is decoded once and the failures are
    returned as (path, reason) so the caller can report how many it left out."""
    keep = np.ones(len(paths), dtype=bool)
    skipped: list[tuple[str, str]] = []
    for k, path in enumerate(paths):
        if not skip_bad:
            if not path.is_file():
                raise UserError(f"{path}: image file not found")
            continue
        try:
            decode_image(path)
        except (UserError, DataFormatError) as exc:
            keep[k] = False
            skipped.append((str(path), str(exc).split(": ", 1)[-1]))
    return keep, skipped


class SequencePairs(torch.utils.data.Dataset):
    """Pairs (i, i+gap) of one or more sequences as `PairSample`s, optionally transformed (e.g. preprocessing).

    Only pairs whose frames both have ground truth are included unless `require_ground_truth` is False.
    """

    def __init__(self, sequences: FrameSequence | Sequence[FrameSequence], gaps: Sequence[int] = (1,),
                 transform: Callable[[PairSample], PairSample] | None = None, require_ground_truth: bool = True):
        self.sequences = [sequences] if isinstance(sequences, FrameSequence) else list(sequences)
        self.transform = transform
        self.require_ground_truth = require_ground_truth
        self.index = [(s, i, j) for s, seq in enumerate(self.sequences)
                      for i, j in seq.pair_indices(gaps, require_ground_truth)]

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k: int) -> PairSample:
        s, i, j = self.index[k]
        sample = self.sequences[s].pair(i, j, self.require_ground_truth)
        return self.transform(sample) if self.transform is not None else sample


def poses_at_times(trajectory, times: np.ndarray, mode: str = "interpolate", max_gap: float = 0.05,
                   max_diff: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth poses at frame times -> ((N,4,4) float64 with NaN rows where unknown, (N,) bool valid).

    `interpolate`: between the two ground-truth poses around each time (linear position, slerp rotation),
    only when they are at most `max_gap` s apart; a time equal to a ground-truth time (within 1 µs) takes
    that pose. `nearest`: the nearest ground-truth pose within `max_diff` s (TUM's `associate.py` rule).
    Frames outside the ground truth's time range or in a gap stay invalid — never extrapolated.
    """
    from scipy.spatial.transform import Rotation

    from cuvo.trajectory.associate import nearest_matches

    times = np.asarray(times, dtype=np.float64)
    t_gt = np.asarray(trajectory.timestamps, dtype=np.float64)
    T_gt = np.asarray(trajectory.T_w_c, dtype=np.float64)
    out = np.full((len(times), 4, 4), np.nan)
    valid = np.zeros(len(times), dtype=bool)
    if mode == "nearest":
        i_frame, i_gt = nearest_matches(times, t_gt, max_diff)
        out[i_frame] = T_gt[i_gt]
        valid[i_frame] = True
        return out, valid
    if mode != "interpolate":
        raise UserError(f"pose association mode must be 'interpolate' or 'nearest', got '{mode}'")
    exact_f, exact_g = nearest_matches(times, t_gt, 1e-6)
    out[exact_f] = T_gt[exact_g]
    valid[exact_f] = True
    b = np.searchsorted(t_gt, times, side="right")
    a = b - 1
    inside = (a >= 0) & (b < len(t_gt)) & ~valid
    inside[inside] &= (t_gt[b[inside]] - t_gt[a[inside]]) <= max_gap
    k = np.flatnonzero(inside)
    if k.size:
        ia, ib = a[k], b[k]
        alpha = (times[k] - t_gt[ia]) / (t_gt[ib] - t_gt[ia])
        Ra = Rotation.from_matrix(T_gt[ia, :3, :3])
        Rb = Rotation.from_matrix(T_gt[ib, :3, :3])
        rel = (Ra.inv() * Rb).as_rotvec()
        R = (Ra * Rotation.from_rotvec(rel * alpha[:, None])).as_matrix()
        p = T_gt[ia, :3, 3] * (1 - alpha[:, None]) + T_gt[ib, :3, 3] * alpha[:, None]
        out[k] = np.eye(4)
        out[k, :3, :3] = R
        out[k, :3, 3] = p
        valid[k] = True
    return out, valid
