"""Centred replicate padding to a multiple of 8 and its inverse (official `InputPadder`, "sintel" mode)."""

from __future__ import annotations

import torch
import torch.nn.functional as F


class InputPadder:
    """Pads (…, H, W) tensors so H and W are multiples of `multiple`, splitting the padding evenly
    (the extra pixel goes to the bottom/right), by edge replication.

    Example: 123x154 -> 128x160 with top 2, bottom 3, left 3, right 3.
    """

    def __init__(self, size: tuple[int, int], multiple: int = 8):
        self.height, self.width = int(size[0]), int(size[1])
        pad_height = (-self.height) % multiple
        pad_width = (-self.width) % multiple
        self.top, self.bottom = pad_height // 2, pad_height - pad_height // 2
        self.left, self.right = pad_width // 2, pad_width - pad_width // 2

    @property
    def padded_size(self) -> tuple[int, int]:
        """(H, W) after padding."""
        return self.height + self.top + self.bottom, self.width + self.left + self.right

    @property
    def pads(self) -> tuple[int, int, int, int]:
        """(left, right, top, bottom), the order of `torch.nn.functional.pad`."""
        return self.left, self.right, self.top, self.bottom

    def pad(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, C, H + top + bottom, W + left + right), replicating the edges."""
        if not any(self.pads):
            return x
        return F.pad(x, self.pads, mode="replicate")

    def unpad(self, x: torch.Tensor) -> torch.Tensor:
        """(…, H_padded, W_padded) -> (…, H, W)."""
        return x[..., self.top : self.top + self.height, self.left : self.left + self.width]
