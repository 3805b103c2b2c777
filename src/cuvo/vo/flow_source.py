"""Where `VORunner` takes each pair's flow from: the model's SEA-RAFT (the paper's CUVO) or OpenCV's DIS.

A flow source turns prepared frames into what the pose network needs, in two steps the runner calls:
`encode` once per frame (SEA-RAFT's feature encoder; DIS keeps the frames themselves, on the host where it runs)
and `pairs` once per batch of pairs (a `CUVOOutput`). `has_uncertainty` says whether the output's U is a
measurement (SEA-RAFT's) or a placeholder (DIS gives none: the runner then reports NaN and refines with uniform
weights).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from cuvo.errors import UserError
from cuvo.models.flow import FrameFeatures
from cuvo.vo.dis import check_preset, pose_on_dis_flow

FLOW_SOURCES = ("model", "dis")
"""The names of the flow sources: the model's SEA-RAFT, or OpenCV's DIS (beyond the paper)."""
DEFAULT_DIS_PRESET = "ultrafast"


@dataclass(frozen=True)
class ModelFlow:
    """The model's own SEA-RAFT: the paper's CUVO."""

    name = "model"
    has_uncertainty = True
    uses_model_flow = True
    """The model's flow network runs (so `flow_iters` and SEA-RAFT's weights apply)."""

    def describe_preset(self) -> str | None:
        return None

    def encode(self, runner, images: torch.Tensor) -> FrameFeatures:
        """(B,3,H,W) prepared frames (host) -> their `FrameFeatures` on the runner's device."""
        return runner.model.encode(images.to(runner.device, non_blocking=True), runner.flow_iters, runner.precision,
                                   channels_last=runner.channels_last)

    def cat(self, frames: list) -> FrameFeatures:
        """Encoded frames (each from `encode`) as one batch, in order."""
        return FrameFeatures.cat(frames)

    def pairs(self, runner, first: FrameFeatures, second: FrameFeatures, intrinsics: torch.Tensor):
        """Batched pairs (B,...) with (B,4) intrinsics in network pixels -> `CUVOOutput`."""
        # only the last iteration is upsampled (all_flows=False): the pose network reads the final flow
        return runner.model.pair(first, second, intrinsics.to(runner.device), runner.flow_iters, all_flows=False,
                                 precision=runner.precision)


@dataclass(frozen=True)
class DISFlow:
    """OpenCV's DIS flow on the prepared frames (`cuvo.vo.dis`), beyond the paper: for models without usable
    flow weights. The pose network runs without C and with a constant U."""

    preset: str = DEFAULT_DIS_PRESET
    """A key of `cuvo.vo.dis.PRESETS`."""
    name = "dis"
    has_uncertainty = False
    uses_model_flow = False

    def __post_init__(self):
        check_preset(self.preset)

    def describe_preset(self) -> str | None:
        return self.preset

    def encode(self, runner, images: torch.Tensor) -> torch.Tensor:
        """(B,3,H,W) prepared frames, kept on the host (DIS runs there)."""
        return images

    def cat(self, frames: list) -> torch.Tensor:
        return torch.cat(frames)

    def pairs(self, runner, first: torch.Tensor, second: torch.Tensor, intrinsics: torch.Tensor):
        return pose_on_dis_flow(runner.model, first, second, intrinsics, self.preset, runner.precision.name)


FlowSource = ModelFlow | DISFlow


def flow_source(name: str = "model", dis_preset: str | None = None) -> FlowSource:
    """The flow source called `name` (`FLOW_SOURCES`); `dis_preset` only with "dis" (default ultrafast)."""
    if name == "model":
        return ModelFlow()
    if name == "dis":
        return DISFlow(dis_preset or DEFAULT_DIS_PRESET)
    raise UserError(f"unknown flow source {name!r}; choose one of {', '.join(FLOW_SOURCES)}")
