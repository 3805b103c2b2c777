"""`VORunner(flow="dis")` on a rendered sequence with exact ground truth: each pair's motion is the pose
network on OpenCV's DIS flow of the runner's prepared frames (stage 1's inputs: no C, constant U), SEA-RAFT is
never called, the uncertainties are NaN, and `refine` fits the DIS flow with uniform weights."""

import numpy as np
import pytest
import torch

from cuvo.errors import UserError
from cuvo.experiments.error_sources import pose_on_flow
from cuvo.synthetic import SynthConfig, render_sequence
from cuvo.vo.dis import dis_flow
from cuvo.vo.frames import prepare_frame
from cuvo.vo.refine import RefineConfig, refine_motions
from cuvo.vo.runner import VORunner
from cuvo.vo.writer import RunWriter, read_uncertainty
from cuvo.weights.checkpoint import load_cuvo

pytestmark = pytest.mark.usefixtures("one_thread")

H, W = 112, 160  # the bundled model's network size; frames are rendered at it (view = size: no resize)


def _searaft_called(*args, **kwargs):
    raise AssertionError("SEA-RAFT was called")


@pytest.fixture(scope="module")
def sequence():
    config = SynthConfig(frames=6, seed=5004, style="driving", width=W, height=H, fx=80.0, fy=80.0, cx=80.0,
                         cy=56.0, moving_objects=0)
    return render_sequence(config)


@pytest.fixture(scope="module")
def model():
    """The bundled model (the full variant: the +U selection runs on the constant U) whose SEA-RAFT, and every
    model method that reaches it, fails when called."""
    model = load_cuvo("cuvo_synthetic")
    model.flow_net.forward = _searaft_called
    model.encode = model.pair = model.flow = _searaft_called
    return model


def _frames(seq):
    return list(zip(seq.timestamps, seq.images))


def _expected(model, seq, preset="ultrafast"):
    """(N-1,4,4) motions of the pose network on the DIS flow of the prepared frames, and the flows and
    intrinsics, computed outside the runner (`cuvo.experiments.error_sources.pose_on_flow`)."""
    prepared = [prepare_frame(image, seq.intrinsics, (H, W), (H, W)) for image in seq.images]
    flows = torch.stack([torch.from_numpy(dis_flow(prepared[i][0], prepared[i + 1][0], preset)).permute(2, 0, 1)
                         for i in range(len(prepared) - 1)])
    intrinsics = torch.stack([k for _, k in prepared[:-1]])
    return pose_on_flow(model, flows, intrinsics), flows, intrinsics


@pytest.mark.parametrize("batch_size", [1, 3])
def test_dis_runner_is_the_pose_network_on_dis_flow(model, sequence, batch_size):
    assert model.config.variant == "full"
    result = VORunner(model, sequence.intrinsics, view=(H, W), precision="fp32", scale="raw", flow="dis",
                      batch_size=batch_size).run(_frames(sequence))
    expected, _, _ = _expected(model, sequence)
    assert result.motions.shape == (len(sequence) - 1, 4, 4)
    np.testing.assert_allclose(result.motions, expected, atol=1e-6)
    # raw scale: the trajectory chains exactly these motions
    chain = np.eye(4)
    for T in expected:
        chain = chain @ T
    np.testing.assert_allclose(result.trajectory.T_w_c[-1], chain, atol=1e-6)


def test_dis_streaming_equals_sequence_mode(model, sequence):
    runner = VORunner(model, sequence.intrinsics, view=(H, W), precision="fp32", scale="raw", flow="dis")
    poses = [runner.step(image, t) for t, image in _frames(sequence)]
    result = VORunner(model, sequence.intrinsics, view=(H, W), precision="fp32", scale="raw", flow="dis",
                      batch_size=2).run(_frames(sequence))
    np.testing.assert_allclose(np.stack(poses), result.trajectory.T_w_c, atol=1e-6)
    assert np.isnan(runner.last.flow_uncertainty) and runner.last.pose_uncertainty is None


def test_dis_preset_is_used(model, sequence):
    fast = VORunner(model, sequence.intrinsics, view=(H, W), precision="fp32", flow="dis",
                    dis_preset="medium").run(_frames(sequence))
    expected, _, _ = _expected(model, sequence, "medium")
    np.testing.assert_allclose(fast.motions, expected, atol=1e-6)
    ultrafast, _, _ = _expected(model, sequence, "ultrafast")
    assert np.abs(expected - ultrafast).max() > 1e-4  # the presets give different flow, so the test can fail


def test_dis_uncertainties_are_nan_in_the_result_and_the_file(model, sequence, tmp_path):
    runner = VORunner(model, sequence.intrinsics, view=(H, W), precision="fp32", flow="dis")
    outputs = []
    with RunWriter(tmp_path) as writer:
        result = runner.run(_frames(sequence), writer=writer, on_output=lambda i, out: outputs.append(out))
    assert np.isnan(result.flow_uncertainty).all() and np.isnan(result.pose_uncertainty).all()
    t, values = read_uncertainty(tmp_path / "uncertainty.txt")
    assert len(t) == len(sequence) - 1 and np.isnan(values).all()
    # the batch output carries DIS's flow, no context and a NaN U map
    out = outputs[0]
    assert out.context is None and torch.isnan(out.uncertainty).all() and out.flow.shape == (1, 2, H, W)


def test_dis_refine_fits_the_dis_flow_with_uniform_weights(model, sequence):
    refined = VORunner(model, sequence.intrinsics, view=(H, W), precision="fp32", flow="dis",
                       refine=True).run(_frames(sequence))
    start, flows, intrinsics = _expected(model, sequence)
    expected = refine_motions(torch.from_numpy(start), flows, intrinsics, None, RefineConfig()).numpy()
    np.testing.assert_allclose(refined.motions, expected, atol=1e-6)
    assert np.abs(expected - start).max() > 1e-4  # the fit moved the network's motions


def test_model_flow_still_calls_searaft(model, sequence):
    with pytest.raises(AssertionError, match="SEA-RAFT was called"):
        VORunner(model, sequence.intrinsics, view=(H, W), precision="fp32").run(_frames(sequence)[:2])


@pytest.mark.parametrize("options, message", [({"flow": "raft"}, "unknown flow source 'raft'"),
                                              ({"flow": "dis", "dis_preset": "slow"}, "unknown DIS preset 'slow'")])
def test_bad_flow_options_are_refused(model, options, message):
    with pytest.raises(UserError, match=message):
        VORunner(model, (80.0, 80.0, 80.0, 56.0), **options)


class RecordingViewer:
    """Stands in for `cuvo.viz.viewer.LiveViewer`: keeps what `RunFeed` shows."""

    image_width = 160

    def __init__(self):
        self.frames = []

    def add_frame(self, index, T_w_c, **shown):
        self.frames.append(shown)


def test_the_live_viewer_gets_no_uncertainty_from_dis(model, sequence):
    from cuvo.viz.feed import RunFeed

    viewer = RecordingViewer()
    feed = RunFeed(viewer)
    runner = VORunner(model, sequence.intrinsics, view=(H, W), precision="fp32", flow="dis")
    runner.run(feed.frames(_frames(sequence)), writer=feed.writer(), on_output=feed.on_output)
    pairs = viewer.frames[1:]
    assert len(pairs) == len(sequence) - 1
    for shown in pairs:
        assert shown["flow"].shape == (2, H, W) and np.isfinite(shown["flow"]).all()
        assert shown["uncertainty"] is None and "mean flow U" not in shown["info"]


@pytest.mark.slow  # 24 rendered frames: about 10 s of CPU, 30 s on a busy machine
def test_bundled_pose_network_on_dis_flow_beats_constant_velocity_on_a_rendered_turn():
    """Held-out world 5005 (24 frames with a turn; no training used it), TartanVO's protocol (steps rescaled to
    the ground-truth lengths). Measured with the bundled model: DIS 0.070 m, constant velocity 0.096 m."""
    from cuvo.experiments.baselines import evaluate_methods, render_clip
    from cuvo.vo.baselines import constant_velocity_trajectory

    clip = render_clip(5005, frames=24, size=(224, 320))
    dis = VORunner(load_cuvo("cuvo_synthetic"), clip.intrinsics, precision="fp32", flow="dis").run(
        zip(clip.timestamps, clip.frames)).trajectory
    table = evaluate_methods({"dis": (dis, 0.0), "cv": (constant_velocity_trajectory(clip.timestamps), 0.0)},
                             clip.gt)
    ate = {name: row["tartanvo+gt-scale"]["ate_rmse"] for name, row in table.items()}
    assert ate["dis"] < ate["cv"], ate
