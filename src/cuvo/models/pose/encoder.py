"""TartanVO's CNN encoder: `firstconv` and the residual stages `layer1..layer5` (docs/design.md §3.2).

Input (B,4,H,W) = [flow u, flow v (×0.05, 1/4 resolution), K_x, K_y]; six stages of stride 2 each. TartanVO's
widths (the defaults; other widths, e.g. `PoseNetConfig.for_variant(v, width_multiplier=0.5)`, keep the
layout and the parameter names but not TartanVO's weights):

| stage     | blocks | channels | size at 112x160 |
|-----------|--------|----------|-----------------|
| firstconv | 3 conv | 32       | 56x80           |
| layer1    | 3      | 64       | 28x40           |
| layer2    | 4      | 128      | 14x20           |
| layer3    | 6      | 128      | 7x10            |
| layer4    | 7      | 256      | 4x5             |
| layer5    | 3      | 256      | 2x3             |
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Mapping, Sequence

import torch
from torch import nn

from cuvo.errors import UserError
from cuvo.models.pose.blocks import conv_relu, residual_stage

STAGES = ("firstconv", "layer1", "layer2", "layer3", "layer4", "layer5")
"""Encoder stage names, in order (also the official parameter-name prefixes)."""

STAGE_CHANNELS = {"firstconv": 32, "layer1": 64, "layer2": 128, "layer3": 128, "layer4": 256, "layer5": 256}
"""Output channels of each stage in TartanVO (the default widths)."""

TARTANVO_FIRSTCONV_CHANNELS = 32
"""TartanVO's `firstconv` width."""

TARTANVO_STAGE_CHANNELS = (64, 128, 128, 256, 256)
"""TartanVO's `layer1..layer5` widths."""

TARTANVO_STAGE_BLOCKS = (3, 4, 6, 7, 3)
"""TartanVO's residual blocks per stage `layer1..layer5`."""

INPUT_CHANNELS = 4
"""flow u, flow v, K_x, K_y."""


def stage_size(size: int, stage: str) -> int:
    """Spatial size (H or W) of a stage's output for an input of `size` pixels (each stage: ceil(x/2))."""
    for name in STAGES:
        size = (size - 1) // 2 + 1
        if name == stage:
            return size
    raise KeyError(stage)


def _positive_int(value) -> int | None:
    if isinstance(value, bool):
        return None
    try:
        value = operator.index(value)
    except TypeError:
        return None
    return value if value >= 1 else None


def check_widths(firstconv_channels: int, stage_channels: Sequence[int],
                 stage_blocks: Sequence[int]) -> tuple[int, tuple[int, ...], tuple[int, ...]]:
    """Raise `UserError` unless the encoder widths and block counts are positive integers, five stages each;
    -> them as (int, tuple, tuple)."""
    first = _positive_int(firstconv_channels)
    if first is None:
        raise UserError(f"firstconv_channels must be a positive integer, got {firstconv_channels!r}")
    checked = []
    for name, values in (("stage_channels", stage_channels), ("stage_blocks", stage_blocks)):
        items = tuple(values) if hasattr(values, "__iter__") and not isinstance(values, (str, bytes)) else (values,)
        ints = tuple(_positive_int(v) for v in items)
        if len(ints) != 5 or None in ints:
            raise UserError(f"{name} needs 5 positive integers (layer1..layer5), got {values!r}")
        checked.append(ints)
    return first, checked[0], checked[1]


class TartanVOEncoder(nn.Module):
    """`firstconv` + `layer1..layer5` of TartanVO's `VOFlowRes`, with the official parameter names.

    Used as the base class of the TartanVO and CUVO pose networks, so that their state dicts keep the official
    names (`firstconv.0.0.weight`, `layer1.0.conv1.0.weight`, ...) at the top level. The widths default to
    TartanVO's; `stage_widths` maps each stage name to its output channels.
    """

    def __init__(self, firstconv_channels: int = TARTANVO_FIRSTCONV_CHANNELS,
                 stage_channels: Sequence[int] = TARTANVO_STAGE_CHANNELS,
                 stage_blocks: Sequence[int] = TARTANVO_STAGE_BLOCKS):
        super().__init__()
        c0, stage_channels, stage_blocks = check_widths(firstconv_channels, stage_channels, stage_blocks)
        self.stage_widths: dict[str, int] = dict(zip(STAGES, (c0, *stage_channels)))
        self.stage_blocks: tuple[int, ...] = tuple(stage_blocks)
        self.firstconv = nn.Sequential(
            conv_relu(INPUT_CHANNELS, c0, 3, 2, 1),
            conv_relu(c0, c0, 3, 1, 1),
            conv_relu(c0, c0, 3, 1, 1),
        )
        previous = c0
        for name, width, blocks in zip(STAGES[1:], stage_channels, stage_blocks):
            setattr(self, name, residual_stage(previous, width, blocks))
            previous = width

    @property
    def is_tartanvo_layout(self) -> bool:
        """True when the widths and block counts are TartanVO's (its weights fit)."""
        return (tuple(self.stage_widths.values()) == tuple(STAGE_CHANNELS.values())
                and self.stage_blocks == TARTANVO_STAGE_BLOCKS)

    def encoder_layout(self) -> dict:
        """`firstconv_channels`, `stage_channels`, `stage_blocks` of this encoder (the constructor's arguments)."""
        widths = tuple(self.stage_widths.values())
        return {"firstconv_channels": widths[0], "stage_channels": widths[1:], "stage_blocks": self.stage_blocks}

    def encode(
        self, x: torch.Tensor, fuse: Mapping[str, Callable[[torch.Tensor], torch.Tensor]] | None = None
    ) -> list[torch.Tensor]:
        """Run the six stages; (B,4,H,W) -> list of the six stage outputs (B,C_s,H_s,W_s), in `STAGES` order.

        `fuse` maps a stage name to a function applied to that stage's output before the next stage (CUVO puts
        the context attention there); the listed output is the fused one.
        """
        features = []
        for name in STAGES:
            x = getattr(self, name)(x)
            if fuse is not None and name in fuse:
                x = fuse[name](x)
            features.append(x)
        return features
