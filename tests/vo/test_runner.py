"""VORunner: streaming vs sequence mode (feature reuse, batching) vs the model's own pairwise forward;
frame preparation; scale; incremental writing."""

import json

import numpy as np
import pytest
import torch

from cuvo.errors import UserError
from cuvo.vo.frames import paper_view, prepare_frame, unpack_frame
from cuvo.vo.runner import VORunner, check_network_size, pose_uncertainty
from cuvo.vo.writer import RunWriter

pytestmark = pytest.mark.usefixtures("one_thread")



SIZE = (288, 544)  # the smallest 4:7-ish input the full pose network takes (pose input 72x136)
K = (300.0, 300.0, 279.5, 149.5)


def tiny_cuvo(variant="full", seed=0):
    """A CUVO with a small SEA-RAFT (same code paths, a fraction of the cost) and a thin decoder."""
    from cuvo.models.cuvo import CUVO, CUVOConfig
    from cuvo.models.flow import SEARAFT, SEARAFTConfig
    from cuvo.models.pose.config import PoseNetConfig

    torch.manual_seed(seed)
    flow = SEARAFT(SEARAFTConfig(name="tiny", blocks_per_stage=(1, 1, 1), initial_dim=16, block_dims=(16, 24, 32),
                                 dim=32, radius=2, iters=2))
    pose = PoseNetConfig.for_variant(variant, context_channels=32, decoder_channels=(32, 32, 16, 16, 8))
    return CUVO(CUVOConfig(variant=variant, pose=pose, flow_iters=2), flow_net=flow).eval()


@pytest.fixture(scope="module")
def model():
    return tiny_cuvo()


@pytest.fixture(scope="module")
def frames():
    """4 frames of a textured plane moving towards the camera (300x560, a bit larger than the network input)."""
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (60, 112, 3), dtype=np.uint8)
    import cv2

    texture = cv2.resize(base, (1120, 600), interpolation=cv2.INTER_CUBIC)
    out = []
    for k in range(4):
        s = 1.0 + 0.03 * k
        crop = texture[int(300 - 150 / s):int(300 + 150 / s), int(560 - 280 / s):int(560 + 280 / s)]
        out.append(cv2.resize(crop, (560, 300), interpolation=cv2.INTER_LINEAR))
    return out


def test_sequence_mode_equals_streaming_and_pairwise_forward(model, frames):
    # batch 2 over 3 pairs: a full and a partial batch
    seq = VORunner(model, K, size=SIZE, batch_size=2, scale="raw").run([(0.1 * k, f) for k, f in enumerate(frames)])
    stream = VORunner(model, K, size=SIZE, scale="raw")
    poses = [stream.step(f, 0.1 * k) for k, f in enumerate(frames)]
    np.testing.assert_allclose(np.stack(poses), seq.trajectory.T_w_c, atol=1e-5)
    np.testing.assert_allclose(seq.trajectory.timestamps, 0.1 * np.arange(4))
    assert len(seq.pairs) == 3 and seq.frames == 4
    # pair 2 through the model's own forward
    a, k = prepare_frame(frames[2], K, SIZE, paper_view(SIZE))
    b, _ = prepare_frame(frames[3], K, SIZE, paper_view(SIZE))
    with torch.inference_mode():
        out = model(a[None], b[None], k[None].float())
    np.testing.assert_allclose(out.T_c0_c1[0].double().numpy(), seq.pairs[2].T_c0_c1, atol=1e-5)
    np.testing.assert_allclose(seq.pairs[2].flow_uncertainty, float(out.uncertainty.mean()), rtol=1e-4)
    assert seq.pose_uncertainty.shape == (3, 6) and np.isfinite(seq.pose_uncertainty).all()


def test_sequence_mode_encodes_each_frame_once(model, frames, monkeypatch):
    from cuvo.models.flow.accelerate import AcceleratedSEARAFT

    encoded = []
    original = AcceleratedSEARAFT.encode_features

    def counting(engine, prepared):  # the runner runs SEA-RAFT through the inference engine
        encoded.append(prepared.shape[0])
        return original(engine, prepared)

    monkeypatch.setattr(AcceleratedSEARAFT, "encode_features", counting)
    VORunner(model, K, size=SIZE, batch_size=2).run(frames[:3])
    assert sum(encoded) == 3  # N feature-encoder passes for N frames (not 2(N-1))
    encoded.clear()
    stream = VORunner(model, K, size=SIZE)
    for f in frames[:2]:
        stream.step(f)
    assert sum(encoded) == 2


def test_streaming_first_frame_is_identity_and_last_holds_the_pair(model, frames):
    runner = VORunner(model, K, size=SIZE, scale="unit")
    np.testing.assert_array_equal(runner.step(frames[0], 3.0), np.eye(4))
    assert runner.last is None
    T = runner.step(frames[1], 3.1)
    assert runner.last.index == 0 and runner.last.timestamp == pytest.approx(3.1)
    np.testing.assert_allclose(np.linalg.norm(T[:3, 3]), 1.0)  # unit step from the origin
    runner.reset()
    assert runner.frames_seen == 0 and runner.last is None


def test_ground_truth_scale_gives_ground_truth_step_lengths(model, frames):
    gt = np.stack([np.eye(4)] * 3)
    gt[:, 2, 3] = [0.0, 0.5, 1.5]
    result = VORunner(model, K, size=SIZE, scale="gt", ground_truth=gt, batch_size=2).run(frames[:3])
    steps = np.linalg.norm(np.diff(result.trajectory.positions, axis=0), axis=1)
    np.testing.assert_allclose(steps, [0.5, 1.0], rtol=1e-6)


def test_run_writes_each_frame_and_an_interruption_keeps_them(model, frames, tmp_path):
    def frames_then_crash():
        for k, f in enumerate(frames):
            if k == 3:
                raise KeyboardInterrupt
            yield float(k), f

    runner = VORunner(model, K, size=SIZE, batch_size=1)
    with pytest.raises(KeyboardInterrupt):
        with RunWriter(tmp_path) as writer:
            runner.run(frames_then_crash(), writer=writer)
    from cuvo.trajectory.io import read_tum

    assert len(read_tum(tmp_path / "trajectory.txt")) == 3
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["complete"] is False and meta["frames"] == 3
    assert len((tmp_path / "uncertainty.txt").read_text().strip().splitlines()) == 1 + 2


def test_max_frames_and_frames_with_their_own_intrinsics(model, frames):
    runner = VORunner(model, size=SIZE, batch_size=4)
    result = runner.run([(float(k), f, K) for k, f in enumerate(frames)], max_frames=2)
    assert len(result.trajectory) == 2
    with pytest.raises(UserError, match="intrinsics"):
        VORunner(model, size=SIZE).step(frames[0])


def test_baseline_variant_has_no_pose_uncertainty(frames):
    model = tiny_cuvo("baseline")
    result = VORunner(model, K, size=SIZE).run(frames[:2])
    assert result.pairs[0].pose_uncertainty is None
    assert np.isnan(result.pose_uncertainty).all() and np.isfinite(result.flow_uncertainty).all()


def test_prepare_frame_matches_the_dataset_preprocessing():
    """Same crop geometry and intrinsics as cuvo.data.preprocess.to_network (TartanVO's CropCenter)."""
    from cuvo.data.preprocess import to_network
    from cuvo.data.sample import PairSample

    rng = np.random.default_rng(3)
    for h, w in ((370, 1226), (480, 640), (600, 900)):
        image = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
        intr = (w * 0.6, w * 0.62, w / 2 + 3.3, h / 2 - 2.1)
        tensor, k = prepare_frame(image, intr, (448, 640))
        assert tuple(tensor.shape) == (3, 448, 640) and tensor.dtype == torch.float32
        t = torch.from_numpy(image).permute(2, 0, 1).float()
        sample = to_network(PairSample(t, t, torch.tensor(intr, dtype=torch.float64), torch.eye(4, dtype=torch.float64)))
        np.testing.assert_allclose(k.numpy(), sample.intrinsics.numpy(), atol=1e-9)
        np.testing.assert_allclose(tensor.numpy(), sample.image0.numpy(), atol=1.0)  # cv2 vs torch bilinear


def test_prepare_frame_accepts_gray_and_tensors():
    gray = np.full((500, 700), 7, np.uint8)
    a, _ = prepare_frame(gray, K, SIZE)
    b, _ = prepare_frame(torch.full((3, 500, 700), 7.0), K, SIZE)
    assert a.shape == b.shape == (3, *SIZE) and float(a.max()) == float(b.min()) == 7.0
    with pytest.raises(UserError, match="frame must be"):
        prepare_frame(np.zeros((4, 4, 4)), K, SIZE)


def test_unpack_frame_forms():
    class Item:
        image, timestamp = "img", 2.5

    assert unpack_frame((1.0, "x"), 7) == (1.0, "x", None)
    assert unpack_frame((1.0, "x", K), 7) == (1.0, "x", K)
    assert unpack_frame("x", 7) == (7.0, "x", None)
    assert unpack_frame(Item(), 0) == (2.5, "img", None)


def test_network_size_is_checked(model):
    check_network_size(model, (448, 640))
    for bad, why in (((450, 640), "multiple of 4"), ((224, 320), "pose input"), ((448, 656), "multiples of 32")):
        with pytest.raises(UserError, match=why):
            check_network_size(model, bad)
    with pytest.raises(UserError, match="batch size"):
        VORunner(model, K, size=SIZE, batch_size=0)


def test_pose_uncertainty_is_the_weighted_selected_minimum():
    class Out:
        pass

    out = Out()
    u = torch.rand(1, 3, 16, 16) + 0.5
    out.uncertainty_T, out.uncertainty_R = u, 2 * u
    w = torch.softmax(torch.randn(1, 6, 4), dim=-1).reshape(1, 6, 2, 2)
    out.patch_weights = w
    got = pose_uncertainty(out, 8)
    u_min = torch.cat([u, 2 * u], 1).reshape(1, 6, 2, 8, 2, 8).amin(dim=(3, 5))
    torch.testing.assert_close(got, (w * u_min).flatten(2).sum(-1))


def test_paper_view_keeps_the_papers_field_of_view():
    assert paper_view((448, 640)) == (448, 640) and paper_view((480, 752)) == (480, 752)
    assert paper_view((112, 160)) == (448, 640) and paper_view((224, 320)) == (448, 640)


@pytest.mark.parametrize("shape,size", [((376, 1241), (112, 160)), ((480, 640), (112, 160)), ((300, 400), (224, 320))])
def test_prepare_frame_with_a_view_moves_the_intrinsics_with_the_pixels(shape, size):
    """A Gaussian blob at the projection of a 3D point lands, after crop + upscale + resize, at that point's
    projection under the returned intrinsics (centroid within 0.05 px of the output grid)."""
    h, w = shape
    fx, fy, cx, cy = 0.58 * w, 0.6 * w, w / 2 + 4.2, h / 2 - 3.1
    point = np.array([0.07, -0.05, 1.0])  # near the centre: inside every crop
    u0, v0 = fx * point[0] / point[2] + cx, fy * point[1] / point[2] + cy
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    sigma = 0.02 * w
    image = 255 * np.exp(-((uu - u0) ** 2 + (vv - v0) ** 2) / (2 * sigma ** 2))
    tensor, k = prepare_frame(image.astype(np.float32), (fx, fy, cx, cy), size, paper_view(size))
    out = tensor[0].double().numpy()
    assert out.shape == size
    yy, xx = np.mgrid[0:size[0], 0:size[1]]
    u1, v1 = (out * xx).sum() / out.sum(), (out * yy).sum() / out.sum()
    fx1, fy1, cx1, cy1 = k.numpy()
    assert u1 == pytest.approx(fx1 * point[0] + cx1, abs=0.05)
    assert v1 == pytest.approx(fy1 * point[1] + cy1, abs=0.05)
    view = paper_view(size)  # the same field of view as the view window, whatever the output size
    assert fx1 * view[1] / size[1] == pytest.approx(prepare_frame(image.astype(np.float32), (fx, fy, cx, cy), view)[1][0].item(), rel=1e-9)


def test_runner_refuses_a_view_smaller_than_the_network(model):
    with pytest.raises(UserError, match="crop window 200x300 is smaller"):
        VORunner(model, K, size=SIZE, view=(200, 300))
