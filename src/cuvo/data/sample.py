"""The pair sample: what every dataset adapter, the synthetic generator and the augmentations exchange.

One `PairSample` holds one training pair (unbatched shapes below); `collate_pairs` stacks a list of them into
a batched `PairSample` (a leading batch dimension B on every tensor, `meta` becomes a list).

All fields follow docs/design.md §2: OpenCV camera frame, `T_c0_c1 = inv(T_w_c0) @ T_w_c1` (float64), flow u first,
intrinsics `fx, fy, cx, cy` with pixel centres at integer coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

import torch


@dataclass
class PairSample:
    """A training or evaluation pair.

    Unbatched shapes (batched: prepend B):
    """

    image0: torch.Tensor | None
    """(3,H,W) float32 RGB in [0,255], frame 0 (None for flow-only stage-1 samples). uint8 is allowed as well:
    the stage-2 training loader carries the decoded bytes through resizing and augmentation (about twice as
    fast there, see docs/augmentation.md) and `cuvo.train.inputs.stage2_inputs` keeps them to the device."""
    image1: torch.Tensor | None
    """(3,H,W) float32 (or uint8) RGB in [0,255], frame 1."""
    intrinsics: torch.Tensor
    """(4,) float64 `fx, fy, cx, cy` of both frames, in pixels of the images/flow held here."""
    T_c0_c1: torch.Tensor
    """(4,4) float64 pose of camera 1 in camera 0 (OpenCV frame)."""
    flow: torch.Tensor | None = None
    """(2,H,W) float32 optical flow frame 0 -> frame 1, x1 - x0 in pixels."""
    valid: torch.Tensor | None = None
    """(H,W) bool, True where `flow` is valid (not occluded, in view)."""
    depth0: torch.Tensor | None = None
    """(H,W) float32 z-depth of frame 0 in metres."""
    depth1: torch.Tensor | None = None
    """(H,W) float32 z-depth of frame 1 in metres."""
    dynamic: torch.Tensor | None = None
    """(H,W) bool, True on pixels of independently moving objects (their flow is not rigid)."""
    intrinsics_layer: torch.Tensor | None = None
    """(2,h,w) float32 TartanVO intrinsics layer K^c at the pose-network resolution, when a preprocessing step
    built it from the original camera (docs/design.md §2.1); None means "build it from `intrinsics`"."""
    meta: dict[str, Any] = field(default_factory=dict)
    """dataset, sequence, indices (i, j), timestamps (t0, t1), and any augmentation parameters applied."""

    @property
    def size(self) -> tuple[int, int]:
        """(H, W) of the images or flow."""
        ref = self.image0 if self.image0 is not None else self.flow
        if ref is None:
            raise ValueError("sample holds neither images nor flow")
        return tuple(ref.shape[-2:])

    def replace(self, **changes) -> "PairSample":
        """A new sample with some fields replaced (samples are never mutated in place)."""
        return replace(self, **changes)


TENSOR_FIELDS = tuple(f.name for f in fields(PairSample) if f.name != "meta")


def collate_pairs(samples: list[PairSample], stack=torch.stack, sample_type: type | None = None) -> PairSample:
    """Stack unbatched samples into one batched `PairSample` (or `sample_type`, a subclass); optional fields must
    be all present or all None. `stack(list of tensors) -> tensor` does the stacking (default `torch.stack`)."""
    if not samples:
        raise ValueError("cannot collate an empty list of samples")
    stacked = {}
    for name in TENSOR_FIELDS:
        values = [getattr(s, name) for s in samples]
        present = [v is not None for v in values]
        if all(present):
            stacked[name] = stack(values)
        elif any(present):
            raise ValueError(f"field '{name}' is set in some samples of the batch and None in others")
        else:
            stacked[name] = None
    return (sample_type or PairSample)(**stacked, meta=[s.meta for s in samples])
