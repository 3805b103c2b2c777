"""The `Trajectory` type: timestamps (seconds, float64) + camera-to-world poses `T_w_c` (N,4,4) float64.

Conventions (docs/design.md §2): OpenCV camera axes, `T_w_c` maps camera points into the world frame, the motion
between poses i and j is `T_ci_cj = inv(T_w_ci) @ T_w_cj`.

A `Trajectory` is validated when it is built and never changes afterwards: its arrays are read-only and
every operation (`transformed`, `scaled`, slicing, ...) returns a new object. Alignment therefore never
happens in place.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np
import torch

from cuvo.geometry import compose_motions, relative_motions, se3_inverse

#: default tolerance on rotation matrices: max |R^T R - I| and |det R - 1|. Loose enough for KITTI files
#: written with 6-7 significant digits, tight enough to catch a wrong column order or a scaled matrix.
ROTATION_TOL = 1e-3


def rotation_defects(R: np.ndarray) -> np.ndarray:
    """(N,3,3) -> (N,) the larger of max|R^T R - I| and |det R - 1| for each matrix (0 for a rotation)."""
    R = np.asarray(R, dtype=np.float64)
    eye = np.eye(3)
    orth = np.abs(np.einsum("nji,njk->nik", R, R) - eye).max(axis=(1, 2))
    det = np.abs(np.linalg.det(R) - 1.0)
    return np.maximum(orth, det)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class Trajectory:
    """A timed sequence of camera poses `T_w_c` (camera-to-world, OpenCV camera axes).

    Args:
        timestamps: (N,) seconds, finite and never decreasing (frame indices for formats without time).
            Repeated stamps are allowed: motion-capture logs repeat a stamp when the capture jitters, and
            evo evaluates such files (see `cuvo.trajectory.associate`).
        T_w_c: (N,4,4) rigid transforms; the last row must be [0, 0, 0, 1] and the rotation blocks must be
            rotations within `rotation_tol` (see `rotation_defects`).
        rotation_tol: tolerance of the rotation check.

    Raises `ValueError` with a message naming the first bad pose. The arrays are copied (float64) and made
    read-only; `traj.timestamps` and `traj.T_w_c` can be shared freely.
    """

    __slots__ = ("_timestamps", "_T_w_c")

    def __init__(self, timestamps, T_w_c, *, rotation_tol: float = ROTATION_TOL):
        t = np.array(timestamps, dtype=np.float64, copy=True)
        T = np.array(T_w_c, dtype=np.float64, copy=True)
        if t.ndim != 1:
            raise ValueError(f"timestamps must be a 1-D array, got shape {t.shape}")
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise ValueError(f"T_w_c must have shape (N,4,4), got {T.shape}")
        if T.shape[0] != t.shape[0]:
            raise ValueError(f"{t.shape[0]} timestamps but {T.shape[0]} poses")
        if t.shape[0] == 0:
            raise ValueError("a trajectory needs at least one pose")
        bad_t = ~np.isfinite(t)
        if bad_t.any():
            raise ValueError(f"timestamp {int(np.argmax(bad_t))} is not finite ({t[bad_t][0]})")
        bad_T = ~np.isfinite(T).all(axis=(1, 2))
        if bad_T.any():
            raise ValueError(f"pose {int(np.argmax(bad_T))} has a non-finite value")
        steps = np.diff(t)
        if (steps < 0).any():
            i = int(np.argmax(steps < 0)) + 1
            raise ValueError(
                f"timestamps must never decrease: pose {i} has t={float(t[i])!r} after t={float(t[i - 1])!r}"
            )
        bottom = np.abs(T[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
        if (bottom > 0).any():
            i = int(np.argmax(bottom > 0))
            raise ValueError(f"pose {i} is not homogeneous: last row is {T[i, 3].tolist()}, not [0, 0, 0, 1]")
        defects = rotation_defects(T[:, :3, :3])
        if (defects > rotation_tol).any():
            i = int(np.argmax(defects > rotation_tol))
            raise ValueError(
                f"pose {i} has an invalid rotation matrix (orthonormality/determinant error {defects[i]:.3g} "
                f"> tolerance {rotation_tol:g})"
            )
        self._timestamps = _readonly(t)
        self._T_w_c = _readonly(T)

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def _trusted(cls, timestamps: np.ndarray, T_w_c: np.ndarray) -> "Trajectory":
        """Build from arrays that are valid by construction (operations on a valid trajectory)."""
        obj = cls.__new__(cls)
        obj._timestamps = _readonly(np.array(timestamps, dtype=np.float64, copy=True))
        obj._T_w_c = _readonly(np.array(T_w_c, dtype=np.float64, copy=True))
        return obj

    @classmethod
    def from_positions_rotations(cls, timestamps, positions, rotations, **kw) -> "Trajectory":
        """Build from (N,) timestamps, (N,3) positions and (N,3,3) rotation matrices."""
        p = np.asarray(positions, dtype=np.float64)
        R = np.asarray(rotations, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"positions must have shape (N,3), got {p.shape}")
        if R.shape != (p.shape[0], 3, 3):
            raise ValueError(f"rotations must have shape ({p.shape[0]},3,3), got {R.shape}")
        T = np.zeros((p.shape[0], 4, 4))
        T[:, :3, :3] = R
        T[:, :3, 3] = p
        T[:, 3, 3] = 1.0
        return cls(timestamps, T, **kw)

    @classmethod
    def from_motions(cls, motions, T_w_c0=None, timestamps=None, **kw) -> "Trajectory":
        """Compose (N-1,4,4) consecutive motions `T_ci_c(i+1)` into a trajectory of N poses.

        Starts at `T_w_c0` (identity if None): `T_w_c(i+1) = T_w_ci @ T_ci_c(i+1)`. `timestamps` defaults to
        the frame indices 0..N-1.
        """
        M = np.array(motions, dtype=np.float64)
        if M.ndim != 3 or M.shape[1:] != (4, 4):
            raise ValueError(f"motions must have shape (N-1,4,4), got {M.shape}")
        start = None if T_w_c0 is None else torch.from_numpy(np.array(T_w_c0, dtype=np.float64))
        if M.shape[0] == 0:
            T = np.eye(4)[None] if start is None else start.numpy()[None]
        else:
            T = compose_motions(torch.from_numpy(M), start).numpy()
        if timestamps is None:
            timestamps = np.arange(T.shape[0], dtype=np.float64)
        return cls(timestamps, T, **kw)

    # ------------------------------------------------------------------ read-only views
    @property
    def timestamps(self) -> np.ndarray:
        """(N,) float64 seconds (read-only)."""
        return self._timestamps

    @property
    def T_w_c(self) -> np.ndarray:
        """(N,4,4) float64 camera-to-world poses (read-only)."""
        return self._T_w_c

    @property
    def poses(self) -> np.ndarray:
        """Alias of `T_w_c`."""
        return self._T_w_c

    @property
    def positions(self) -> np.ndarray:
        """(N,3) camera centres in the world frame."""
        return self._T_w_c[:, :3, 3]

    @property
    def rotations(self) -> np.ndarray:
        """(N,3,3) camera-to-world rotations."""
        return self._T_w_c[:, :3, :3]

    @property
    def num_poses(self) -> int:
        return int(self._timestamps.shape[0])

    def __len__(self) -> int:
        return self.num_poses

    @property
    def step_lengths(self) -> np.ndarray:
        """(N-1,) distances between consecutive camera centres (m)."""
        return np.linalg.norm(np.diff(self.positions, axis=0), axis=1)

    @property
    def distances(self) -> np.ndarray:
        """(N,) accumulated path length from the first pose (m); distances[0] = 0."""
        return np.concatenate([[0.0], np.cumsum(self.step_lengths)])

    @property
    def length_m(self) -> float:
        """Total path length (sum of the distances between consecutive positions), metres."""
        return float(self.step_lengths.sum())

    @property
    def num_repeated_timestamps(self) -> int:
        """Number of poses whose timestamp equals the previous pose's."""
        return int(np.count_nonzero(np.diff(self._timestamps) == 0))

    @property
    def duration(self) -> float:
        """Last minus first timestamp (s)."""
        return float(self._timestamps[-1] - self._timestamps[0])

    # ------------------------------------------------------------------ operations (all return new objects)
    def __getitem__(self, index) -> "Trajectory":
        """Slice, integer array or boolean mask -> a new trajectory (an int gives a 1-pose trajectory)."""
        if isinstance(index, (int, np.integer)):
            n = self.num_poses
            i = int(index)
            if not -n <= i < n:
                raise IndexError(f"pose index {index} out of range for {n} poses")
            index = slice(i % n, i % n + 1)
        t = self._timestamps[index]
        if t.ndim != 1 or t.shape[0] == 0:
            raise IndexError("selection is empty")
        if isinstance(index, slice) and (index.step is None or index.step > 0):
            return Trajectory._trusted(t, self._T_w_c[index])
        return Trajectory(t, self._T_w_c[index])  # re-check: fancy indexing may reorder or repeat

    def __iter__(self) -> Iterator[tuple[float, np.ndarray]]:
        """Iterate over (timestamp, T_w_c) pairs."""
        for i in range(self.num_poses):
            yield float(self._timestamps[i]), self._T_w_c[i]

    def transformed(self, T: np.ndarray) -> "Trajectory":
        """Left-multiply every pose by a (4,4) rigid transform: `T_w'_c = T @ T_w_c` (a change of world)."""
        T = np.asarray(T, dtype=np.float64)
        if T.shape != (4, 4):
            raise ValueError(f"T must be (4,4), got {T.shape}")
        return Trajectory(self._timestamps, T @ self._T_w_c)

    def scaled(self, s: float) -> "Trajectory":
        """Multiply every position by `s` (about the world origin); rotations are unchanged."""
        s = float(s)
        if not np.isfinite(s) or s <= 0:
            raise ValueError(f"scale must be a positive finite number, got {s}")
        T = self._T_w_c.copy()
        T[:, :3, 3] *= s
        return Trajectory._trusted(self._timestamps, T)

    def sim3_transformed(self, R: np.ndarray, t: np.ndarray, s: float = 1.0) -> "Trajectory":
        """Apply the similarity x -> s R x + t to the world: positions s R p + t, rotations R @ R_i."""
        R = np.asarray(R, dtype=np.float64)
        t = np.asarray(t, dtype=np.float64).reshape(3)
        T = self._T_w_c.copy()
        T[:, :3, :3] = R @ self._T_w_c[:, :3, :3]
        T[:, :3, 3] = float(s) * self.positions @ R.T + t
        return Trajectory(self._timestamps, T)

    def with_timestamps(self, timestamps) -> "Trajectory":
        """Same poses, new timestamps."""
        return Trajectory(timestamps, self._T_w_c)

    def time_shifted(self, offset: float) -> "Trajectory":
        """Same poses with `offset` seconds added to every timestamp."""
        return Trajectory._trusted(self._timestamps + float(offset), self._T_w_c)

    def relative_to_first(self, inverse: str = "rigid") -> "Trajectory":
        """Re-express in the frame of the first pose: `inv(T_w_c0) @ T_w_ci` (the first pose is identity).

        `inverse="rigid"` inverts with the transpose (`se3_inverse`); `"general"` with `np.linalg.inv`, as
        kitti-odom-eval does (it differs when the stored rotation is not exactly orthonormal).
        """
        if inverse == "rigid":
            T0_inv = se3_inverse(torch.from_numpy(self._T_w_c[0].copy())).numpy()
        elif inverse == "general":
            T0_inv = np.linalg.inv(self._T_w_c[0])
            T0_inv[3] = [0.0, 0.0, 0.0, 1.0]
        else:
            raise ValueError(f"inverse must be 'rigid' or 'general', got {inverse!r}")
        T = T0_inv @ self._T_w_c
        T[:, 3] = [0.0, 0.0, 0.0, 1.0]
        return Trajectory(self._timestamps, T)

    def relative_motions(self, delta: int = 1) -> np.ndarray:
        """(N-delta,4,4) motions `T_ci_cj = inv(T_w_ci) @ T_w_cj` with j = i + delta."""
        return relative_motions(torch.from_numpy(self._T_w_c.copy()), int(delta)).numpy()

    def __repr__(self) -> str:
        t = self._timestamps
        return (
            f"Trajectory({self.num_poses} poses, t=[{t[0]:.6f} .. {t[-1]:.6f}] s, "
            f"length {self.length_m:.3f} m)"
        )
