"""Sequence mode: flow between consecutive frames with each frame's feature map computed once.

For frames f_0 .. f_{N-1}, pair (f_i, f_{i+1}) needs the feature-encoder output of both frames; the output
of f_{i+1} is kept and reused as "image 1" of the next pair, so N frames cost N feature-encoder passes
instead of 2(N-1). The context encoder sees both images of a pair and runs once per pair. Every step runs
exactly the computation of a pairwise call, so the flows are identical to `model(f_i, f_{i+1})`.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch

from cuvo.errors import UserError
from cuvo.models.flow.searaft import SEARAFT, FlowOutput


class StreamingFlow:
    """Frame-by-frame flow for live use.

        stream = StreamingFlow(model)
        for frame in frames:              # (B, 3, H, W) in [0, 255], B independent streams
            out = stream.push(frame)      # None for the first frame, then the FlowOutput of (previous, frame)

    Args:
        model: a `SEARAFT` (call `.eval()` for inference; the caller chooses grad/inference mode), or anything
            with its `check_iters`, `padder_for`, `prepare_image`, `encode_features` and `estimate` (the
            inference engine of `cuvo.models.flow.accelerate`).
        iters: refinement iterations (default the model's).
        intermediate: upsample every iteration (True) or only the last (see `SEARAFT.forward`).
    """

    def __init__(self, model: SEARAFT, iters: int | None = None, intermediate: bool = True):
        self.model = model
        self.iters = model.check_iters(iters)
        self.intermediate = bool(intermediate)
        self.reset()

    def reset(self) -> None:
        """Forget the previous frame (the next push starts a new sequence)."""
        self._previous: tuple[torch.Tensor, torch.Tensor | None] | None = None
        self._shape: tuple[int, ...] | None = None
        self._padder = None

    def push(self, frame: torch.Tensor) -> FlowOutput | None:
        """Add a frame (B, 3, H, W); returns the flow from the previous frame to this one (None at first)."""
        if not isinstance(frame, torch.Tensor) or frame.dim() != 4 or frame.shape[1] != 3:
            shape = tuple(frame.shape) if isinstance(frame, torch.Tensor) else type(frame).__name__
            raise UserError(f"sequence mode: each frame must be a (B,3,H,W) RGB tensor, got {shape}")
        if self._shape is None:
            self._shape = tuple(frame.shape)
            self._padder = self.model.padder_for(frame.shape[-2:])
        elif tuple(frame.shape) != self._shape:
            raise UserError(f"sequence mode: frame shape {tuple(frame.shape)} differs from the first frame's {self._shape}")
        prepared = self.model.prepare_image(frame, self._padder)
        features = self.model.encode_features(prepared) if self.iters > 0 else None
        previous, self._previous = self._previous, (prepared, features)
        if previous is None:
            return None
        return self.model.estimate(previous[0], prepared, previous[1], features, self._padder, self.iters,
                                   self.intermediate)


def sequence_flows(model: SEARAFT, frames: torch.Tensor | Iterable[torch.Tensor], iters: int | None = None,
                   intermediate: bool = True) -> list[FlowOutput]:
    """Flows of all consecutive pairs of a sequence.

    Args:
        model: a `SEARAFT`.
        frames: (N, 3, H, W) tensor (one sequence) or an iterable of (B, 3, H, W) frames (B sequences).
        iters: refinement iterations (default the model's).
        intermediate: upsample every iteration (True) or only the last (see `SEARAFT.forward`).

    Returns:
        N - 1 `FlowOutput`s, entry i for (frame i, frame i+1).
    """
    if isinstance(frames, torch.Tensor):
        if frames.dim() != 4 or frames.shape[1] != 3:
            raise UserError(f"sequence mode: frames must be (N,3,H,W), got {tuple(frames.shape)}")
        frames = [frame[None] for frame in frames]
    stream = StreamingFlow(model, iters=iters, intermediate=intermediate)
    outputs = []
    for frame in frames:
        out = stream.push(frame)
        if out is not None:
            outputs.append(out)
    return outputs
