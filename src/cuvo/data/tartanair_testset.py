"""TartanAir monocular test sequences ME000–ME007, MH000–MH007 (the CVPR 2020 SLAM challenge release).

```
ROOT/mono/ME000/000000.png 000001.png ...      flat frame files, 640x480
ROOT/mono_gt/ME000.txt                         ground truth, TartanAir format (tx ty tz qx qy qz qw, NED)
```

Also accepted: the frames in `ROOT/ME000/` and the ground truth in `ROOT/mono_gt/ME000.txt`,
`ROOT/ME000.txt`, `ROOT/ME000/pose_left.txt` or `ROOT/ME000/gt.txt` (first found; see `GT_CANDIDATES`).
The ground truth must have one pose per frame (read by `cuvo.trajectory.io.read_tartanair`, NED ->
OpenCV); the camera is TartanAir's (320, 320, 320, 240). Timestamps are frame indices (no time is given).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from cuvo.data.cameras import Camera
from cuvo.data.images import DecodedCache, list_images
from cuvo.data.sequence import FrameSequence, ImageFiles, filter_readable
from cuvo.data.tartanair import TARTANAIR_CAMERA
from cuvo.errors import DataFormatError, UserError
from cuvo.trajectory.io import read_tartanair

NAME = "tartanair_test"
DESCRIPTION = "TartanAir monocular test sequences ME000-ME007, MH000-MH007 (flat frames + ground-truth file)"
LAYOUT = """ROOT/mono/ME000/000000.png ...     (or ROOT/ME000/000000.png ...)
ROOT/mono_gt/ME000.txt               one 'tx ty tz qx qy qz qw' line per frame (NED)
                                     (or ROOT/ME000.txt, ROOT/ME000/pose_left.txt, ROOT/ME000/gt.txt)
sequences: ME000-ME007 (easy), MH000-MH007 (hard)"""

SEQUENCES = tuple(f"M{d}{i:03d}" for d in "EH" for i in range(8))
GT_CANDIDATES = ("mono_gt/{name}.txt", "{name}.txt", "{frames}/pose_left.txt", "{frames}/gt.txt")
_NAME_RE = re.compile(r"^M[EH]\d{3}$")


def _frames_base(root: Path) -> Path:
    return root / "mono" if (root / "mono").is_dir() else root


def list_sequences(root: str | os.PathLike) -> list[str]:
    """Folders named like ME000 / MH003 under `ROOT/mono/` (or `ROOT/`)."""
    root = Path(root)
    if not root.is_dir():
        raise UserError(f"{root}: dataset root not found")
    base = _frames_base(root)
    return sorted(p.name for p in base.iterdir() if p.is_dir() and _NAME_RE.match(p.name))


def ground_truth_file(root: Path, name: str) -> Path | None:
    frames = _frames_base(root) / name
    for pattern in GT_CANDIDATES:
        candidate = root / pattern.format(name=name, frames=frames.relative_to(root))
        if candidate.is_file():
            return candidate
    return None


def open_sequence(root: str | os.PathLike, sequence: str, camera: Camera | None = None, skip_bad: bool = False,
                  cache: DecodedCache | None = None) -> FrameSequence:
    """One test sequence, e.g. `open_sequence(root, "MH004")`."""
    root = Path(root)
    folder = _frames_base(root) / sequence
    if not folder.is_dir():
        raise UserError(f"{folder}: sequence folder not found (have: {', '.join(list_sequences(root)) or 'none'})")
    paths = [p for p in list_images(folder) if p.stem.isdigit()]
    if not paths:
        raise UserError(f"{folder}: no frames named 000000.png")
    numbers = [int(p.stem) for p in paths]
    if numbers != list(range(len(numbers))):
        hole = next(k for k, n in enumerate(numbers) if n != k)
        raise UserError(f"{folder}: frames must be numbered 0..N-1; frame {hole:06d}.png is missing")
    poses = None
    gt_path = ground_truth_file(root, sequence)
    if gt_path is not None:
        traj = read_tartanair(gt_path)
        if len(traj) != len(paths):
            raise DataFormatError(gt_path, f"has {len(traj)} poses but {folder} has {len(paths)} frames")
        poses = np.array(traj.T_w_c)
    keep, skipped = filter_readable(paths, skip_bad)
    return FrameSequence(NAME, sequence, np.flatnonzero(keep).astype(np.float64), ImageFiles(paths, cache).subset(keep),
                         camera or TARTANAIR_CAMERA, None if poses is None else poses[keep],
                         ground_truth_path=gt_path, skipped=skipped,
                         meta={"timestamps": "frame index (TartanAir has no time stamps)"})
