"""3x3 convolutions by Winograd's minimal filtering F(4x4, 3x3) (CPU float32 inference).

A 3x3, stride-1 convolution computes each 4x4 block of outputs from a 6x6 tile of the input. Winograd's
algorithm (Lavin & Gray 2016) transforms the tile (`B^T d B`) and the filter (`G g G^T`), multiplies them
element by element and transforms back (`A^T m A`); summed over input channels, the element-wise products
become 36 GEMMs of (tiles x C_in) @ (C_in x C_out):

    tiles   (36, P, C_in)  = kron(B^T, B^T) @ input tiles        P = B * ceil(H/4) * ceil(W/4)
    product (36, P, C_out) = tiles @ transformed weight (36, C_in, C_out)    (one batched GEMM)
    out     (16, P, C_out) = kron(A^T, A^T) @ product, + bias, ReLU, scattered back to (B, H, W, C_out)

36 multiplies per 16 outputs and input channel instead of 144: the GEMMs do 4x fewer multiply-adds, and
the transforms are small GEMMs and copies. It pays off only for wide convolutions: the transformed tiles
are 2.25x the input and the transforms are memory-bound, so narrow ones (64 channels, or 64 outputs) lose
(`winograd_applies`; the measurements, `benchmarks/bench_winograd.py`, are in docs/searaft.md, Speed).

The interpolation points are 0, +-1, +-1/2 and infinity instead of Lavin's 0, +-1, +-2: the transform
coefficients stay small, which Barabasz et al. 2020 ("Error analysis and improving the accuracy of Winograd
convolution for deep neural networks") found to lower the float32 error; on SEA-RAFT's shapes the two sets
give alike errors (0.9-1.3e-5 of the output's scale per convolution, against 1e-6 for the direct
kernel). The official reference vectors still match within their 1e-4 tolerance
(tests/models/flow/test_winograd.py). `direct_convolutions()` turns the path off.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from fractions import Fraction
from functools import lru_cache
from itertools import product

import torch

OUTPUT_TILE = 4
"""m: outputs per tile side."""
KERNEL = 3
"""r: the filter size."""
INPUT_TILE = OUTPUT_TILE + KERNEL - 1
"""n = m + r - 1: input tile side (6)."""
POINTS = (Fraction(0), Fraction(1), Fraction(-1), Fraction(1, 2), Fraction(-1, 2))
"""The finite interpolation points (the last one is infinity)."""

CHUNK_TILES = 64
"""Tiles per chunk for 128 -> 128 channels (`chunk_tiles`)."""
MIN_CHANNELS = 128
"""`winograd_applies`: both channel counts at least this (measured: 128 -> 64 and 64 -> 64 are slower)."""

FASTER_ON_THIS_CPU = "AVX512" in torch.backends.cpu.get_cpu_capability()
"""Whether Winograd is used at all: it was measured faster than oneDNN's direct kernel on an AVX-512 CPU and
slower on an AVX2-only one (docs/searaft.md, Speed)."""

_allowed: ContextVar[bool] = ContextVar("cuvo_winograd_allowed", default=True)


@contextmanager
def direct_convolutions() -> Iterator[None]:
    """Within this context (this thread or task only) every 3x3 convolution runs oneDNN's direct kernel:
    the rounding of the direct algorithm, for comparisons, at the Winograd path's speed cost."""
    token = _allowed.set(False)
    try:
        yield
    finally:
        _allowed.reset(token)


@lru_cache(maxsize=None)
def winograd_matrices(points: tuple[Fraction, ...] = POINTS, m: int = OUTPUT_TILE,
                      r: int = KERNEL) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Toom-Cook matrices of F(m, r) for 1-D correlation `y[i] = sum_k d[i + k] g[k]` (float64, exact
    rationals rounded once):

        y = A^T [(G g) * (B^T d)]        B^T (n, n), G (n, r), A^T (m, n), n = m + r - 1

    from the `n - 1` finite `points` and infinity. Row j of G and B^T belongs to point p_j:
    G[j, k] = p_j^k / N_j with N_j = prod_{l != j} (p_j - p_l), B^T[j] holds the coefficients of
    prod_{l != j} (x - p_l); for infinity G's row is (0, .., 0, 1) and B^T's the coefficients of
    prod_l (x - p_l). A^T[i, j] = p_j^i, and 1 in the last row of the infinity column."""
    n = m + r - 1
    if len(points) != n - 1 or len(set(points)) != len(points):
        raise ValueError(f"winograd_matrices: F({m}, {r}) needs {n - 1} distinct finite points, got {points}")

    def poly(roots) -> list[Fraction]:  # coefficients of prod (x - root), lowest power first, length n
        coeffs = [Fraction(1)]
        for root in roots:
            coeffs = [(coeffs[i - 1] if i > 0 else 0) - root * (coeffs[i] if i < len(coeffs) else 0)
                      for i in range(len(coeffs) + 1)]
        return coeffs + [Fraction(0)] * (n - len(coeffs))

    BT, G, AT = [], [], [[Fraction(0)] * n for _ in range(m)]
    for j, p in enumerate(points):
        others = points[:j] + points[j + 1:]
        norm = Fraction(1)
        for q in others:
            norm *= p - q
        G.append([p ** k / norm for k in range(r)])
        BT.append(poly(others))
        for i in range(m):
            AT[i][j] = p ** i
    G.append([Fraction(0)] * (r - 1) + [Fraction(1)])
    BT.append(poly(points))
    AT[m - 1][n - 1] = Fraction(1)
    as_tensor = lambda rows: torch.tensor([[float(v) for v in row] for row in rows], dtype=torch.float64)  # noqa: E731
    return as_tensor(BT), as_tensor(G), as_tensor(AT)


def winograd_applies(x: torch.Tensor, weight: torch.Tensor, stride, padding, dilation, groups: int) -> bool:
    """Whether `conv3x3_winograd` is the faster way for this convolution: 3x3, stride 1, padding 1, no
    dilation or groups, channels-last input, at least `MIN_CHANNELS` input and output channels, on a CPU where
    it is faster (`FASTER_ON_THIS_CPU`), and not inside `direct_convolutions()`."""
    return (FASTER_ON_THIS_CPU and _allowed.get() and weight.dim() == 4 and tuple(weight.shape[2:]) == (KERNEL, KERNEL) and groups == 1
            and tuple(stride) == (1, 1) and tuple(padding) == (1, 1) and tuple(dilation) == (1, 1)
            and min(weight.shape[0], weight.shape[1]) >= MIN_CHANNELS
            and x.is_contiguous(memory_format=torch.channels_last))


def transform_weight(weight: torch.Tensor) -> torch.Tensor:
    """(O, C, 3, 3) -> (36, C, O): `G g G^T` of every filter, computed in float64, in `weight`'s dtype."""
    _, G, _ = winograd_matrices()
    transformed = torch.einsum("ik,ockl,jl->ijco", G, weight.detach().double(), G)
    return transformed.reshape(INPUT_TILE * INPUT_TILE, *transformed.shape[2:]).to(weight.dtype).contiguous()


def conv3x3_winograd(x: torch.Tensor, transformed_weight: torch.Tensor, bias: torch.Tensor | None,
                     activation: str = "none") -> torch.Tensor:
    """`F.conv2d(x, weight, bias, padding=1)`, then a ReLU when `activation` is "relu".

    Args:
        x: (B, C, H, W) in channels-last memory.
        transformed_weight: `transform_weight(weight)`, (36, C, O).
        bias: (O,) or None.

    Returns:
        (B, O, H, W) in channels-last memory; equal to the direct convolution up to float rounding.
    """
    if activation not in ("none", "relu"):
        raise ValueError(f"conv3x3_winograd: activation must be 'none' or 'relu', got {activation!r}")
    batch, channels, height, width = x.shape
    tiles_count, weight_channels, out_channels = transformed_weight.shape
    if (tiles_count, weight_channels) != (INPUT_TILE * INPUT_TILE, channels):
        raise ValueError(f"conv3x3_winograd: transformed weight {tuple(transformed_weight.shape)} does not fit "
                         f"{channels} input channels (expected ({INPUT_TILE * INPUT_TILE}, {channels}, O))")
    m, n = OUTPUT_TILE, INPUT_TILE
    tiles_y, tiles_x = -(-height // m), -(-width // m)
    padded = _zero_padded_nhwc(x, tiles_y * m + 1 - height, tiles_x * m + 1 - width)
    stride_b, stride_y, stride_x, stride_c = padded.stride()
    input_transform, output_transform = _kron_transforms(x.dtype, x.device)
    out = torch.empty(batch, tiles_y, m, tiles_x, m, out_channels, dtype=x.dtype, device=x.device)
    # a few rows of tiles at a time (`chunk_tiles`): one pass over all of them at 1/4 resolution was slower
    # than the direct kernel. Chunks hold rows of one image, or whole images when one is smaller than a chunk.
    tiles_per_chunk = chunk_tiles(channels, out_channels)
    if tiles_y * tiles_x >= tiles_per_chunk:
        images_per_chunk, rows_per_chunk = 1, _balanced(tiles_y, -(-tiles_per_chunk // tiles_x))
    else:
        images_per_chunk, rows_per_chunk = _balanced(batch, tiles_per_chunk // (tiles_y * tiles_x)), tiles_y
    for first_image, first_row in product(range(0, batch, images_per_chunk), range(0, tiles_y, rows_per_chunk)):
        images, rows = min(images_per_chunk, batch - first_image), min(rows_per_chunk, tiles_y - first_row)
        pixels = images * rows * tiles_x
        # (6, 6, images, rows, tiles_x, C): the overlapping 6x6 tiles (stride 4), tile position outermost
        offset = padded.storage_offset() + first_image * stride_b + first_row * m * stride_y
        tiles = padded.as_strided((n, n, images, rows, tiles_x, channels),
                                  (stride_y, stride_x, stride_b, m * stride_y, m * stride_x, stride_c),
                                  offset).contiguous()
        transformed = torch.mm(input_transform, tiles.view(n * n, -1)).view(n * n, pixels, channels)
        products = torch.bmm(transformed, transformed_weight)
        blocks = torch.mm(output_transform, products.view(n * n, -1)).view(m, m, images, rows, tiles_x, out_channels)
        # to (images, rows, 4, tiles_x, 4, O), i.e. (images, H', W', O): the scatter and the bias in one pass
        blocks = blocks.permute(2, 3, 0, 4, 1, 5)
        written = out[first_image:first_image + images, first_row:first_row + rows]
        if bias is None:
            written.copy_(blocks) if activation == "none" else torch.clamp_min(blocks, 0, out=written)
        elif activation == "none":
            torch.add(blocks, bias, out=written)
        else:  # the bias and the ReLU in one pass while the chunk is in cache
            torch.ops.aten._add_relu.out(blocks, bias, out=written)
    out = out.view(batch, tiles_y * m, tiles_x * m, out_channels)
    if tiles_y * m != height or tiles_x * m != width:
        out = out[:, :height, :width].contiguous()
    return out.permute(0, 3, 1, 2)


def chunk_tiles(in_channels: int, out_channels: int) -> int:
    """About how many tiles are transformed and multiplied together (`conv3x3_winograd` rounds it to whole
    tile rows of one image, or to whole images, in chunks of equal size): `CHUNK_TILES` scaled by the GEMM
    work per tile.

    Measured at 448x640: 128 -> 128 channels at 1/4 resolution is fastest in
    chunks of two tile rows (80 tiles: the chunk's tiles then stay in the 2.5 MB of L2 cache) and slower
    than the direct kernel in one pass; 256 -> 256 at 1/8 resolution is fastest in large chunks (140-280
    tiles: there the bigger GEMMs win)."""
    return max(1, CHUNK_TILES * in_channels * out_channels // (128 * 128))


def _balanced(total: int, at_most: int) -> int:
    """The chunk size that splits `total` into as few chunks of at most `at_most` (>= 1) as possible, all of
    nearly equal size (no small last chunk with small GEMMs)."""
    chunks = -(-total // max(1, at_most))
    return -(-total // chunks)


def _zero_padded_nhwc(x: torch.Tensor, bottom: int, right: int) -> torch.Tensor:
    """x (B, C, H, W) -> (B, 1 + H + bottom, 1 + W + right, C) contiguous: one zero row on top, one zero column
    on the left, `bottom` rows and `right` columns below and to the right. Only the border is zeroed
    (`F.pad` fills the whole buffer first, and is slower on channels-last input; docs/searaft.md, Speed)."""
    batch, channels, height, width = x.shape
    out = x.new_empty(batch, 1 + height + bottom, 1 + width + right, channels)
    out[:, 1:height + 1, 1:width + 1].copy_(x.permute(0, 2, 3, 1))
    out[:, 0].zero_()
    out[:, height + 1:].zero_()
    out[:, 1:height + 1, 0].zero_()
    out[:, 1:height + 1, width + 1:].zero_()
    return out


@lru_cache(maxsize=None)
def _kron_transforms(dtype: torch.dtype, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """kron(B^T, B^T) (36, 36) and kron(A^T, A^T) (16, 36): the 2-D transforms on row-major flattened tiles."""
    BT, _, AT = winograd_matrices()
    return torch.kron(BT, BT).to(dtype=dtype, device=device), torch.kron(AT, AT).to(dtype=dtype, device=device)
