"""Scale of monocular motion estimates: a monocular VO network predicts translation only up to scale.

Policies (each maps the estimated pair motion `T_c0_c1` of pair k = (k, k+1) to the motion that is
integrated into the trajectory; rotation is never changed):

- `raw`: the network's translation as predicted (in the units the network learnt, TartanVO-style roughly
  metres of TartanAir steps);
- `unit`: every step's translation normalised to length 1 (direction only);
- `fixed:S`: every step normalised to length S (metres per frame, e.g. a known speed / frame rate);
- `gt`: every step normalised to the ground-truth step length of the same pair (TartanVO's monocular test
  protocol; needs ground truth and gives an evaluation-only trajectory).

A step whose estimated translation is (numerically) zero keeps a zero translation under every policy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cuvo.errors import UserError

EPS = 1e-12


def _normalised(T: np.ndarray, length: float) -> np.ndarray:
    T = np.array(T, dtype=np.float64, copy=True)
    norm = float(np.linalg.norm(T[:3, 3]))
    T[:3, 3] = T[:3, 3] / norm * length if norm > EPS else 0.0
    return T


class ScalePolicy:
    """Base class: `apply(k, T_c0_c1) -> T_c0_c1` for pair k (frames k, k+1)."""

    name = "base"
    needs_ground_truth = False

    def apply(self, pair_index: int, T_c0_c1: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def describe(self) -> str:
        return self.name


class RawScale(ScalePolicy):
    """The network's translation unchanged."""

    name = "raw"

    def apply(self, pair_index: int, T_c0_c1: np.ndarray) -> np.ndarray:
        return np.array(T_c0_c1, dtype=np.float64, copy=True)


class UnitScale(ScalePolicy):
    """Each step normalised to length 1."""

    name = "unit"

    def apply(self, pair_index: int, T_c0_c1: np.ndarray) -> np.ndarray:
        return _normalised(T_c0_c1, 1.0)


@dataclass
class FixedScale(ScalePolicy):
    """Each step normalised to a fixed length `step` (> 0)."""

    step: float = 1.0
    name = "fixed"

    def __post_init__(self):
        if not np.isfinite(self.step) or self.step <= 0:
            raise UserError(f"fixed scale must be a positive number, got {self.step}")

    def apply(self, pair_index: int, T_c0_c1: np.ndarray) -> np.ndarray:
        return _normalised(T_c0_c1, self.step)

    def describe(self) -> str:
        return f"fixed:{self.step:g}"


class GroundTruthScale(ScalePolicy):
    """Each step normalised to the ground-truth step length (TartanVO's monocular protocol).

    Args:
        step_lengths: (N-1,) ground-truth translation norms of the consecutive pairs, or use
            `GroundTruthScale.from_poses(T_w_c)`.
    """

    name = "gt"
    needs_ground_truth = True

    def __init__(self, step_lengths):
        lengths = np.asarray(step_lengths, dtype=np.float64).reshape(-1)
        if not np.isfinite(lengths).all() or (lengths < 0).any():
            raise UserError("ground-truth step lengths must be finite and non-negative")
        self.step_lengths = lengths

    @classmethod
    def from_poses(cls, T_w_c) -> "GroundTruthScale":
        """From ground-truth poses (N,4,4) camera-to-world, frame-aligned with the estimate."""
        T = np.asarray(T_w_c, dtype=np.float64)
        if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) < 2:
            raise UserError(f"ground truth must be (N>=2,4,4) poses, got shape {T.shape}")
        motions = np.linalg.inv(T[:-1]) @ T[1:]
        return cls(np.linalg.norm(motions[:, :3, 3], axis=1))

    def apply(self, pair_index: int, T_c0_c1: np.ndarray) -> np.ndarray:
        if pair_index >= len(self.step_lengths):
            raise UserError(
                f"ground-truth scale: pair {pair_index} has no ground truth ({len(self.step_lengths) + 1} poses given); "
                "the ground truth must cover every frame of the run"
            )
        return _normalised(T_c0_c1, float(self.step_lengths[pair_index]))


SCALE_CHOICES = "raw | unit | fixed:S (S metres per frame, or just a number) | gt"


GROUND_TRUTH_SPECS = ("gt", "ground-truth", "gt-scale")
"""The spellings of the ground-truth step-length policy."""


def needs_ground_truth(spec) -> bool:
    """True when the scale spec names the ground-truth step-length policy (built from per-frame ground truth)."""
    return isinstance(spec, str) and spec.strip().lower() in GROUND_TRUTH_SPECS


def parse_scale(spec: str | float | ScalePolicy | None, ground_truth=None) -> ScalePolicy:
    """A policy from a spec string: `raw`, `unit` (default for None), `fixed:0.8` or `0.8`, `gt`.

    `ground_truth`: (N,4,4) poses or a `Trajectory` (anything with `T_w_c`); required for `gt`.
    """
    if isinstance(spec, ScalePolicy):
        return spec
    if spec is None:
        return UnitScale()
    if isinstance(spec, (int, float)):
        return FixedScale(float(spec))
    text = str(spec).strip().lower()
    if text == "raw":
        return RawScale()
    if text == "unit":
        return UnitScale()
    if text in GROUND_TRUTH_SPECS:
        if ground_truth is None:
            raise UserError("scale 'gt' (per-frame ground-truth step length) needs ground truth for the sequence")
        poses = getattr(ground_truth, "T_w_c", ground_truth)
        return GroundTruthScale.from_poses(poses)
    value = text[len("fixed:"):] if text.startswith("fixed:") else text
    try:
        step = float(value)
    except ValueError:
        raise UserError(f"scale must be one of {SCALE_CHOICES}; got {spec!r}") from None
    return FixedScale(step)
