"""The runner's options through the pair API: bf16 (emulated) and channels-last give what the model gives for
the same pair with the same options, and sequence mode (batched pairs, reused encodings) equals streaming."""

import numpy as np
import pytest
import torch

from cuvo.models.flow.accelerate import accelerate
from cuvo.models.flow.accelerate.precision import Precision
from cuvo.models.pose.encoding import encoding_to_motion
from cuvo.vo.frames import paper_view, prepare_frame
from cuvo.vo.runner import VORunner

pytestmark = pytest.mark.usefixtures("one_thread")

SIZE = (288, 544)
K = (300.0, 300.0, 279.5, 149.5)


@pytest.fixture(scope="module")
def frames():
    """4 frames of a smooth random canvas moving (+2, +3) px per frame, a bit larger than the network input."""
    gen = torch.Generator().manual_seed(0)
    coarse = torch.rand(1, 3, 24, 40, generator=gen)
    canvas = torch.nn.functional.interpolate(coarse, size=(320, 600), mode="bilinear", align_corners=False) * 255
    crops = [canvas[0, :, 2 * k:2 * k + 300, 3 * k:3 * k + 560] for k in range(4)]
    return [c.permute(1, 2, 0).round().to(torch.uint8).numpy() for c in crops]


def engine_pair_motion(model, frames, index, precision, emulate):
    """T_c0_c1 of pair (index, index+1) by SEA-RAFT's engine on the image pair and the pose half, float64."""
    a, k = prepare_frame(frames[index], K, SIZE, paper_view(SIZE))
    b, _ = prepare_frame(frames[index + 1], K, SIZE, paper_view(SIZE))
    with torch.inference_mode():
        flow = accelerate(model.flow_net, precision, emulate=emulate)(a[None], b[None], iters=2, intermediate=False)
        out = model.pose_from_flow(flow, k[None], precision)
    return encoding_to_motion(out.pose.double()).numpy()[0]


def test_emulated_bf16_runner_is_the_engine_pair_by_pair(frames, tiny_cuvo):
    model = tiny_cuvo()
    runner = VORunner(model, K, size=SIZE, scale="raw", precision=Precision("bf16", emulate=True), batch_size=1)
    assert runner.precision == Precision("bf16", emulate=True)
    result = runner.run([(float(k), f) for k, f in enumerate(frames)])
    fp32 = VORunner(model, K, size=SIZE, scale="raw", precision="fp32", batch_size=1).run(
        [(float(k), f) for k, f in enumerate(frames)])
    for index in range(3):
        expected = engine_pair_motion(model, frames, index, "bf16", emulate=True)
        np.testing.assert_allclose(result.pairs[index].T_c0_c1, expected, atol=1e-6)
    # bf16 is really used: it moves the motions off fp32's, a little
    change = np.abs(result.motions - fp32.motions).max()
    assert 0 < change < 0.05


def test_channels_last_runner_equals_the_default_layout(frames, tiny_cuvo):
    items = [(float(k), f) for k, f in enumerate(frames)]
    default = VORunner(tiny_cuvo(), K, size=SIZE, scale="raw", precision="fp32", batch_size=2).run(items)
    runner = VORunner(tiny_cuvo(), K, size=SIZE, scale="raw", precision="fp32", batch_size=2, channels_last=True)
    result = runner.run(items)
    frame = runner.model.encode(torch.zeros(1, 3, *SIZE), channels_last=True)
    assert frame.image.is_contiguous(memory_format=torch.channels_last) and not frame.image.is_contiguous()
    np.testing.assert_allclose(result.motions, default.motions, atol=1e-5)
    assert np.abs(default.motions[:, :3, 3]).max() > 1e-3  # non-trivial motions
