"""`RunFeed`: what reaches the viewer from a run, checked on a stand-in viewer (no browser, no viser)."""

from types import SimpleNamespace

import numpy as np
import torch

from cuvo.trajectory.trajectory import Trajectory
from cuvo.viz.feed import RunFeed


class _Viewer:
    image_width = 64

    def __init__(self):
        self.frames, self.ground_truth = [], None

    def set_ground_truth(self, positions):
        self.ground_truth = np.asarray(positions)

    def add_frame(self, index, T_w_c, **kw):
        self.frames.append({"index": index, "T_w_c": T_w_c, **kw})


class _Writer:
    def __init__(self):
        self.rows = []

    def write_frame(self, timestamp, T_w_c, pose_uncertainty=None, flow_uncertainty=None, first=False):
        self.rows.append((timestamp, first, flow_uncertainty))


def _pose(x):
    T = np.eye(4)
    T[0, 3] = x
    return T


def test_each_frame_gets_its_image_and_the_pair_that_ends_at_it():
    viewer, writer = _Viewer(), _Writer()
    gt = Trajectory(np.arange(6) * 0.1, np.stack([_pose(2.0 * i) for i in range(6)]))
    feed = RunFeed(viewer, ground_truth=gt)
    images = [np.full((20, 30), 10 * i, dtype=np.uint8) for i in range(4)]
    frames = feed.frames((0.1 * i + 0.001, image) for i, image in enumerate(images))  # 1 ms off the GT times
    tee = feed.writer(writer)
    # the runner's order with a batch of 3 pairs: read frames 0..3, one output for pairs 0..2, then 4 poses
    assert [item[1] is images[i] for i, item in enumerate(frames)] == [True] * 4
    flow = torch.arange(3.0).reshape(3, 1, 1, 1).expand(3, 2, 5, 7)
    feed.on_output(0, SimpleNamespace(flow=flow, uncertainty=10 + flow[:, :1]))
    tee.write_frame(0.001, _pose(0), first=True)
    for i in range(1, 4):
        tee.write_frame(0.1 * i + 0.001, _pose(i), np.full(6, 0.5), 0.25)
    assert [row[1] for row in writer.rows] == [True, False, False, False]
    assert [f["index"] for f in viewer.frames] == [0, 1, 2, 3]
    assert viewer.frames[0]["flow"] is None and viewer.frames[0]["uncertainty"] is None
    for k in (1, 2, 3):  # frame k shows pair k-1
        shown = viewer.frames[k]
        assert shown["flow"].shape == (2, 5, 7) and (shown["flow"] == k - 1).all()
        assert shown["uncertainty"].shape == (5, 7) and (shown["uncertainty"] == 10 + k - 1).all()
        assert shown["info"]["mean flow U"] == 0.25
        np.testing.assert_array_equal(shown["gt_position"], [2.0 * k, 0, 0])  # matched by time
        assert shown["image"].shape == (20, 30, 3) and (shown["image"] == 10 * k).all()
    np.testing.assert_array_equal(viewer.ground_truth[:, 0], 2.0 * np.arange(6))
    assert not feed._images and not feed._maps  # nothing kept after its frame


def test_frames_without_a_ground_truth_instant_get_none():
    viewer = _Viewer()
    gt = Trajectory(np.array([0.0, 1.0]), np.stack([_pose(0), _pose(1)]))
    feed = RunFeed(viewer, ground_truth=gt)
    feed.show(0.5, _pose(0))
    assert viewer.frames[0]["gt_position"] is None


def test_dataset_poses_are_used_by_frame_index():
    viewer = _Viewer()
    poses = np.stack([_pose(5.0 * i) for i in range(3)])
    feed = RunFeed(viewer, frame_poses=poses)
    for i in range(3):
        feed.show(100.0 + i, _pose(i))
    assert [f["gt_position"][0] for f in viewer.frames] == [0.0, 5.0, 10.0]
