"""SEA-RAFT frame by frame: each frame is prepared and feature-encoded once, then used by every pair it is in.

    frame0 = encode_frame(net, image0, iters)          # (B,3,H,W) in [0,255] -> FrameFeatures
    frame1 = encode_frame(net, image1, iters)
    out = pair_flow(net, frame0, frame1, iters)        # == net(image0, image1, iters), bit for bit

For frames f_0 .. f_{N-1}, pair (f_i, f_{i+1}) needs the feature-encoder output of both frames; keeping each
frame's `FrameFeatures` makes N frames cost N feature-encoder passes instead of 2(N-1). The context encoder
sees both images of a pair and runs once per pair. `encode_frame` + `pair_flow` run exactly the computation
of `SEARAFT.forward` (or of the inference engine's, `cuvo.models.flow.accelerate`), so the flows are equal
to a pairwise call. `net` is a `SEARAFT` or its engine (`accelerate(model, precision)`); the caller chooses
grad / inference mode. `cuvo.models.cuvo.CUVO.encode` / `CUVO.pair` are the same API on the whole model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from cuvo.errors import UserError
from cuvo.models.flow.padder import InputPadder
from cuvo.models.flow.searaft import FlowOutput


@dataclass(frozen=True)
class FrameFeatures:
    """A batch of B frames encoded once for SEA-RAFT (the per-frame half of a pair)."""

    image: torch.Tensor
    """(B,3,H',W') the prepared image: normalised to [-1,1], padded to H', W' multiples of 8, model dtype."""
    features: torch.Tensor | None
    """(B,C,H'/8,W'/8) the feature encoder's output (C = `config.feature_dim`, 256 for S and M); None when
    encoded for 0 refinement iterations."""
    padder: InputPadder
    """The padding of the original (H, W) frames."""

    @property
    def size(self) -> tuple[int, int]:
        """(H, W) of the original frames."""
        return self.padder.height, self.padder.width

    @property
    def batch(self) -> int:
        """B."""
        return int(self.image.shape[0])

    def __getitem__(self, index: slice) -> FrameFeatures:
        """The frames `index` (a slice of the batch), e.g. `frames[-1:]` for the last one."""
        if not isinstance(index, slice):
            raise TypeError(f"FrameFeatures: index with a slice (frames[i:i+1]), got {type(index).__name__}")
        features = None if self.features is None else self.features[index]
        return FrameFeatures(self.image[index], features, self.padder)

    @staticmethod
    def cat(frames: Sequence[FrameFeatures]) -> FrameFeatures:
        """The frames of `frames` as one batch, in order (all of one size and all with or without features)."""
        if not frames:
            raise ValueError("FrameFeatures.cat: no frames")
        first = frames[0]
        if any(f.size != first.size for f in frames):
            raise UserError(f"FrameFeatures.cat: frames of sizes {sorted({f.size for f in frames})} differ")
        if len({f.features is None for f in frames}) != 1:
            raise UserError("FrameFeatures.cat: some frames were encoded without features (0 iterations)")
        features = None if first.features is None else torch.cat([f.features for f in frames])
        return FrameFeatures(torch.cat([f.image for f in frames]), features, first.padder)


def encode_frame(net, image: torch.Tensor, iters: int | None = None,
                 memory_format: torch.memory_format = torch.contiguous_format) -> FrameFeatures:
    """`image` (B,3,H,W) RGB in [0,255] -> its `FrameFeatures` for `net` (a `SEARAFT` or its engine).

    `iters` (default the network's): refinement iterations the frame will be used with; at 0 the feature
    encoder is skipped (`features` None), as `SEARAFT.forward` skips it. `memory_format`: the prepared
    image's (NHWC for a model converted to it)."""
    if not isinstance(image, torch.Tensor) or image.dim() != 4 or image.shape[1] != 3:
        shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
        raise UserError(f"SEA-RAFT: a frame must be a (B,3,H,W) RGB tensor, got {shape}")
    iters = net.check_iters(iters)
    padder = net.padder_for(image.shape[-2:])
    prepared = net.prepare_image(image, padder)
    if memory_format != torch.contiguous_format:  # prepare_image's output is contiguous already
        prepared = prepared.contiguous(memory_format=memory_format)
    return FrameFeatures(prepared, net.encode_features(prepared) if iters > 0 else None, padder)


def pair_flow(net, first: FrameFeatures, second: FrameFeatures, iters: int | None = None,
              intermediate: bool = True) -> FlowOutput:
    """The flow from `first` to `second` (B frames each, encoded by `encode_frame`) -> `FlowOutput`.

    `iters` (default the network's) refinement iterations; `intermediate` upsamples every iteration (True) or
    only the last (False; see `SEARAFT.forward`)."""
    iters = net.check_iters(iters)
    for name, frame in (("first", first), ("second", second)):
        if not isinstance(frame, FrameFeatures):
            raise TypeError(f"pair_flow: {name} must be FrameFeatures (see encode_frame), got {type(frame).__name__}")
    if first.image.shape != second.image.shape or first.size != second.size:
        raise UserError(f"SEA-RAFT: the pair's frames differ: {first.batch} of {first.size[0]}x{first.size[1]} "
                        f"and {second.batch} of {second.size[0]}x{second.size[1]}")
    if iters > 0 and (first.features is None or second.features is None):
        raise UserError(f"SEA-RAFT: {iters} iterations need frames encoded with features (encoded for 0 iterations)")
    return net.estimate(first.image, second.image, first.features, second.features, first.padder, iters,
                        intermediate)
