"""Baselines to put a learned VO result in context.

- `constant_velocity_trajectory`: the same motion every frame (by default 1 unit straight ahead along the
  camera's optical axis, +z in OpenCV axes). Under `sim3` alignment this is the best straight line at constant
  speed; under the `tartanvo` / per-frame ground-truth scale protocol it is "drive straight at the true speed".
  A VO result that does not beat it has learnt nothing about rotation.
- `ClassicalVO`: two-view monocular VO with OpenCV: ORB features, brute-force Hamming matching with
  Lowe's ratio test, the essential matrix by RANSAC (5-point) and `cv2.recoverPose` (cheirality check). Each
  step has unit translation (scale it with a `ScalePolicy`); a pair that fails (too few matches or inliers)
  repeats the previous motion (constant-velocity fallback) and is counted in `failures`.

Both follow the runner's conventions: `T_c0_c1` in OpenCV axes, trajectories as `T_w_c` (N,4,4) float64
starting at the identity, and the same `step(image, timestamp) -> T_w_c` / `run(frames)` shape as `VORunner`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np

from cuvo.errors import UserError
from cuvo.trajectory.trajectory import Trajectory
from cuvo.vo.scale import ScalePolicy, UnitScale, parse_scale

FORWARD_STEP = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 1.0], [0, 0, 0, 1.0]])
"""One unit straight ahead (OpenCV camera: +z is the optical axis)."""


def constant_velocity_trajectory(timestamps, step: np.ndarray | None = None, scale: ScalePolicy | str | None = "raw"):
    """The constant-velocity baseline: `step` (4,4) repeated for every pair (default `FORWARD_STEP`), each pair
    scaled by `scale` (e.g. a `GroundTruthScale` for the tartanvo protocol). Returns a `Trajectory`."""
    timestamps = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    if len(timestamps) < 1:
        raise UserError("constant-velocity baseline: need at least one timestamp")
    step = FORWARD_STEP if step is None else np.asarray(step, dtype=np.float64)
    if step.shape != (4, 4):
        raise ValueError(f"step must be (4,4), got {step.shape}")
    policy = parse_scale(scale)
    motions = [policy.apply(k, step) for k in range(len(timestamps) - 1)]
    return Trajectory.from_motions(np.array(motions).reshape(-1, 4, 4), timestamps=timestamps)


def to_gray_uint8(image) -> np.ndarray:
    """(H,W) / (H,W,3) RGB uint8 array, or a (3,H,W) float tensor in [0,255] -> (H,W) uint8 gray."""
    if hasattr(image, "detach"):  # torch tensor (3,H,W) or (1,3,H,W)
        array = image.detach().cpu()
        if array.ndim == 4:
            array = array[0]
        array = array.permute(1, 2, 0).numpy()
    else:
        array = np.asarray(image)
    if array.dtype != np.uint8:
        array = np.clip(np.round(array.astype(np.float32)), 0, 255).astype(np.uint8)
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if array.ndim == 3:
        if array.shape[2] != 3:
            raise UserError(f"image must be (H,W), (H,W,3) or (3,H,W), got shape {array.shape}")
        array = cv2.cvtColor(np.ascontiguousarray(array), cv2.COLOR_RGB2GRAY)
    if array.ndim != 2:
        raise UserError(f"image must be (H,W), (H,W,3) or (3,H,W), got shape {array.shape}")
    return np.ascontiguousarray(array)


@dataclass
class PairResult:
    """Outcome of one classical two-view estimate."""

    T_c0_c1: np.ndarray
    ok: bool
    matches: int = 0
    inliers: int = 0
    reason: str = ""


@dataclass
class ClassicalVO:
    """Monocular two-view VO (ORB + essential matrix + `recoverPose`), streaming or on a whole sequence.

    Args:
        intrinsics: `fx, fy, cx, cy` of the images it will see (pixels).
        n_features: ORB features per image.
        ratio: Lowe's ratio-test threshold.
        ransac_threshold: RANSAC inlier threshold on the epipolar (Sampson) distance in pixels.
        min_inliers: fewer inliers than this (after `recoverPose`) = a failed pair.
        scale: scale policy for the unit-length steps (`unit` by default).
    """

    intrinsics: tuple[float, float, float, float]
    n_features: int = 3000
    ratio: float = 0.75
    ransac_threshold: float = 0.5
    min_inliers: int = 15
    scale: ScalePolicy | str | None = None
    failures: int = field(default=0, init=False)
    pairs: list[PairResult] = field(default_factory=list, init=False)

    def __post_init__(self):
        fx, fy, cx, cy = (float(v) for v in self.intrinsics)
        if fx <= 0 or fy <= 0:
            raise UserError(f"classical VO: focal lengths must be positive, got fx={fx}, fy={fy}")
        self.K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
        self.scale = parse_scale(self.scale) if self.scale is not None else UnitScale()
        self._orb = cv2.ORB_create(nfeatures=int(self.n_features))
        self._matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self.reset()

    def reset(self) -> None:
        """Forget the stream (the next `step` starts a new trajectory at the identity)."""
        self._previous = None  # (keypoints, descriptors)
        self._last_motion = np.eye(4)
        self._pose = np.eye(4)
        self._index = 0
        self.failures = 0
        self.pairs = []

    def _detect(self, gray: np.ndarray):
        keypoints, descriptors = self._orb.detectAndCompute(gray, None)
        return keypoints, descriptors

    def _match(self, first, second) -> tuple[np.ndarray, np.ndarray]:
        (kp0, des0), (kp1, des1) = first, second
        if des0 is None or des1 is None or len(kp0) < 2 or len(kp1) < 2:
            return np.zeros((0, 2)), np.zeros((0, 2))
        good = []
        for pair in self._matcher.knnMatch(des0, des1, k=2):
            if len(pair) == 2 and pair[0].distance < self.ratio * pair[1].distance:
                good.append(pair[0])
        pts0 = np.float64([kp0[m.queryIdx].pt for m in good]).reshape(-1, 2)
        pts1 = np.float64([kp1[m.trainIdx].pt for m in good]).reshape(-1, 2)
        return pts0, pts1

    def estimate_from_points(self, pts0: np.ndarray, pts1: np.ndarray) -> PairResult:
        """Two-view motion from matched pixels (N,2) of frame 0 and frame 1 -> `PairResult` (unit translation)."""
        matches = len(pts0)
        if matches < max(self.min_inliers, 5):
            return PairResult(self._last_motion.copy(), False, matches, 0, "too few matches")
        try:  # OpenCV asserts on degenerate input, e.g. no parallax at all (a camera standing still)
            E, mask = cv2.findEssentialMat(pts0, pts1, self.K, method=cv2.RANSAC, prob=0.999,
                                           threshold=self.ransac_threshold)
            if E is None or E.shape != (3, 3):  # several solutions stacked, or none: take the first if any
                if E is None or E.shape[0] < 3:
                    return PairResult(self._last_motion.copy(), False, matches, 0, "no essential matrix")
                E = E[:3]
            inliers, R, t, _ = cv2.recoverPose(E, pts0, pts1, self.K, mask=mask)
        except cv2.error:
            return PairResult(self._last_motion.copy(), False, matches, 0, "degenerate points (OpenCV refused them)")
        if inliers < self.min_inliers:
            return PairResult(self._last_motion.copy(), False, matches, int(inliers), "too few inliers")
        # recoverPose gives x1 = R x0 + t, i.e. T_c1_c0 = [R | t]; we want T_c0_c1 = inv(T_c1_c0).
        T_c1_c0 = np.eye(4)
        T_c1_c0[:3, :3], T_c1_c0[:3, 3] = R, np.asarray(t, dtype=np.float64).reshape(3)
        return PairResult(np.linalg.inv(T_c1_c0), True, matches, int(inliers))

    def estimate_pair(self, image0, image1) -> PairResult:
        """Two-view motion `T_c0_c1` (unit translation) between two images."""
        first = self._detect(to_gray_uint8(image0))
        second = self._detect(to_gray_uint8(image1))
        return self.estimate_from_points(*self._match(first, second))

    def step(self, image, timestamp: float | None = None) -> np.ndarray:
        """Feed the next frame; returns its pose `T_w_c` (4,4) (the identity for the first frame)."""
        features = self._detect(to_gray_uint8(image))
        if self._previous is not None:
            result = self.estimate_from_points(*self._match(self._previous, features))
            self.pairs.append(result)
            if not result.ok:
                self.failures += 1
            self._last_motion = result.T_c0_c1
            self._pose = self._pose @ self.scale.apply(self._index - 1, result.T_c0_c1)
        self._previous = features
        self._index += 1
        return self._pose.copy()

    def run(self, frames: Iterable) -> "object":
        """Whole sequence: `frames` yields `(timestamp, image)` -> `Trajectory`."""
        self.reset()
        timestamps, poses = [], []
        for timestamp, image in frames:
            poses.append(self.step(image, timestamp))
            timestamps.append(float(timestamp))
        if not poses:
            raise UserError("classical VO: the sequence has no frames")
        return Trajectory(np.asarray(timestamps, dtype=np.float64), np.stack(poses))
