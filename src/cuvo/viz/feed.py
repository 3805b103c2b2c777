"""`RunFeed`: feeds a `LiveViewer` from `VORunner.run` without the runner knowing about it.

Three taps, in the order the runner uses them:
- `frames(iterable)` wraps the frame source and keeps a small copy of each image until its pose is out;
- `on_output(first_pair_index, output)` (the runner's per-batch hook) keeps each pair's flow and uncertainty;
- `writer(run_writer)` wraps the run's writer: every pose written is also shown, with the pair (k-1, k) that
  ends at frame k, that frame's image and its ground-truth position.
At most a batch of images and maps is held at a time.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from cuvo.viz import scene
from cuvo.vo.frames import unpack_frame

GT_TIME_TOLERANCE = 0.02
"""Seconds between a frame's time and the nearest ground-truth time for them to count as one instant (TUM's
association default)."""


class RunFeed:
    """Glue between a run and a `cuvo.viz.viewer.LiveViewer`.

    Args:
        viewer: the viewer.
        ground_truth: a `cuvo.trajectory.Trajectory` (drawn whole; frames matched to it by time), or None.
        frame_poses: (N,4,4) ground truth by frame index (a dataset's own poses), preferred over time matching.
    """

    def __init__(self, viewer, ground_truth=None, frame_poses: np.ndarray | None = None):
        self.viewer = viewer
        self._images: dict[int, np.ndarray] = {}
        self._maps: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._shown = 0
        self._frame_poses = None if frame_poses is None else np.asarray(frame_poses, dtype=np.float64)
        self._gt = ground_truth
        if self._frame_poses is not None:
            viewer.set_ground_truth(self._frame_poses[:, :3, 3])
        elif ground_truth is not None:
            viewer.set_ground_truth(np.asarray(ground_truth.positions))

    # -- taps ------------------------------------------------------------------------------------------

    def frames(self, frames):
        """Yields the items of `frames` unchanged, keeping a browser-sized copy of each image."""
        for index, item in enumerate(frames):
            _, image, _ = unpack_frame(item, index)
            self._images[index] = scene.to_rgb_uint8(image, self.viewer.image_width)
            yield item

    def on_output(self, first_pair_index: int, output) -> None:
        """Keeps flow (2,H,W) and uncertainty (H,W) of each pair of a batch (`CUVOOutput`, B pairs); an
        all-NaN uncertainty (DIS flow gives none) is kept as None, so no U panel is drawn for it."""
        flow = output.flow.detach().float().cpu().numpy()
        uncertainty = output.uncertainty.detach().float().cpu().numpy()[:, 0]
        for b in range(flow.shape[0]):
            u = uncertainty[b] if np.isfinite(uncertainty[b]).any() else None
            self._maps[first_pair_index + b] = (flow[b], u)

    def writer(self, run_writer=None) -> "_TeeWriter":
        """`run_writer` (or None: no files) with every `write_frame` also shown in the viewer."""
        return _TeeWriter(run_writer, self)

    def show(self, timestamp: float, T_w_c: np.ndarray, pose_uncertainty=None, flow_uncertainty=None) -> None:
        """Frame number `self.frames` is out: show its pose with what the taps kept for it."""
        index = self._shown
        flow, uncertainty = self._maps.pop(index - 1, (None, None))
        info = {}
        if flow_uncertainty is not None and np.isfinite(flow_uncertainty):
            info["mean flow U"] = float(flow_uncertainty)
        if pose_uncertainty is not None and np.isfinite(pose_uncertainty).all():
            u = np.asarray(pose_uncertainty, dtype=np.float64)
            info["pose U (t, r)"] = f"{u[:3].mean():.4g}, {u[3:].mean():.4g}"
        self.viewer.add_frame(index, T_w_c, timestamp=timestamp, image=self._images.pop(index, None), flow=flow,
                              uncertainty=uncertainty, gt_position=self._gt_position(index, timestamp), info=info)
        self._shown += 1

    def _gt_position(self, index: int, timestamp: float) -> np.ndarray | None:
        if self._frame_poses is not None:
            return self._frame_poses[index, :3, 3] if index < len(self._frame_poses) else None
        if self._gt is None:
            return None
        times = np.asarray(self._gt.timestamps)
        after = int(np.searchsorted(times, timestamp))
        nearest = min((j for j in (after - 1, after) if 0 <= j < len(times)), key=lambda j: abs(times[j] - timestamp))
        if abs(times[nearest] - timestamp) > GT_TIME_TOLERANCE:
            return None
        return np.asarray(self._gt.positions)[nearest]

    @property
    def frames_shown(self) -> int:
        return self._shown

    # -- end -------------------------------------------------------------------------------------------

    def close(self, wait: bool = False):
        """With `wait`, serve until Ctrl+C; then write the recording and stop the viewer (returns its path)."""
        if wait:
            print(f"run done; viewer still at {self.viewer.url} (Ctrl+C to stop)", file=sys.stderr, flush=True)
            try:
                while True:
                    time.sleep(0.5)
            except KeyboardInterrupt:
                pass
        return self.viewer.close()


class _TeeWriter:
    """A run writer that also shows each frame (the runner only calls `write_frame`)."""

    def __init__(self, run_writer, feed: RunFeed):
        self._writer = run_writer
        self._feed = feed

    def write_frame(self, timestamp, T_w_c, pose_uncertainty=None, flow_uncertainty=None, first: bool = False):
        if self._writer is not None:  # a run shown without files
            self._writer.write_frame(timestamp, T_w_c, pose_uncertainty, flow_uncertainty, first=first)
        self._feed.show(timestamp, T_w_c, None if first else pose_uncertainty, None if first else flow_uncertainty)
