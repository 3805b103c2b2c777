"""Winograd F(4x4, 3x3) convolutions (`cuvo.models.flow.accelerate.winograd`): the transforms are exact in exact
arithmetic, the float32 path equals `F.conv2d` up to rounding, it runs where it should inside the engine, and
its transformed weights are cached and rebuilt like the other derived weights."""

from fractions import Fraction

import pytest
import torch
import torch.nn.functional as F

from cuvo.models.flow import SEARAFT
from cuvo.models.flow.accelerate import accelerate
from cuvo.models.flow.accelerate import kernels as conv_module
from cuvo.models.flow.accelerate import winograd
from cuvo.models.flow.accelerate.winograd import (conv3x3_winograd, direct_convolutions, transform_weight, winograd_applies,
                                       winograd_matrices)

CL = torch.channels_last
@pytest.fixture(autouse=True)
def winograd_on(monkeypatch):
    """The path is tested on every CPU, whether or not `winograd_applies` picks it there by default."""
    monkeypatch.setattr(winograd, "FASTER_ON_THIS_CPU", True)


LAVIN_POINTS = (Fraction(0), Fraction(1), Fraction(-1), Fraction(2), Fraction(-2))


def _randn(*shape, seed=0, dtype=torch.float32):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed), dtype=dtype)


@pytest.mark.parametrize("points", [winograd.POINTS, LAVIN_POINTS], ids=["half-points", "lavin"])
def test_matrices_give_the_one_dimensional_correlation(points):
    BT, G, AT = winograd_matrices(points)
    assert BT.shape == (6, 6) and G.shape == (6, 3) and AT.shape == (4, 6)
    data, taps = _randn(50, 6, dtype=torch.float64), _randn(50, 3, seed=1, dtype=torch.float64)
    ours = ((taps @ G.T) * (data @ BT.T)) @ AT.T
    direct = torch.stack([sum(data[:, i + k] * taps[:, k] for k in range(3)) for i in range(4)], dim=1)
    assert torch.allclose(ours, direct, rtol=0, atol=1e-12)


def test_matrices_refuse_repeated_points():
    with pytest.raises(ValueError, match="distinct"):
        winograd_matrices((Fraction(0), Fraction(1), Fraction(1), Fraction(2), Fraction(-2)))


@pytest.mark.parametrize("batch, channels, out_channels, height, width", [
    (1, 128, 128, 16, 20),  # whole tiles
    (2, 128, 136, 13, 18),  # partial tiles on both sides, batch 2
    (1, 256, 128, 9, 7),    # fewer pixels than one chunk's worth of tiles
])
@pytest.mark.parametrize("with_bias, activation", [(True, "relu"), (True, "none"), (False, "relu"), (False, "none")])
def test_conv3x3_winograd_equals_conv2d(batch, channels, out_channels, height, width, with_bias, activation):
    """Against the float64 convolution: within 1e-4 of the output's scale, the tolerance the official
    reference vectors grant the whole network (measured: about 1e-5 per convolution, 1e-6 for the direct
    kernel; a wrong transform is off by the output's own scale)."""
    x = _randn(batch, channels, height, width).contiguous(memory_format=CL)
    weight = _randn(out_channels, channels, 3, 3, seed=1) / (9 * channels) ** 0.5
    bias = _randn(out_channels, seed=2) if with_bias else None
    ours = conv3x3_winograd(x, transform_weight(weight), bias, activation)
    expected = F.conv2d(x.double(), weight.double(), None if bias is None else bias.double(), padding=1)
    expected = F.relu(expected) if activation == "relu" else expected
    assert ours.shape == expected.shape and ours.is_contiguous(memory_format=CL)
    assert (ours.double() - expected).abs().max() <= 1e-4 * expected.abs().max()


@pytest.mark.parametrize("batch, chunk_tiles, chunks", [
    (1, 11, 8),   # one row of 11 tiles per chunk: 8 chunks of one image
    (1, 30, 3),   # at most 30 tiles: three rows (33 tiles) per chunk, 3 + 3 + 2 rows
    (3, 100, 3),  # whole images (8 rows x 11 = 88 tiles each), one per chunk
    (3, 200, 2),  # whole images, two then one
])
def test_chunks_give_the_one_pass_result(monkeypatch, batch, chunk_tiles, chunks):
    x = _randn(batch, 128, 30, 44).contiguous(memory_format=CL)
    weight, bias = _randn(128, 128, 3, 3, seed=1) / 34, _randn(128, seed=2)
    transformed = transform_weight(weight)
    monkeypatch.setattr(winograd, "CHUNK_TILES", 10**6)
    one_pass = conv3x3_winograd(x, transformed, bias, "relu")
    tile_gemms = []  # one batched GEMM per chunk
    original_bmm = torch.bmm
    monkeypatch.setattr(torch, "bmm", lambda a, b: tile_gemms.append(a.shape[1]) or original_bmm(a, b))
    monkeypatch.setattr(winograd, "CHUNK_TILES", chunk_tiles)
    chunked = conv3x3_winograd(x, transformed, bias, "relu")
    assert len(tile_gemms) == chunks and sum(tile_gemms) == batch * 88
    assert torch.allclose(chunked, one_pass, rtol=1e-6, atol=1e-6)


def test_conv3x3_winograd_checks_the_transformed_weight():
    x = torch.zeros(1, 128, 8, 8).contiguous(memory_format=CL)
    with pytest.raises(ValueError, match="does not fit 128 input channels"):
        conv3x3_winograd(x, torch.zeros(36, 64, 128), None)
    with pytest.raises(ValueError, match="activation must be"):
        conv3x3_winograd(x, torch.zeros(36, 128, 128), None, "gelu")


def test_applies_only_to_wide_stride_one_3x3_convolutions_on_channels_last_input():
    x = torch.zeros(1, 128, 8, 8).contiguous(memory_format=CL)
    weight = torch.zeros(128, 128, 3, 3)
    geometry = ([1, 1], [1, 1], [1, 1], 1)
    assert winograd_applies(x, weight, *geometry)
    assert not winograd_applies(x.contiguous(), weight, *geometry)                     # NCHW
    assert not winograd_applies(x, weight, [1, 1], [2, 2], [1, 1], 1)                  # stride 2
    assert not winograd_applies(x, torch.zeros(64, 128, 3, 3), *geometry)              # 64 outputs: slower
    assert not winograd_applies(x, torch.zeros(128, 128, 1, 1), [0, 0], [1, 1], [1, 1], 1)
    with direct_convolutions():
        assert not winograd_applies(x, weight, *geometry)
    assert winograd_applies(x, weight, *geometry)


def _count(monkeypatch, name):
    calls = []
    original = getattr(conv_module, name)
    monkeypatch.setattr(conv_module, name, lambda *a, **k: calls.append(1) or original(*a, **k))
    return calls


@pytest.fixture
def model_and_images():
    """A seeded SEA-RAFT-S and a 64x96 image pair (a fresh model per test: one test changes a weight)."""
    torch.manual_seed(0)
    return accelerate(SEARAFT("S").eval()), torch.rand(1, 3, 64, 96) * 255, torch.rand(1, 3, 64, 96) * 255


def test_searaft_runs_winograd_in_inference_and_matches_direct(monkeypatch, one_thread, model_and_images):
    model, image1, image2 = model_and_images
    calls = _count(monkeypatch, "conv3x3_winograd")
    with torch.inference_mode():
        ours = model(image1, image2, iters=2, intermediate=False)
        ran = len(calls)
        with direct_convolutions():
            direct = model(image1, image2, iters=2, intermediate=False)
    # three encoder passes x (3 stride-1 convolutions in layer2 + 3 in layer3), init_conv, convc2 and conv per
    # iteration, the flow head's first layer for the initial flow and each iteration, the upsampling head once
    assert ran == 3 * 6 + 1 + 2 * 2 + 3 + 1 and len(calls) == ran
    scale = max(1.0, float(direct.flow.abs().max()))
    assert (ours.flow - direct.flow).abs().max() <= 1e-4 * scale
    with torch.enable_grad():
        calls.clear()
        model(image1, image2, iters=1, intermediate=False)
    assert not calls  # autograd runs the plain modules


def test_transformed_weights_are_cached_under_inference_mode_and_follow_updates(monkeypatch, one_thread,
                                                                                model_and_images):
    """The Winograd weight of a BatchNorm-folded weight is derived from a derived tensor, itself an
    inference tensor when built under inference_mode: cached all the same, rebuilt when a parameter changes."""
    model, image1, image2 = model_and_images
    transforms = _count(monkeypatch, "transform_weight")
    with torch.inference_mode():
        first = model(image1, image2, iters=1, intermediate=False)
        built = len(transforms)
        again = model(image1, image2, iters=1, intermediate=False)
    # one per Winograd convolution module: 2 encoders x 6, init_conv, convc2, conv, flow head, upsampling head
    assert built == 2 * 6 + 1 + 2 + 2 and len(transforms) == built and torch.equal(first.flow, again.flow)
    with torch.no_grad():
        model.model.fnet.layer3[1].conv2.weight.mul_(-1.0)
    with torch.inference_mode():
        updated = model(image1, image2, iters=1, intermediate=False)
        with direct_convolutions():
            expected = model(image1, image2, iters=1, intermediate=False)
    assert len(transforms) == built + 1
    assert not torch.allclose(updated.flow, first.flow, atol=1e-3)
    assert (updated.flow - expected.flow).abs().max() <= 1e-4 * max(1.0, float(expected.flow.abs().max()))
