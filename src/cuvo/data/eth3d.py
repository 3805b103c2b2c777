"""ETH3D SLAM benchmark: `rgb.txt`, `calibration.txt` (`fx fy cx cy`), `groundtruth.txt` (TUM layout).

```
ROOT/SEQUENCE/             (e.g. sofa_1, plant_1, ...; training sequences have ground truth)
    rgb.txt                'timestamp rgb/<timestamp>.png' per frame
    rgb/<timestamp>.png    already undistorted
    calibration.txt        one line 'fx fy cx cy'
    groundtruth.txt        'timestamp tx ty tz qx qy qz qw' (camera-to-world, OpenCV axes)
```

The ground-truth poses are taken at the frame timestamps (interpolated between the neighbouring poses when
the timestamps differ; equal timestamps take the pose as it is).
"""

from __future__ import annotations

import os
from pathlib import Path

from cuvo.data.cameras import read_eth3d_calibration
from cuvo.data.images import DecodedCache
from cuvo.data.sequence import FrameSequence, filter_readable
from cuvo.data.tum import _resolve, _sequence_dirs, build_timed_sequence, read_frame_list
from cuvo.trajectory.io import read_eth3d

NAME = "eth3d"
DESCRIPTION = "ETH3D SLAM (rgb.txt, rgb/, calibration.txt, groundtruth.txt)"
LAYOUT = """ROOT/SEQUENCE/
    rgb.txt              'timestamp rgb/<timestamp>.png' per line
    rgb/<timestamp>.png
    calibration.txt      one line 'fx fy cx cy'
    groundtruth.txt      'timestamp tx ty tz qx qy qz qw' per line (training sequences)"""


def list_sequences(root: str | os.PathLike) -> list[str]:
    """Sequence folders under `root` holding `rgb.txt` and `calibration.txt` (or `root` itself as '.')."""
    root = Path(root)
    return [p.name if p != root else "." for p in _sequence_dirs(root, "rgb.txt") if (p / "calibration.txt").exists()
            or p == root]


def open_sequence(root: str | os.PathLike, sequence: str | None = None, association: str = "interpolate",
                  skip_bad: bool = False, cache: DecodedCache | None = None) -> FrameSequence:
    """One ETH3D SLAM sequence (`sofa_1`, or `root` itself)."""
    folder = _resolve(Path(root), sequence)
    camera = read_eth3d_calibration(folder / "calibration.txt")
    times, paths = read_frame_list(folder / "rgb.txt")
    keep, skipped = filter_readable(paths, skip_bad)
    times, paths = times[keep], [p for p, k in zip(paths, keep) if k]
    return build_timed_sequence(NAME, folder.resolve().name, folder, times, paths, camera, False, association, skipped,
                              cache, read_eth3d)
