"""Incremental trajectory and uncertainty files: one line per frame, flushed as soon as it is written.

An interrupted run (Ctrl-C, a crash, a killed job) keeps every pose it computed: each line is written and
flushed before the next frame is processed, so the files on disk are always a valid prefix of the complete
result.

Files written into the output folder by `RunWriter`:

- `trajectory.txt`: TUM (`timestamp tx ty tz qx qy qz qw`, camera-to-world, OpenCV camera axes) or KITTI
  (12 numbers of the 3x4 row-major `T_w_c`); for KITTI the timestamps go to `times.txt` (one per line).
- `uncertainty.txt`: one line per estimated pair, keyed by the timestamp of the pair's second frame:
  `timestamp u_tx u_ty u_tz u_rx u_ry u_rz flow_u` (the pose network's selected translation/rotation
  uncertainties in the network encoding's axes, and the mean flow uncertainty U of Eq. 1; NaN where a model
  does not give one). Lines starting with `#` are comments.
- `run.json`: what produced the files (written at the start with `"complete": false`, rewritten at the end).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from cuvo.errors import UserError
from cuvo.output_folder import check_output_dir  # noqa: F401  (re-exported: the writers' folder check)

FORMATS = ("tum", "kitti")
RUN_FILES = ("trajectory.txt", "times.txt", "uncertainty.txt", "run.json", "run.json.tmp")
"""What `RunWriter` writes into its folder (all of them, whatever the format: `--overwrite` removes them all)."""
UNCERTAINTY_COLUMNS = ("timestamp", "u_tx", "u_ty", "u_tz", "u_rx", "u_ry", "u_rz", "flow_u")


def rotation_to_quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    """(3,3) rotation -> unit quaternion (qx, qy, qz, qw) with qw >= 0 (the TUM order)."""
    import torch

    from cuvo.geometry.quaternion import matrix_to_quaternion_wxyz

    w, x, y, z = matrix_to_quaternion_wxyz(torch.as_tensor(np.asarray(R, dtype=np.float64))).tolist()
    return np.array([x, y, z, w])


def format_tum_line(timestamp: float, T_w_c: np.ndarray) -> str:
    """One TUM line `timestamp tx ty tz qx qy qz qw`."""
    T = np.asarray(T_w_c, dtype=np.float64)
    q = rotation_to_quaternion_xyzw(T[:3, :3])
    values = " ".join(f"{v:.9f}" for v in (*T[:3, 3], *q))
    return f"{timestamp:.6f} {values}"


def format_kitti_line(T_w_c: np.ndarray) -> str:
    """One KITTI line: the 3x4 row-major `[R | t]` of `T_w_c`."""
    T = np.asarray(T_w_c, dtype=np.float64)
    return " ".join(f"{v:.9e}" for v in T[:3, :4].reshape(-1))


def _open_for_writing(path: Path):
    try:
        return open(path, "w", encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{path}: cannot write ({exc.strerror or exc})") from None


class TrajectoryWriter:
    """Writes one pose per call to a TUM or KITTI file (and `times.txt` for KITTI), flushed per frame.

    Args:
        path: trajectory file.
        fmt: "tum" or "kitti".
        times_path: KITTI only: where the timestamps go (default: `times.txt` next to `path`).
        fsync: also `os.fsync` after every frame (survives a power cut, not just a crash; slower).
    """

    def __init__(self, path: str | Path, fmt: str = "tum", times_path: str | Path | None = None, fsync: bool = False):
        if fmt not in FORMATS:
            raise UserError(f"trajectory format must be one of {', '.join(FORMATS)}, got {fmt!r}")
        self.path = Path(path)
        self.fmt = fmt
        self.fsync = fsync
        self.count = 0
        self._handle = _open_for_writing(self.path)
        self._times = None
        if fmt == "kitti":
            self.times_path = Path(times_path) if times_path else self.path.with_name("times.txt")
            self._times = _open_for_writing(self.times_path)
        else:
            self.times_path = None

    def write(self, timestamp: float, T_w_c: np.ndarray) -> None:
        """Append the pose `T_w_c` (4,4) of the frame at `timestamp` (s) and flush."""
        T = np.asarray(T_w_c, dtype=np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError(f"pose must be a finite (4,4) matrix, got shape {T.shape}")
        if self.fmt == "tum":
            self._handle.write(format_tum_line(float(timestamp), T) + "\n")
        else:
            self._handle.write(format_kitti_line(T) + "\n")
            self._times.write(f"{float(timestamp):.6f}\n")
            _flush(self._times, self.fsync)
        _flush(self._handle, self.fsync)
        self.count += 1

    def close(self) -> None:
        for handle in (self._handle, self._times):
            if handle is not None and not handle.closed:
                handle.close()

    def __enter__(self) -> "TrajectoryWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class UncertaintyWriter:
    """Writes `timestamp u_tx u_ty u_tz u_rx u_ry u_rz flow_u` per estimated pair, flushed per line."""

    def __init__(self, path: str | Path, fsync: bool = False):
        self.path = Path(path)
        self.fsync = fsync
        self.count = 0
        self._handle = _open_for_writing(self.path)
        self._handle.write("# " + " ".join(UNCERTAINTY_COLUMNS) + "\n")
        _flush(self._handle, fsync)

    def write(self, timestamp: float, pose_uncertainty=None, flow_uncertainty: float | None = None) -> None:
        """Append one pair's uncertainties: `pose_uncertainty` (6,) or None, `flow_uncertainty` a scalar or None."""
        values = np.full(7, np.nan)
        if pose_uncertainty is not None:
            u = np.asarray(pose_uncertainty, dtype=np.float64).reshape(-1)
            if u.size != 6:
                raise ValueError(f"pose uncertainty must have 6 values, got {u.size}")
            values[:6] = u
        if flow_uncertainty is not None:
            values[6] = float(flow_uncertainty)
        text = " ".join("nan" if math.isnan(v) else f"{v:.6g}" for v in values)
        self._handle.write(f"{float(timestamp):.6f} {text}\n")
        _flush(self._handle, self.fsync)
        self.count += 1

    def close(self) -> None:
        if not self._handle.closed:
            self._handle.close()


def read_uncertainty(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read an `uncertainty.txt` -> (timestamps (N,), values (N,7)); NaN where not given."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: uncertainty file not found")
    rows = []
    with open(path, encoding="utf-8") as handle:
        for number, line in enumerate(handle, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split()
            if len(parts) != len(UNCERTAINTY_COLUMNS):
                raise UserError(f"{path}:{number}: expected {len(UNCERTAINTY_COLUMNS)} columns, got {len(parts)}")
            try:
                rows.append([float(p) for p in parts])
            except ValueError:
                raise UserError(f"{path}:{number}: not a number in {line!r}") from None
    data = np.array(rows, dtype=np.float64).reshape(-1, len(UNCERTAINTY_COLUMNS))
    return data[:, 0], data[:, 1:]


def _flush(handle, fsync: bool) -> None:
    handle.flush()
    if fsync:
        os.fsync(handle.fileno())


class RunWriter:
    """All the files of one run in `out_dir`: trajectory, uncertainty and `run.json` (see the module doc).

    Use as a context manager; `write_frame` appends one frame (its pose, and for every frame after the first
    the uncertainty of the pair that ends at it).
    """

    def __init__(self, out_dir: str | Path, fmt: str = "tum", metadata: dict | None = None, fsync: bool = False):
        self.out_dir = check_output_dir(out_dir)
        self.fmt = fmt
        self.metadata = dict(metadata or {})
        self.trajectory_path = self.out_dir / "trajectory.txt"
        self.uncertainty_path = self.out_dir / "uncertainty.txt"
        self.meta_path = self.out_dir / "run.json"
        self.incomplete: str | None = None
        """Why the result is not the whole input even when the run finishes (e.g. a video that decodes short);
        run.json then says `"complete": false` and gives the reason as `"incomplete"`."""
        self.trajectory = TrajectoryWriter(self.trajectory_path, fmt=fmt, fsync=fsync)
        self.uncertainty = UncertaintyWriter(self.uncertainty_path, fsync=fsync)
        self.write_metadata(complete=False)

    @property
    def frames(self) -> int:
        return self.trajectory.count

    def write_frame(self, timestamp: float, T_w_c: np.ndarray, pose_uncertainty=None, flow_uncertainty=None,
                    first: bool = False) -> None:
        """Append a frame; `first=True` for the first frame of the sequence (no pair, no uncertainty line)."""
        self.trajectory.write(timestamp, T_w_c)
        if not first:
            self.uncertainty.write(timestamp, pose_uncertainty, flow_uncertainty)

    def write_metadata(self, complete: bool, **extra) -> None:
        """(Re)write `run.json` atomically (temp file + rename)."""
        self.metadata.update(extra)
        record = {
            **self.metadata,
            "format": self.fmt,
            "trajectory": self.trajectory_path.name,
            "times": self.trajectory.times_path.name if self.trajectory.times_path else None,
            "uncertainty": self.uncertainty_path.name,
            "frames": self.frames,
            "complete": complete,
        }
        tmp = self.meta_path.with_name(self.meta_path.name + ".tmp")
        with open(tmp, "w", encoding="utf-8") as handle:
            json.dump(record, handle, indent=2, default=_json_default)
            handle.write("\n")
        os.replace(tmp, self.meta_path)

    def close(self, complete: bool = True, **extra) -> None:
        self.trajectory.close()
        self.uncertainty.close()
        self.write_metadata(complete=complete, **extra)

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        extra = {"incomplete": self.incomplete} if self.incomplete else {}
        self.close(complete=exc_type is None and not self.incomplete, **extra)


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    return str(value)
