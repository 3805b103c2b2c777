"""SEA-RAFT frame by frame (`encode_frame`, `pair_flow`): each frame's feature map is computed once and the
flows equal pairwise calls."""

from __future__ import annotations

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.flow import SEARAFT, FrameFeatures, encode_frame, pair_flow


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


def sequence_flows(net, frames: torch.Tensor, iters=None, intermediate=True) -> list:
    """Flows of the consecutive pairs of (N,3,H,W) frames, each frame encoded once."""
    encoded = [encode_frame(net, frame[None], iters) for frame in frames]
    return [pair_flow(net, a, b, iters, intermediate) for a, b in zip(encoded[:-1], encoded[1:])]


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


def test_batch_of_sequences_and_slices(model):
    frames = moving_frames(3, height=128, width=128, batch=2)  # (N, B=2, 3, H, W)
    with torch.no_grad():
        encoded = [encode_frame(model, frame, iters=2) for frame in frames]
        first = pair_flow(model, encoded[0], encoded[1], iters=2)
        second = pair_flow(model, encoded[1], encoded[2], iters=2)
        direct = model(frames[1], frames[2], iters=2)
        # one stream of the two: a slice of the batch
        one = pair_flow(model, encoded[1][1:2], encoded[2][1:2], iters=2)
        joined = FrameFeatures.cat([encoded[1][0:1], encoded[1][1:2]])
    assert first.flow.shape == (2, 2, 128, 128) and len(first.flows) == 3
    assert torch.equal(second.flow, direct.flow)
    torch.testing.assert_close(one.flow, direct.flow[1:2], atol=1e-3, rtol=1e-4)
    assert torch.equal(joined.image, encoded[1].image) and torch.equal(joined.features, encoded[1].features)


def test_pairs_reject_mismatched_frames(model):
    with torch.no_grad():
        small = encode_frame(model, torch.zeros(1, 3, 128, 128), iters=1)
        wide = encode_frame(model, torch.zeros(1, 3, 128, 136), iters=1)
        with pytest.raises(UserError, match="pair's frames differ"):
            pair_flow(model, small, wide, iters=1)
        with pytest.raises(UserError, match="encoded for 0 iterations"):
            pair_flow(model, small, encode_frame(model, torch.zeros(1, 3, 128, 128), iters=0), iters=1)
        with pytest.raises(UserError, match=r"\(B,3,H,W\)"):
            encode_frame(model, torch.zeros(3, 128, 128))
        with pytest.raises(UserError, match="sizes"):
            FrameFeatures.cat([small, wide])
