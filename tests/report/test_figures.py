"""Figures: trajectory plots, uncertainty plots, Fig. 9 rows (looked at: they are drawn and non-trivial)."""

from pathlib import Path

import numpy as np
import pytest
import torch

from cuvo.report.figures import (
    Fig9Row,
    fig9,
    pair_visuals,
    plot_trajectories,
    plot_uncertainty_map,
    plot_uncertainty_series,
    top_view_axes,
)
from cuvo.trajectory.io import read_kitti
from cuvo.vo.baselines import constant_velocity_trajectory

pytestmark = pytest.mark.usefixtures("one_thread")



SIZE = (288, 544)


def tiny_cuvo():
    """A CUVO with a small SEA-RAFT and decoder (as in tests/vo/test_runner.py)."""
    from cuvo.models.cuvo import CUVO, CUVOConfig
    from cuvo.models.flow import SEARAFT, SEARAFTConfig
    from cuvo.models.pose.config import PoseNetConfig

    torch.manual_seed(0)
    flow = SEARAFT(SEARAFTConfig(name="tiny", blocks_per_stage=(1, 1, 1), initial_dim=16, block_dims=(16, 24, 32),
                                 dim=32, radius=2, iters=2))
    pose = PoseNetConfig.for_variant("full", context_channels=32, decoder_channels=(32, 32, 16, 16, 8))
    return CUVO(CUVOConfig(variant="full", pose=pose, flow_iters=2), flow_net=flow).eval()


def _image(path):
    import matplotlib.image

    return matplotlib.image.imread(str(path))


def _not_blank(path, min_bytes=8000):
    assert Path(path).stat().st_size > min_bytes
    img = _image(path)
    assert img.std() > 0.01


@pytest.fixture(scope="module")
def gt(shared_dir):
    return read_kitti(shared_dir / "data" / "kitti_odom_06_clip" / "poses.txt")


def test_top_view_drops_the_vertical_axis(gt):
    assert top_view_axes(gt) == (0, 2)  # KITTI: y is down
    assert top_view_axes(constant_velocity_trajectory(np.arange(4.0))) == (0, 2)


def test_plot_trajectories_draws_ground_truth_and_estimates(gt, tmp_path):
    cv = constant_velocity_trajectory(gt.timestamps)
    path = plot_trajectories(tmp_path / "t.png", {"CV": cv, "GT copy": gt}, gt)
    _not_blank(path)
    _not_blank(plot_trajectories(tmp_path / "t2.png", {"CV": cv}))


def test_uncertainty_series(tmp_path):
    t = np.arange(1, 6) * 0.1
    values = np.column_stack([np.linspace(1, 2, 5)[:, None] * np.ones((5, 6)), np.linspace(2, 1, 5)])
    _not_blank(plot_uncertainty_series(tmp_path / "u.png", t, values))
    values[:, :6] = np.nan
    _not_blank(plot_uncertainty_series(tmp_path / "u2.png", t, values))


def test_pair_visuals_and_fig9(gt, tmp_path):
    rng = np.random.default_rng(0)
    image0 = rng.integers(0, 255, (SIZE[0], SIZE[1], 3), dtype=np.uint8)
    image1 = np.roll(image0, 3, axis=1)
    model = tiny_cuvo()
    v = pair_visuals(model, image0, image1, (300.0, 300.0, 271.5, 143.5), SIZE)
    assert v.features.shape == (32, SIZE[0] // 8, SIZE[1] // 8)  # firstconv output, 1/2 of the 1/4 pose input
    assert len(v.feature_channels) == 3 and v.source == "U^T,U^R"
    assert v.pose_uncertainty.shape == (SIZE[0] // 4, SIZE[1] // 4) and v.flow_uncertainty.shape == SIZE
    first = pair_visuals(model, image0, image1, (300.0, 300.0, 271.5, 143.5), SIZE, layer="firstconv.0")
    assert first.features.shape[0] == 32
    _not_blank(plot_uncertainty_map(tmp_path / "m.png", v, title="pair"))
    row = Fig9Row("kitti06", {"CV": constant_velocity_trajectory(gt.timestamps)}, gt, v)
    _not_blank(fig9(tmp_path / "fig9.png", [row, row]))
    assert _image(tmp_path / "fig9.png").shape[0] > _image(tmp_path / "m.png").shape[0]
