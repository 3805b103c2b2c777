"""Trajectory files: TUM, KITTI, TartanAir, EuRoC ground truth, ETH3D.

Every reader returns a `Trajectory` in our convention (timestamps in seconds, `T_w_c` camera-to-world,
OpenCV camera axes where the format says what the axes are) and raises `cuvo.errors.DataFormatError`
naming the file and the line for anything it cannot use: unreadable or empty file, malformed number, wrong
column count, NaN/inf, invalid quaternion/rotation, non-increasing timestamps.

| format | line | notes |
|---|---|---|
| `tum` / `eth3d` | `t tx ty tz qx qy qz qw` | `#` comments, blank lines skipped |
| `kitti` | 12 floats = row-major 3x4 `T_w_c` | timestamps from a times file (one per line) or the frame index; a line of 13 numbers is `frame_index` + 12 (kitti-odom-eval results) |
| `tartanair` | `tx ty tz qx qy qz qw` | NED axes (x forward, y right, z down) for world and camera, converted with `ned_to_cv_transform`; timestamps = frame index |
| `euroc` | csv `t_ns, px, py, pz, qw, qx, qy, qz, ...` | body (IMU) pose `T_w_b`; with `T_B_S` the camera pose `T_w_b @ T_B_S` |
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from cuvo.errors import DataFormatError, UserError
from cuvo.geometry import (
    cv_to_ned_transform,
    matrix_to_quaternion_xyzw,
    ned_to_cv_transform,
    quaternion_wxyz_to_matrix,
    quaternion_xyzw_to_matrix,
)
from cuvo.trajectory.trajectory import ROTATION_TOL, Trajectory, rotation_defects

FORMATS = ("tum", "kitti", "tartanair", "euroc", "eth3d")

#: a quaternion whose norm is further than this from 1 is rejected (it is normalised otherwise)
QUATERNION_NORM_TOL = 1e-2

_SPLIT = re.compile(r"[,\s]+")


# ---------------------------------------------------------------------------------------------- parsing
def _read_lines(path) -> list[str]:
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise DataFormatError(path, "file not found") from None
    except IsADirectoryError:
        raise DataFormatError(path, "is a directory, not a trajectory file") from None
    except OSError as exc:
        raise DataFormatError(path, f"cannot read file: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise DataFormatError(path, "not a text file (cannot decode as UTF-8)") from None
    return text.splitlines()


def _parse_table(path, columns, comment: str | None = "#", what: str = "") -> tuple[np.ndarray, list[int]]:
    """Parse a numeric table. `columns`: allowed column counts (a tuple) or a minimum (an int, "at least").

    Returns (rows (M,C) float64, 1-based line numbers). Rows of different allowed counts are not mixed.
    """
    rows: list[list[float]] = []
    line_numbers: list[int] = []
    ncols = None
    for number, raw in enumerate(_read_lines(path), start=1):
        line = raw.strip()
        if not line or (comment is not None and line.startswith(comment)):
            continue
        fields = [f for f in _SPLIT.split(line) if f]
        n = len(fields)
        if isinstance(columns, int):
            ok = n >= columns
            expected = f"at least {columns}"
        else:
            ok = n in columns
            expected = " or ".join(str(c) for c in columns)
        if not ok:
            raise DataFormatError(path, f"expected {expected} values{what}, found {n}", line=number)
        if ncols is not None and not isinstance(columns, int) and n != ncols:
            raise DataFormatError(path, f"expected {ncols} values like the lines before, found {n}", line=number)
        try:
            values = [float(f) for f in fields]
        except ValueError:
            bad = next(f for f in fields if not _is_float(f))
            raise DataFormatError(path, f"not a number: {bad!r}", line=number) from None
        if not all(np.isfinite(v) for v in values):
            bad = next(f for f, v in zip(fields, values) if not np.isfinite(v))
            raise DataFormatError(path, f"non-finite value {bad!r}", line=number)
        ncols = n if ncols is None else ncols
        rows.append(values if not isinstance(columns, int) else values[:columns])
        line_numbers.append(number)
    if not rows:
        raise DataFormatError(path, "empty file: no poses found")
    return np.array(rows, dtype=np.float64), line_numbers


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _check_increasing(path, t: np.ndarray, lines: list[int], what: str = "timestamps", strict: bool = False) -> None:
    """Timestamps must never decrease (repeats are kept, as evo keeps them); frame indices (`strict`) must
    increase."""
    steps = np.diff(t)
    bad = steps <= 0 if strict else steps < 0
    if bad.any():
        i = int(np.argmax(bad)) + 1
        rule = "be strictly increasing" if strict else "never decrease"
        raise DataFormatError(
            path,
            f"{what} must {rule}: {float(t[i])!r} follows {float(t[i - 1])!r} (line {lines[i - 1]})",
            line=lines[i],
        )


def _quaternions_to_matrices(path, q: np.ndarray, lines: list[int], order: str) -> np.ndarray:
    norms = np.linalg.norm(q, axis=1)
    bad = np.abs(norms - 1.0) > QUATERNION_NORM_TOL
    if bad.any():
        i = int(np.argmax(bad))
        raise DataFormatError(
            path, f"quaternion is not unit length (norm {norms[i]:.6g}; order {order})", line=lines[i]
        )
    qt = torch.from_numpy(np.ascontiguousarray(q))
    R = quaternion_xyzw_to_matrix(qt) if order == "qx qy qz qw" else quaternion_wxyz_to_matrix(qt)
    return R.numpy()


def _check_rotations(path, R: np.ndarray, lines: list[int]) -> None:
    defects = rotation_defects(R)
    bad = defects > ROTATION_TOL
    if bad.any():
        i = int(np.argmax(bad))
        raise DataFormatError(
            path,
            f"not a rotation matrix (orthonormality/determinant error {defects[i]:.3g} > {ROTATION_TOL:g})",
            line=lines[i],
        )


def _homogeneous(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.zeros((R.shape[0], 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = p
    T[:, 3, 3] = 1.0
    return T


def _make(path, t: np.ndarray, T: np.ndarray) -> Trajectory:
    try:
        return Trajectory(t, T)
    except ValueError as exc:  # everything is checked above; this is a last guard with the file name
        raise DataFormatError(path, str(exc)) from None


def _fmt(x: float) -> str:
    return repr(float(x))


def _write_lines(path, lines: list[str]) -> None:
    try:
        with open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write("\n".join(lines))
            f.write("\n")
    except OSError as exc:
        raise UserError(f"{path}: cannot write file: {exc.strerror or exc}") from None


# ---------------------------------------------------------------------------------------------- TUM / ETH3D
def read_tum(path, *, _name: str = "TUM") -> Trajectory:
    """Read a TUM RGB-D trajectory: `timestamp tx ty tz qx qy qz qw` per line (`#` comments allowed)."""
    rows, lines = _parse_table(path, (8,), what=f" ({_name}: timestamp tx ty tz qx qy qz qw)")
    t = rows[:, 0]
    _check_seconds(path, t, lines, _name)
    _check_increasing(path, t, lines)
    R = _quaternions_to_matrices(path, rows[:, 4:8], lines, "qx qy qz qw")
    return _make(path, t, _homogeneous(R, rows[:, 1:4]))


def tum_lines(traj: Trajectory) -> list[str]:
    """`timestamp tx ty tz qx qy qz qw` lines of `traj` (full float precision, no newline)."""
    q = matrix_to_quaternion_xyzw(torch.from_numpy(traj.rotations.copy())).numpy()
    p = traj.positions
    return [" ".join(_fmt(v) for v in (traj.timestamps[i], *p[i], *q[i])) for i in range(traj.num_poses)]


def write_tum(path, traj: Trajectory) -> None:
    """Write `timestamp tx ty tz qx qy qz qw` lines (full float precision)."""
    _write_lines(path, tum_lines(traj))


def read_eth3d(path) -> Trajectory:
    """Read an ETH3D SLAM trajectory (TUM layout: `timestamp tx ty tz qx qy qz qw`)."""
    return read_tum(path, _name="ETH3D")


write_eth3d = write_tum


# ---------------------------------------------------------------------------------------------- KITTI
@dataclass(frozen=True)
class KittiFile:
    """What `read_kitti_info` found: the trajectory and where its timestamps came from."""

    trajectory: Trajectory
    timestamps_from: str  # "times_file", "index_column" or "line_number"


def read_kitti_info(path, times_path=None) -> KittiFile:
    """Like `read_kitti`, also saying where the timestamps came from."""
    rows, lines = _parse_table(path, (12, 13), comment="#", what=" (KITTI: 12 numbers of a 3x4 matrix)")
    if rows.shape[1] == 13:
        idx = rows[:, 0]
        if not np.all(idx == np.round(idx)) or (idx < 0).any():
            i = int(np.argmax((idx != np.round(idx)) | (idx < 0)))
            raise DataFormatError(
                path, f"13 values: the first must be a frame index (integer >= 0), got {idx[i]!r}", line=lines[i]
            )
        _check_increasing(path, idx, lines, what="frame indices", strict=True)
        M = rows[:, 1:]
        source = "index_column"
        t = idx
    else:
        M = rows
        t = np.arange(rows.shape[0], dtype=np.float64)
        source = "line_number"
    T = np.zeros((M.shape[0], 4, 4))
    T[:, :3, :] = M.reshape(-1, 3, 4)
    T[:, 3, 3] = 1.0
    _check_rotations(path, T[:, :3, :3], lines)
    if times_path is not None:
        trows, tlines = _parse_table(times_path, (1,), what=" (KITTI times: one timestamp per line)")
        if trows.shape[0] != T.shape[0]:
            raise DataFormatError(
                times_path, f"has {trows.shape[0]} timestamps but {path} has {T.shape[0]} poses"
            )
        t = trows[:, 0]
        _check_increasing(times_path, t, tlines)
        source = "times_file"
    return KittiFile(_make(path, t, T), source)


def read_kitti(path, times_path=None) -> Trajectory:
    """Read a KITTI odometry pose file: 12 floats per line, the row-major 3x4 `T_w_c`.

    Timestamps come from `times_path` (one number per line, as KITTI's `times.txt`) or else are the frame
    index 0..N-1. A line of 13 numbers is read as `frame_index` followed by the 12 (kitti-odom-eval's
    results layout); the index is then the timestamp. All lines must have the same layout.
    """
    return read_kitti_info(path, times_path).trajectory


def kitti_lines(traj: Trajectory) -> list[str]:
    """12 floats per line (row-major 3x4 `T_w_c`, full float precision, no newline)."""
    M = traj.T_w_c[:, :3, :].reshape(-1, 12)
    return [" ".join(_fmt(v) for v in row) for row in M]


def write_kitti(path, traj: Trajectory, times_path=None) -> None:
    """Write 12 floats per line (row-major 3x4); with `times_path`, the timestamps one per line there."""
    _write_lines(path, kitti_lines(traj))
    if times_path is not None:
        _write_lines(times_path, [_fmt(t) for t in traj.timestamps])


# ---------------------------------------------------------------------------------------------- TartanAir
def read_tartanair(path) -> Trajectory:
    """Read a TartanAir pose file `tx ty tz qx qy qz qw` (NED camera-to-world, no timestamps).

    Poses are converted to our OpenCV axes with `ned_to_cv_transform` (TartanVO's `ned2cam`);
    timestamps are the frame index 0..N-1.
    """
    rows, lines = _parse_table(path, (7,), what=" (TartanAir: tx ty tz qx qy qz qw)")
    R = _quaternions_to_matrices(path, rows[:, 3:7], lines, "qx qy qz qw")
    T_ned = _homogeneous(R, rows[:, 0:3])
    T_cv = ned_to_cv_transform(torch.from_numpy(T_ned)).numpy()
    return _make(path, np.arange(rows.shape[0], dtype=np.float64), T_cv)


def write_tartanair(path, traj: Trajectory) -> None:
    """Write `tx ty tz qx qy qz qw` lines in NED axes (timestamps are not stored)."""
    rows = trajectory_to_tartanair_array(traj)
    _write_lines(path, [" ".join(_fmt(v) for v in row) for row in rows])


def tartanair_array_to_trajectory(poses, timestamps=None) -> Trajectory:
    """(N,7) `tx ty tz qx qy qz qw` NED camera-to-world rows (TartanAir/TartanVO) -> `Trajectory` (OpenCV
    axes, `ned_to_cv_transform`); timestamps default to the frame index."""
    a = np.asarray(poses, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 7:
        raise ValueError(f"TartanAir poses must have shape (N,7), got {a.shape}")
    R = quaternion_xyzw_to_matrix(torch.from_numpy(np.array(a[:, 3:7]))).numpy()
    T_cv = ned_to_cv_transform(torch.from_numpy(_homogeneous(R, a[:, 0:3]))).numpy()
    t = np.arange(a.shape[0], dtype=np.float64) if timestamps is None else timestamps
    return Trajectory(t, T_cv)


def trajectory_to_tartanair_array(traj: Trajectory) -> np.ndarray:
    """`Trajectory` -> (N,7) `tx ty tz qx qy qz qw` rows in NED axes (inverse of the above)."""
    T_ned = cv_to_ned_transform(torch.from_numpy(traj.T_w_c.copy())).numpy()
    q = matrix_to_quaternion_xyzw(torch.from_numpy(np.ascontiguousarray(T_ned[:, :3, :3]))).numpy()
    return np.concatenate([T_ned[:, :3, 3], q], axis=1)


# ---------------------------------------------------------------------------------------------- EuRoC
def _load_T_B_S(T_B_S) -> np.ndarray:
    if isinstance(T_B_S, (str, os.PathLike)):
        import yaml

        path = T_B_S
        try:
            with open(path, encoding="utf-8") as f:
                doc = yaml.safe_load(f)
        except OSError as exc:
            raise DataFormatError(path, f"cannot read file: {exc.strerror or exc}") from None
        except yaml.YAMLError as exc:
            raise DataFormatError(path, f"not valid YAML: {exc}") from None
        try:
            data = doc["T_BS"]["data"]
        except (TypeError, KeyError):
            raise DataFormatError(path, "no T_BS.data entry (EuRoC sensor.yaml)") from None
        M = np.asarray(data, dtype=np.float64)
        if M.size != 16:
            raise DataFormatError(path, f"T_BS.data must have 16 numbers, found {M.size}")
        M = M.reshape(4, 4)
        where = str(path)
    else:
        M = np.asarray(T_B_S, dtype=np.float64)
        where = "T_B_S"
        if M.shape != (4, 4):
            raise UserError(f"T_B_S must be a 4x4 matrix, got shape {M.shape}")
    if not np.isfinite(M).all() or rotation_defects(M[None, :3, :3])[0] > ROTATION_TOL:
        raise UserError(f"{where}: T_B_S is not a rigid transform")
    return M


def read_euroc_groundtruth(path, T_B_S=None) -> Trajectory:
    """Read an EuRoC/ASL ground-truth csv (`#timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z, ...`).

    The file gives the body (IMU) pose `T_w_b`; timestamps are converted from nanoseconds to seconds.
    With `T_B_S` (a 4x4 array, or the path of the camera's `sensor.yaml`) the result is the sensor (camera)
    trajectory `T_w_b @ T_B_S`. Extra columns (velocities, biases) are ignored.
    """
    rows, lines = _parse_table(path, 8, what=" (EuRoC csv: timestamp_ns, px, py, pz, qw, qx, qy, qz)")
    stamps_text = _timestamps_text(path, lines)
    _check_nanoseconds(path, stamps_text, rows[:, 0], lines)
    t = np.array([_ns_to_seconds(path, s, ln) for s, ln in zip(stamps_text, lines)])
    _check_increasing(path, t, lines)
    R = _quaternions_to_matrices(path, rows[:, 4:8], lines, "qw qx qy qz")
    T = _homogeneous(R, rows[:, 1:4])
    if T_B_S is not None:
        T = T @ _load_T_B_S(T_B_S)
    return _make(path, t, T)


#: a time stamp above this many seconds (year ~33,000) is taken for nanoseconds, one below this many
#: nanoseconds (16 min after 1970) with a fraction for seconds: how EuRoC (ns) and TUM (s) files differ
_NS_SECONDS_BOUND = 1e12


def _check_nanoseconds(path, stamps_text: list[str], values: np.ndarray, lines: list[int]) -> None:
    """EuRoC stamps are integer nanoseconds: a fractional stamp below 1e12 is seconds (a TUM file)."""
    for text, value, line in zip(stamps_text, values, lines):
        if not text.lstrip("+-").isdigit() and abs(value) < _NS_SECONDS_BOUND:
            raise DataFormatError(
                path,
                f"EuRoC timestamps are integer nanoseconds, found {text} (seconds?); a TUM file "
                "(t tx ty tz qx qy qz qw) is read with --format tum",
                line=line,
            )


def _check_seconds(path, t: np.ndarray, lines: list[int], name: str) -> None:
    """TUM/ETH3D stamps are seconds: stamps above 1e12 are nanoseconds (a EuRoC file)."""
    big = np.abs(t) >= _NS_SECONDS_BOUND
    if big.any():
        i = int(np.argmax(big))
        raise DataFormatError(
            path,
            f"{name} timestamps are seconds, found {float(t[i]):.0f} (nanoseconds?); a EuRoC file "
            "(t_ns, px, py, pz, qw, qx, qy, qz) is read with --format euroc",
            line=lines[i],
        )


def _timestamps_text(path, lines: list[int]) -> list[str]:
    all_lines = _read_lines(path)
    return [_SPLIT.split(all_lines[n - 1].strip())[0] for n in lines]


def _ns_to_seconds(path, s: str, line: int) -> float:
    """Integer nanoseconds -> float seconds (split into whole seconds and remainder before the float)."""
    try:
        ns = int(s)
    except ValueError:
        return float(s) * 1e-9
    sec, rem = divmod(ns, 1_000_000_000)
    return sec + rem * 1e-9


def write_euroc(path, traj: Trajectory) -> None:
    """Write an EuRoC-style csv `#timestamp [ns],p_x,p_y,p_z,q_w,q_x,q_y,q_z` of `T_w_c` as given."""
    q = matrix_to_quaternion_xyzw(torch.from_numpy(traj.rotations.copy())).numpy()
    p = traj.positions
    out = ["#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []"]
    for i in range(traj.num_poses):
        ns = int(round(traj.timestamps[i] * 1e9))
        out.append(",".join([str(ns), *(_fmt(v) for v in p[i]), _fmt(q[i, 3]), *(_fmt(v) for v in q[i, :3])]))
    _write_lines(path, out)


# ---------------------------------------------------------------------------------------------- dispatch
_READERS: dict[str, Callable] = {
    "tum": read_tum,
    "kitti": read_kitti,
    "tartanair": read_tartanair,
    "euroc": read_euroc_groundtruth,
    "eth3d": read_eth3d,
}

_WRITERS: dict[str, Callable] = {
    "tum": write_tum,
    "kitti": write_kitti,
    "tartanair": write_tartanair,
    "euroc": write_euroc,
    "eth3d": write_eth3d,
}


def _check_format(fmt: str) -> str:
    name = str(fmt).lower()
    if name not in _READERS:
        raise UserError(f"unknown trajectory format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return name


def read_trajectory(path, fmt: str, **kwargs) -> Trajectory:
    """Read `path` in format `fmt` (`tum|kitti|tartanair|euroc|eth3d`); kwargs go to the reader
    (`times_path` for KITTI, `T_B_S` for EuRoC)."""
    return _READERS[_check_format(fmt)](path, **kwargs)


def write_trajectory(path, traj: Trajectory, fmt: str, **kwargs) -> None:
    """Write `traj` to `path` in format `fmt`."""
    _WRITERS[_check_format(fmt)](path, traj, **kwargs)


def timestamps_are_frame_indices(path, fmt: str) -> bool:
    """True when a file of this format carries no time: its timestamps are just the line numbers 0..N-1
    (KITTI without a times file or index column, TartanAir). Two such files only match pose by pose."""
    name = _check_format(fmt)
    if name == "tartanair":
        return True
    if name == "kitti":
        for raw in _read_lines(path):
            line = raw.strip()
            if line and not line.startswith("#"):
                return len([f for f in _SPLIT.split(line) if f]) != 13
        return True
    return False


def detect_format(path) -> str:
    """`guess_format`, raising a `UserError` that says why when the format cannot be told."""
    name = guess_format(path)
    if name is not None:
        return name
    data = [ln.strip() for ln in _read_lines(path) if ln.strip() and not ln.strip().startswith("#")]
    if not data:
        raise DataFormatError(path, "empty file: no poses found")
    n = len([f for f in _SPLIT.split(data[0]) if f])
    raise UserError(
        f"{path}: cannot tell the trajectory format from a first line of {n} values (TUM/ETH3D: 8, "
        "KITTI: 12 or 13, TartanAir: 7, EuRoC: .csv); give it with --format"
    )


def guess_format(path) -> str | None:
    """Guess the format from the file name and first data line; None when unsure."""
    name = Path(path).name.lower()
    if name.endswith(".csv"):
        return "euroc"
    try:
        lines = _read_lines(path)
    except DataFormatError:
        return None
    for raw in lines:
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        n = len([f for f in _SPLIT.split(line) if f])
        return {8: "tum", 12: "kitti", 13: "kitti", 7: "tartanair"}.get(n)
    return None
