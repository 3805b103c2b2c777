"""The Middlebury colour-wheel flow visualisation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cuvo.data.flow_io import read_flow
from cuvo.errors import UserError
from cuvo.flow_viz import flow_to_rgb, make_colorwheel


def test_colorwheel_segments():
    wheel = make_colorwheel()
    assert wheel.shape == (55, 3)
    assert np.array_equal(wheel[0], [255, 0, 0])  # red
    assert np.array_equal(wheel[15], [255, 255, 0])  # yellow
    assert np.array_equal(wheel[21], [0, 255, 0])  # green
    assert np.array_equal(wheel[25], [0, 255, 255])  # cyan
    assert np.array_equal(wheel[36], [0, 0, 255])  # blue
    assert np.array_equal(wheel[49], [255, 0, 255])  # magenta
    assert np.array_equal(wheel[54], [255, 0, 43])


def test_directions_magnitude_and_invalid():
    flow = np.zeros((2, 1, 7), np.float32)
    flow[:, 0, 1] = (1, 0)  # right
    flow[:, 0, 2] = (0, 1)  # down
    flow[:, 0, 3] = (-1, 0)  # left
    flow[:, 0, 4] = (0, -1)  # up
    flow[:, 0, 5] = (0.5, 0)  # half magnitude: half saturated
    flow[:, 0, 6] = (1e10, 0)  # unknown
    rgb = flow_to_rgb(flow)
    assert rgb.dtype == np.uint8 and rgb.shape == (1, 7, 3)
    assert rgb[0, 0].tolist() == [255, 255, 255]  # zero flow is white
    assert rgb[0, 1].tolist() == [255, 0, 0]
    assert rgb[0, 2].tolist() == [255, 229, 0]
    assert rgb[0, 3].tolist() == [0, 209, 255]
    assert rgb[0, 4].tolist() == [88, 0, 255]
    assert rgb[0, 5].tolist() == [255, 127, 127]
    assert rgb[0, 6].tolist() == [0, 0, 0]
    darkened = flow_to_rgb(flow[:, :, :2], max_flow=0.5)  # beyond max_flow: 75 % of the wheel colour
    assert darkened[0, 1].tolist() == [191, 0, 0]
    with pytest.raises(UserError, match=r"\(2,H,W\)"):
        flow_to_rgb(np.zeros((4, 4, 2)))


def test_middlebury_ground_truth_image(shared_dir):
    flow, valid = read_flow(shared_dir / "data" / "middlebury_flow_other" / "RubberWhale" / "flow10.flo")
    rgb = flow_to_rgb(torch.from_numpy(flow), valid=torch.from_numpy(valid))
    assert rgb.shape == (388, 584, 3)
    assert np.all(rgb[~valid] == 0)
    saturation = 255 - rgb[valid].min(axis=1).astype(int)  # white = no motion
    assert saturation.max() >= 250  # the fastest pixel is fully saturated
    assert len(np.unique(rgb[valid].reshape(-1, 3), axis=0)) > 1000
