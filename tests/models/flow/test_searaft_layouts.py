"""The plain modules' correlation, lookup and upsampling: either memory layout, the regrouped lookup grid
(equal to the per-level normalisation; the engine's GEMM grid too), pixel-major sampling grids."""

import sys

import pytest
import torch
import torch.nn.functional as F

from cuvo.allocator import keep_freed_memory
from cuvo.models.flow.corr import CorrelationPyramid, all_pairs_correlation, bilinear_sample
from cuvo.models.flow.upsample import convex_upsample

CL = torch.channels_last


def _randn(*shape, seed=0):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed))




def test_correlation_reads_either_layout():
    f1, f2 = _randn(2, 16, 6, 7, seed=1), _randn(2, 16, 6, 7, seed=2)
    plain = all_pairs_correlation(f1, f2)
    reference = torch.einsum("bchw,bcyx->bhwyx", f1, f2).reshape(2 * 42, 1, 6, 7) / 4
    assert torch.allclose(plain, reference, rtol=1e-5, atol=1e-5)
    channels_last = all_pairs_correlation(f1.contiguous(memory_format=CL), f2.contiguous(memory_format=CL))
    assert torch.allclose(channels_last, plain, rtol=1e-6, atol=1e-6)


def test_lookup_grid_equals_the_per_level_normalisation():
    pyramid = CorrelationPyramid(_randn(1, 8, 16, 20, seed=3), _randn(1, 8, 16, 20, seed=4), levels=4, radius=2)
    coords = torch.rand(1, 2, 16, 20, generator=torch.Generator().manual_seed(5)) * torch.tensor([19.0, 15.0]).view(1, 2, 1, 1)
    out = pyramid.lookup(coords)
    window = 5
    centres = coords.permute(0, 2, 3, 1).reshape(-1, 1, 1, 2)
    offsets = pyramid.window_offsets(coords.device, coords.dtype).view(1, window, window, 2)
    expected = torch.cat([bilinear_sample(corr, centres / 2**level + offsets).view(1, 16, 20, window * window)
                          for level, corr in enumerate(pyramid.pyramid)], dim=-1).permute(0, 3, 1, 2)
    assert out.shape == (1, 4 * 25, 16, 20)
    assert torch.allclose(out, expected, rtol=1e-5, atol=1e-5)
    # the engine builds the grid with a GEMM in float32 on the CPU: the same samples
    from cuvo.models.flow.accelerate.corr import GemmGridCorrelationPyramid

    gemm = GemmGridCorrelationPyramid(_randn(1, 8, 16, 20, seed=3), _randn(1, 8, 16, 20, seed=4), levels=4, radius=2)
    assert torch.allclose(gemm.lookup(coords), out, rtol=1e-5, atol=1e-5)
    pyramid64 = CorrelationPyramid(_randn(1, 8, 16, 20, seed=3).double(), _randn(1, 8, 16, 20, seed=4).double(),
                                   levels=4, radius=2)
    assert torch.allclose(pyramid64.lookup(coords.double()), out.double(), rtol=1e-5, atol=1e-5)
    # the 2-px-wide top level (16x20 / 8) is still sampled exactly: the windows are not all zero
    assert out[:, 75:].abs().max() > 0


@pytest.mark.parametrize("coords_layout", ["nchw", "channels_last"])
def test_lookup_hands_grid_sample_pixel_major_grids(monkeypatch, coords_layout):
    """With B = 1 and NCHW coords the flattened centres would be a pixel-innermost view; grids built from
    them inherit that layout and grid_sample reads them about 3x slower (docs/searaft.md, Speed)."""
    import cuvo.models.flow.corr as corr_module

    grids = []
    plain_grid_sample = F.grid_sample

    def recording_grid_sample(maps, grid, **kwargs):
        grids.append(grid)
        return plain_grid_sample(maps, grid, **kwargs)

    monkeypatch.setattr(corr_module.F, "grid_sample", recording_grid_sample)
    pyramid = CorrelationPyramid(_randn(1, 8, 16, 20, seed=3), _randn(1, 8, 16, 20, seed=4), levels=3, radius=2)
    coords = torch.rand(1, 2, 16, 20, generator=torch.Generator().manual_seed(5)) * 10
    if coords_layout == "channels_last":
        coords = coords.contiguous(memory_format=CL)
    pyramid.lookup(coords)
    assert len(grids) == 3
    assert all(grid.shape == (320, 5, 5, 2) and grid.is_contiguous() for grid in grids)


def test_convex_upsample_reads_either_layout_and_is_a_convex_combination():
    flow, info, mask = _randn(2, 2, 5, 6, seed=6), _randn(2, 4, 5, 6, seed=7), _randn(2, 576, 5, 6, seed=8)
    flow_up, info_up = convex_upsample(flow, info, mask)
    flow_cl, info_cl = convex_upsample(flow, info, mask.contiguous(memory_format=CL))
    assert torch.equal(flow_up, flow_cl) and torch.equal(info_up, info_cl)
    # a constant field upsamples to itself (weights sum to 1), the flow times 8
    const_up, _ = convex_upsample(torch.full((1, 2, 5, 6), 0.5), torch.zeros(1, 4, 5, 6), mask[:1])
    inner = const_up[..., 8:-8, 8:-8]
    assert torch.allclose(inner, torch.full_like(inner, 4.0), atol=1e-5)
    # sub-pixel (sy, sx) of cell (y, x) combines the 3x3 neighbours with softmax(mask[k*64 + sy*8 + sx])
    y, x, sy, sx = 2, 3, 5, 1
    weights = torch.softmax(mask[0, [k * 64 + sy * 8 + sx for k in range(9)], y, x], dim=0)
    neighbours = torch.stack([8 * flow[0, :, y + dy, x + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    assert torch.allclose(flow_up[0, :, 8 * y + sy, 8 * x + sx], weights @ neighbours, atol=1e-5)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_keep_freed_memory_applies_once():
    assert keep_freed_memory() is True
    assert keep_freed_memory() is True  # idempotent
    x = torch.empty(64 << 20, dtype=torch.uint8)  # a 64 MB block, now from the heap; still usable
    x.fill_(3)
    assert int(x[-1]) == 3

