"""Sequence mode: each frame's feature map is computed once and the flows equal pairwise calls."""

from __future__ import annotations

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.flow import SEARAFT, StreamingFlow, sequence_flows


pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def model(shared_dir):
    ref = torch.load(shared_dir / "reference" / "searaft_S_ref.pt", weights_only=True)
    state_dict = dict(ref["state_dict"])
    state_dict.update(ref["perturbed"]["overrides"])
    net = SEARAFT("S")
    net.load_state_dict(state_dict)
    return net.eval()


def moving_frames(count: int, height: int = 123, width: int = 154, batch: int = 1) -> torch.Tensor:
    """(count, batch, 3, H, W) crops of a smooth random canvas, moving (+3, +2) px per frame."""
    generator = torch.Generator().manual_seed(7)
    canvas = torch.rand(batch, 3, height // 8 + 8, width // 8 + 8, generator=generator)
    canvas = torch.nn.functional.interpolate(canvas, scale_factor=8, mode="bicubic", align_corners=False)
    canvas = (canvas.clamp(0, 1) * 255).round()
    return torch.stack([canvas[:, :, 2 * i : 2 * i + height, 3 * i : 3 * i + width] for i in range(count)])


def count_calls(module: torch.nn.Module) -> list:
    calls = []
    module.register_forward_hook(lambda mod, inputs, output: calls.append(inputs[0].shape))
    return calls


def test_sequence_mode_reuses_features_and_equals_pairwise(model):
    frames = moving_frames(4)[:, 0]  # (N, 3, H, W), padded to 128x160 inside
    fnet_calls = count_calls(model.fnet)
    cnet_calls = count_calls(model.cnet)
    with torch.no_grad():
        pairwise = [model(frames[i : i + 1], frames[i + 1 : i + 2]) for i in range(3)]
        pairwise_fnet, pairwise_cnet = len(fnet_calls), len(cnet_calls)
        sequence = sequence_flows(model, frames)
    assert (pairwise_fnet, pairwise_cnet) == (6, 3)
    assert len(fnet_calls) - pairwise_fnet == 4  # N frames -> N feature-encoder passes, not 2(N-1) = 6
    assert len(cnet_calls) - pairwise_cnet == 3
    assert len(sequence) == 3
    for ours, theirs in zip(sequence, pairwise, strict=True):
        assert torch.equal(ours.flow, theirs.flow)
        assert all(torch.equal(a, b) for a, b in zip(ours.flows, theirs.flows, strict=True))
        assert all(torch.equal(a, b) for a, b in zip(ours.infos, theirs.infos, strict=True))
        assert torch.equal(ours.hidden, theirs.hidden) and torch.equal(ours.context, theirs.context)
    # non-trivial outputs (the perturbed weights give flows of several px), so equality means something
    assert pairwise[0].flow.abs().max() > 1.0
    with torch.no_grad():  # final-only upsampling (the runner's mode): the same final outputs
        final_only = sequence_flows(model, frames, intermediate=False)
    for ours, theirs in zip(final_only, pairwise, strict=True):
        assert len(ours.flows) == 1 and torch.equal(ours.flow, theirs.flow)
        assert torch.equal(ours.infos[-1], theirs.infos[-1]) and torch.equal(ours.hidden, theirs.hidden)


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_sequence_mode_through_the_engine_equals_its_pairwise_calls(model, precision):
    from cuvo.models.flow.accelerate import accelerate

    engine = accelerate(model, precision, enabled=True, emulate=True)
    frames = moving_frames(3)[:, 0]
    with torch.no_grad():
        pairwise = [engine(frames[i : i + 1], frames[i + 1 : i + 2], intermediate=False) for i in range(2)]
        sequence = sequence_flows(engine, frames, intermediate=False)
        plain = model(frames[0:1], frames[1:2], intermediate=False)
    for ours, theirs in zip(sequence, pairwise, strict=True):
        assert torch.equal(ours.flow, theirs.flow) and torch.equal(ours.hidden, theirs.hidden)
    tolerance = 1e-4 if precision == "fp32" else 0.5  # bf16: within its rounding of a several-px flow
    assert float((pairwise[0].flow - plain.flow).abs().max()) <= tolerance * float(plain.flow.abs().max())


def test_streaming_batch_of_sequences_and_reset(model):
    frames = moving_frames(3, height=128, width=128, batch=2)  # (N, B=2, 3, H, W)
    stream = StreamingFlow(model, iters=2)
    with torch.no_grad():
        assert stream.push(frames[0]) is None
        first = stream.push(frames[1])
        second = stream.push(frames[2])
        direct = model(frames[1], frames[2], iters=2)
        stream.reset()
        assert stream.push(frames[2]) is None
    assert first.flow.shape == (2, 2, 128, 128) and len(first.flows) == 3
    assert torch.equal(second.flow, direct.flow)


def test_streaming_rejects_frame_size_change(model):
    stream = StreamingFlow(model, iters=1)
    with torch.no_grad():
        stream.push(torch.zeros(1, 3, 128, 128))
        with pytest.raises(UserError, match="differs from the first frame"):
            stream.push(torch.zeros(1, 3, 128, 136))
        with pytest.raises(UserError, match=r"\(B,3,H,W\)"):
            stream.push(torch.zeros(3, 128, 128))
