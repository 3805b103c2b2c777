"""`flop_counter` counts the fused CPU inference kernels like their unfused forms."""

import torch

from cuvo.models.flop_count import flop_counter
from cuvo.models.flow.convnext import ConvNextBlock


def _count(fn) -> int:
    counter = flop_counter(display=False)
    with counter:
        fn()
    return counter.get_total_flops()


def test_fused_and_unfused_convnext_block_count_the_same():
    block = ConvNextBlock(16, 8)
    x = torch.rand(1, 16, 6, 7)
    with torch.no_grad():
        fused = _count(lambda: block(x))  # linear_gelu takes the oneDNN kernel here (where the build has it)
    unfused = _count(lambda: block(x))  # grad enabled: the two modules
    pixels = 6 * 7
    expected = 2 * pixels * (16 * 49 + 16 * 32 + 32 * 16 + 16 * 8)  # dwconv, pwconv1, pwconv2, final
    assert fused == unfused == expected
