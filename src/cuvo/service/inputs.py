"""The input of a run: its frames (`cuvo.data.sources.open_source`), its ground truth, its output folder name."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cuvo.errors import UserError
from cuvo.service.options import RunOptions

CAMERA_FOLDERS = frozenset({"image_0", "image_1", "image_2", "image_3", "image_left", "image_right", "rgb", "images",
                            "image", "color", "colour", "left", "right", "cam0", "cam1", "data", "mav0", "frames"})
"""Folder names that name a camera or a frame list, not a sequence (KITTI's image_0, EuRoC's mav0/cam0/data)."""


def camera_of(options: RunOptions):
    """The `Camera` that `intrinsics` / `camera_file` give, or None (the input brings its own)."""
    from cuvo.data.cameras import parse_intrinsics, read_intrinsics_file
    from cuvo.data.sources import camera_from

    if options.camera_file is not None:
        return read_intrinsics_file(options.camera_file)
    if isinstance(options.intrinsics, str):  # numbers, or a file (`cuvo.VO.run(intrinsics="calib.yaml")`)
        if Path(options.intrinsics).is_file():
            return read_intrinsics_file(options.intrinsics)
        return parse_intrinsics(options.intrinsics)
    return camera_from(options.intrinsics)


def open_input(options: RunOptions):
    """The `FrameSequence` of `options.input`."""
    from cuvo.data.sources import open_source

    return open_source(options.input, intrinsics=camera_of(options), fps=options.fps, topic=options.topic,
                       timestamps=options.timestamps, ground_truth=options.ground_truth,
                       ground_truth_format=options.ground_truth_format, max_frames=options.max_frames,
                       skip_bad=options.skip_bad, root=options.root)


def frame_count(sequence, options: RunOptions) -> int:
    """How many frames the run reads; refuses fewer than 2."""
    n_frames = len(sequence) if options.max_frames is None else min(len(sequence), options.max_frames)
    if n_frames < 2:
        raise UserError(f"{describe_input(options.input)}: {n_frames} frame(s); VO needs at least 2")
    return n_frames


def describe_input(source) -> str:
    """The input as run.json and messages name it: a path or spec as given, else what kind of frames."""
    import os

    if isinstance(source, (str, os.PathLike)):
        return str(source)
    return f"{type(source).__name__} of frames"


def ground_truth_of(sequence, options: RunOptions):
    """The ground truth as a `Trajectory`: the `ground_truth` file of an input without its own poses, or the
    input's own; None without."""
    if options.ground_truth is not None and sequence.poses is None:
        from cuvo.trajectory.protocols import load_trajectory

        return load_trajectory(options.ground_truth, options.ground_truth_format)[0]
    return sequence.ground_truth if sequence.has_ground_truth else None


def frame_aligned_ground_truth(sequence, gt, n_frames: int) -> np.ndarray:
    """(N,4,4) ground-truth poses of the first `n_frames` frames (what `scale="gt"` needs)."""
    if sequence.poses is not None:
        poses = sequence.poses[:n_frames]
        if not np.isfinite(poses).all():
            raise UserError("scale gt: some frames have no ground-truth pose")
        return poses
    if gt is None or len(gt) < n_frames:
        have = 0 if gt is None else len(gt)
        raise UserError(f"scale gt needs one ground-truth pose per frame ({n_frames} frames, {have} poses); "
                        "give the ground truth (--gt)")
    return np.asarray(gt.T_w_c)[:n_frames]


def sequence_folder_name(sequence, spec) -> str:
    """The output folder name of a sequence: its name, or, when that is a camera folder such as KITTI's
    `image_0`, the first folder above the input that is not one (`sequences/06/image_0` -> `06`)."""
    name = str(sequence.name)
    path = Path(str(spec))
    if name.lower() in CAMERA_FOLDERS and path.exists():
        for parent in (path.resolve(), *path.resolve().parents):
            if parent.name and parent.name.lower() not in CAMERA_FOLDERS:
                name = parent.name
                break
    return _safe_name(name)


def _safe_name(name: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(name))
    return keep or "sequence"
