"""`flop_counter` counts the inference engine's fused CPU kernels (2 FLOPs per multiply-add, as `addmm`)."""

import torch

from cuvo.models.flop_count import flop_counter
from cuvo.models.flow.convnext import ConvNextBlock


def _count(fn) -> int:
    counter = flop_counter(display=False)
    with counter:
        fn()
    return counter.get_total_flops()


def test_fused_kernels_are_counted_and_the_folded_block_executes_fewer_flops():
    from cuvo.models.flow.accelerate.precision import Precision
    from cuvo.models.flow.accelerate.refinement import block_split, constant_channels

    block = ConvNextBlock(3 * 8, 8)
    hidden, context, motion = (torch.rand(1, 8, 6, 7) for _ in range(3))
    pixels = 6 * 7
    with torch.no_grad():
        plain = _count(lambda: block(torch.cat([hidden, context, motion], dim=1)))
        constant = constant_channels(block, context, 8, Precision())
        fused = _count(lambda: block_split(block, hidden, constant, motion, Precision()))
    assert plain == 2 * pixels * (24 * 49 + 24 * 32 + 32 * 24 + 24 * 8)  # dwconv, pwconv1, pwconv2, final
    # dwconv on the 16 varying channels, pwconv1 (fused with GELU), the expanded activations times the composed
    # (8 x 32) weight, the varying channels times their (8 x 16) part of `final`
    assert fused == 2 * pixels * (16 * 49 + 24 * 32 + 32 * 8 + 16 * 8)


def test_fused_convolution_counts_as_the_module():
    from cuvo.models.flow.accelerate.kernels import conv
    from cuvo.models.flow.accelerate.precision import Precision

    module = torch.nn.Conv2d(6, 10, 3, padding=1)
    x = torch.rand(1, 6, 5, 7).contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        plain = _count(lambda: module(x))
        fused = _count(lambda: conv(module, x, Precision(), "relu"))  # oneDNN's fused kernel (where the build has it)
    assert fused == plain == 2 * 5 * 7 * 10 * 6 * 9


def test_fused_convolution_with_a_residual_counts_the_convolution_only():
    """`.binary` (X, other, W, ...) shares an op packet with `.default` (X, W, ...): the weight is found
    by its place, not taken from the residual's shape."""
    from cuvo.models.flow.accelerate.kernels import conv
    from cuvo.models.flow.accelerate.precision import Precision

    module = torch.nn.Conv2d(6, 10, 1, stride=2)
    x = torch.rand(1, 6, 8, 12).contiguous(memory_format=torch.channels_last)
    residual = torch.rand(1, 10, 4, 6).contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        fused = _count(lambda: conv(module, x, Precision(), "relu", residual=residual))
    assert fused == 2 * 4 * 6 * 10 * 6


def test_searaft_executes_fewer_flops_than_its_official_formulation(monkeypatch):
    """The inference paths compose and reuse (ConvNeXt `final`, the context's share once per pair); they
    never add convolution work beyond two zero filters of the motion encoder's last convolution. Winograd's
    algorithm for the wide 3x3 convolutions executes fewer still."""
    from cuvo.models.flow import SEARAFT
    from cuvo.models.flow.accelerate import accelerate
    from cuvo.models.flow.accelerate.winograd import direct_convolutions
    from cuvo.models.flow.accelerate import winograd

    monkeypatch.setattr(winograd, "FASTER_ON_THIS_CPU", True)  # counted whether or not this CPU picks it

    torch.manual_seed(0)
    image = torch.rand(1, 3, 64, 96) * 255
    with torch.device("meta"):
        meta = SEARAFT("S").eval()
    with torch.no_grad():
        official = _count(lambda: meta(image.to("meta"), image.to("meta"), intermediate=False))
        model = accelerate(SEARAFT("S").eval())
        model(image, image, intermediate=False)
        executed = _count(lambda: model(image, image, intermediate=False))
        with direct_convolutions():
            executed_direct = _count(lambda: model(image, image, intermediate=False))
    assert 0.9 * official < executed_direct < official
    assert 0.4 * official < executed < 0.8 * executed_direct


def test_winograd_convolution_counts_its_three_gemms():
    """F(4x4, 3x3) on P tiles: the input transform (36x36 @ 36 x P*C), the 36 tile GEMMs (P x C @ C x O) and
    the output transform (16x36 @ 36 x P*O), 2 FLOPs per multiply-add: a quarter of the direct convolution's
    multiplies in the tile GEMMs."""
    from cuvo.models.flow.accelerate.winograd import conv3x3_winograd, transform_weight

    channels, out_channels, height, width = 128, 136, 10, 13
    tiles = 3 * 4  # ceil(10 / 4) * ceil(13 / 4)
    x = torch.rand(1, channels, height, width).contiguous(memory_format=torch.channels_last)
    transformed = transform_weight(torch.rand(out_channels, channels, 3, 3))
    with torch.no_grad():
        counted = _count(lambda: conv3x3_winograd(x, transformed, None, "relu"))
    assert counted == 2 * (36 * 36 * tiles * channels + 36 * tiles * channels * out_channels
                           + 16 * 36 * tiles * out_channels)
