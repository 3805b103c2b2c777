"""All-pairs correlation pyramid and its windowed lookup (SEA-RAFT's `CorrBlock`).

Build: level 0 correlates every 1/8-grid feature of image 1 with every feature of image 2,
`corr[b, y1, x1, y2, x2] = <f1(y1, x1), f2(y2, x2)> / sqrt(C)`; level l > 0 correlates with the features of
image 2 resized by 1/2 (bilinear, align_corners=False, i.e. 2x2 averages) l times — SEA-RAFT resizes the
features, not the correlation volume as RAFT does.

Lookup: around `coords` (the current position of each pixel of image 1 in image 2, at 1/8 resolution),
sample every level bilinearly (zeros outside) at `coords / 2**l + (dx, dy)`, dx, dy in -r..r. Channel order
of one level is `ix * (2r+1) + iy` (x offset major), as in the official code; levels are concatenated.

Small inputs: a pyramid level of height or width 1 is looked up as if it were padded by a zero row/column
(exactly what bilinear sampling with zero padding means); the official code divides by zero there. A level
of size 0 cannot be built, so the padded input must be at least `8 * 2**(levels-1)` (64) pixels per side.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from cuvo.errors import UserError


def min_grid_size(levels: int) -> int:
    """Smallest 1/8-grid side a pyramid of `levels` levels can be built from (8 for 4 levels)."""
    return 2 ** (levels - 1)


def all_pairs_correlation(features1: torch.Tensor, features2: torch.Tensor) -> torch.Tensor:
    """(B, C, H1, W1), (B, C, H2, W2) -> (B*H1*W1, 1, H2, W2): dot products over C, divided by sqrt(C).

    When sqrt(C) is a power of two (C = 256 in SEA-RAFT) the division is exact, so it is applied to the
    (small) features of image 1 instead of the (large) product: the same numbers, one pass less. Either
    memory layout of the features is read without a copy (`flatten` is a view of NCHW and of channels-last)."""
    return _correlate(*_queries(features1), features2)


def _queries(features1: torch.Tensor) -> tuple[torch.Tensor, float]:
    """(B, C, H1, W1) -> queries (B, H1*W1, C) and the divisor still to apply to their products (1.0 when
    1/sqrt(C) is exact and already applied to the queries)."""
    norm = math.sqrt(features1.shape[1])
    if norm == 2.0 ** round(math.log2(norm)):
        features1, norm = features1 / norm, 1.0
    return features1.flatten(2).transpose(1, 2), norm


def _correlate(queries: torch.Tensor, norm: float, features2: torch.Tensor) -> torch.Tensor:
    """queries (B, P, C), features2 (B, C, H2, W2) -> (B*P, 1, H2, W2), divided by `norm`."""
    batch, pixels, _ = queries.shape
    height2, width2 = features2.shape[-2:]
    corr = torch.bmm(queries, features2.flatten(2)).reshape(batch * pixels, 1, height2, width2)
    return corr if norm == 1.0 else corr / norm


def bilinear_sample(maps: torch.Tensor, coords: torch.Tensor) -> torch.Tensor:
    """Sample `maps` (N, C, H, W) at pixel coordinates `coords` (N, h, w, 2) (x, y; pixel centres at
    integers), bilinearly with zeros outside. Returns (N, C, h, w)."""
    height, width = maps.shape[-2:]
    if height == 1 or width == 1:  # grid_sample's align_corners normalisation needs two pixels per side
        maps = F.pad(maps, (0, 1 if width == 1 else 0, 0, 1 if height == 1 else 0))
        height, width = maps.shape[-2:]
    x, y = coords.split([1, 1], dim=-1)
    grid = torch.cat([2 * x / (width - 1) - 1, 2 * y / (height - 1) - 1], dim=-1)
    return F.grid_sample(maps, grid, mode="bilinear", padding_mode="zeros", align_corners=True)


class CorrelationPyramid:
    """The correlation pyramid of one batch of image pairs, ready for repeated lookups.

    Args:
        features1, features2: (B, C, h, w) feature maps of image 1 and image 2 at 1/8 resolution.
        levels: pyramid levels (4).
        radius: lookup radius r (4); a lookup returns levels * (2r+1)^2 channels.
    """

    def __init__(self, features1: torch.Tensor, features2: torch.Tensor, levels: int = 4, radius: int = 4):
        if features1.shape != features2.shape or features1.dim() != 4:
            raise UserError(
                f"correlation: feature maps must both be (B,C,h,w) of one shape, got "
                f"{tuple(features1.shape)} and {tuple(features2.shape)}"
            )
        height, width = features1.shape[-2:]
        smallest = min_grid_size(levels)
        if height < smallest or width < smallest:
            raise UserError(
                f"SEA-RAFT input too small: the padded image is {8 * height}x{8 * width} px, the {levels}-level "
                f"correlation pyramid needs at least {8 * smallest}x{8 * smallest} px"
            )
        self.levels = levels
        self.radius = radius
        self.batch, _, self.height, self.width = features1.shape
        self.pyramid = []
        queries, norm = _queries(features1)  # scaled once for all levels
        for level in range(levels):
            if level > 0:
                features2 = F.interpolate(features2, scale_factor=0.5, mode="bilinear", align_corners=False)
            self.pyramid.append(_correlate(queries, norm, features2))

    def window_offsets(self, device, dtype) -> torch.Tensor:
        """(2r+1, 2r+1, 2) offsets; entry [i, j] = (d_i, d_j) is added to (x, y): x offset major."""
        steps = torch.linspace(-self.radius, self.radius, 2 * self.radius + 1, device=device, dtype=dtype)
        offset_major, offset_minor = torch.meshgrid(steps, steps, indexing="ij")
        return torch.stack([offset_major, offset_minor], dim=-1)

    def lookup(self, coords: torch.Tensor) -> torch.Tensor:
        """Correlation windows around `coords` (B, 2, h, w) (x, y in 1/8-grid pixels of image 2).

        Returns (B, levels * (2r+1)^2, h, w) (324 channels for r = 4, 4 levels) in channels-last memory
        (the order the windows are sampled in; no transposing copy), float32 also under half-precision
        autocast (float64 in a float64 model).
        """
        if coords.shape != (self.batch, 2, self.height, self.width):
            raise UserError(
                f"correlation lookup: coords must be {(self.batch, 2, self.height, self.width)}, "
                f"got {tuple(coords.shape)}"
            )
        window = 2 * self.radius + 1
        # copied to pixel-major memory: with B = 1 the reshape would be a view of NCHW coords (pixel index
        # innermost), the sampling grids below would inherit that layout and grid_sample read them 3x slower
        centres = coords.permute(0, 2, 3, 1).contiguous().view(-1, 1, 1, 2)
        offsets = self.window_offsets(coords.device, coords.dtype).view(1, window, window, 2)
        per_level = []
        for level, corr in enumerate(self.pyramid):
            if min(corr.shape[-2:]) > 1:
                # the sampling grid in grid_sample's [-1, 1] units in one pass: centre * a + (offset * a' - 1)
                # (the same map as `bilinear_sample`'s normalisation of centre / 2^l + offset, regrouped)
                size = torch.tensor([corr.shape[-1] - 1, corr.shape[-2] - 1], device=coords.device, dtype=coords.dtype)
                grid = self.sampling_grid(centres, 2 / (size * 2**level), offsets * (2 / size) - 1)
                sampled = F.grid_sample(corr, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
            else:
                sampled = bilinear_sample(corr, centres / 2**level + offsets)
            per_level.append(sampled.view(self.batch, self.height, self.width, window * window))
        out = torch.cat(per_level, dim=-1).permute(0, 3, 1, 2)
        return out.float() if out.dtype in (torch.float16, torch.bfloat16) else out

    @staticmethod
    def sampling_grid(centres: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
        """`centres * scale + shift`: centres (N, 1, 1, 2), scale (2,), shift (1, w, w, 2) -> (N, w, w, 2)."""
        return torch.addcmul(shift, centres, scale)
