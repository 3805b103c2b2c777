"""The correlation lookup's sampling grids as one small GEMM (CPU float32).

`CorrelationPyramid.sampling_grid` computes `centre * scale + shift` for every window offset with a
broadcast addcmul, whose innermost loop is the 2 coordinates. On the CPU in float32 the same grid is
`[x, y, 1] @ [[a_x on x entries], [a_y on y entries], [shift]]`, a (N, 3) @ (3, 2 w^2) GEMM: 4x faster.
Elsewhere the addcmul stays (a GEMM could run in TF32 on a GPU, too coarse for sampling positions).
"""

from __future__ import annotations

import torch

from cuvo.models.flow.corr import CorrelationPyramid


class GemmGridCorrelationPyramid(CorrelationPyramid):
    """`CorrelationPyramid` whose sampling grids are one GEMM on the CPU in float32 (same values up to
    float rounding)."""

    @staticmethod
    def sampling_grid(centres: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
        if centres.device.type != "cpu" or centres.dtype != torch.float32 or torch.is_autocast_enabled("cpu"):
            return CorrelationPyramid.sampling_grid(centres, scale, shift)
        window = shift.shape[1]
        centres_one = torch.cat([centres.view(-1, 2), centres.new_ones(centres.shape[0], 1)], dim=1)
        grid_terms = torch.zeros(3, window * window, 2, dtype=centres.dtype)
        grid_terms[0, :, 0], grid_terms[1, :, 1], grid_terms[2] = scale[0], scale[1], shift.view(-1, 2)
        return torch.mm(centres_one, grid_terms.view(3, -1)).view(-1, window, window, 2)
