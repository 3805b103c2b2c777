"""The full CUVO model (paper Fig. 1): frozen SEA-RAFT -> flow, uncertainty U, context C -> pose network.

    model = CUVO(CUVOConfig(variant="full"))                  # or flow_net=cuvo.weights.load_searaft(...)
    model.init_pose_from(posenet_state_dict("stage1.pt"))     # stage 2: encoder + global heads (cuvo.weights.tartanvo)
    out = model(image0, image1, intrinsics)                   # (B,3,448,640) in [0,255], (B,4)
    out.pose (B,6) network encoding; out.T_c0_c1 (B,4,4) OpenCV frame, translation up to scale

    frame0, frame1 = model.encode(image0), model.encode(image1)   # the pair API: per-frame work, once a frame
    out = model.pair(frame0, frame1, intrinsics)                  # == model(image0, image1, intrinsics), exactly

    small = CUVOConfig(variant="full", image_size=(224, 320),
                       pose=PoseNetConfig.for_variant("full", width_multiplier=0.5))   # 1/2 -> 112x160

Pose-network inputs from the SEA-RAFT outputs (docs/design.md §2.1, §3.1), with d = `config.downscale` (the
flow-network input `config.image_size` over the 112x160 pose input: 4 in the paper):
- flow: the final flow (B,2,H,W) resized bilinearly to 1/d (TartanVO's `DownscaleFlow` rule), × 0.05 (values
  stay pixels of the flow-network input × 0.05, so a model must run at the `image_size` it was trained at);
- K^c: TartanVO's intrinsics layer for the (H,W) images, at 1/d;
- U: `mol_uncertainty(infos[-1], mode)` (B,1,H,W), average-pooled to 1/d;
- C: SEA-RAFT's `hidden` (recurrent state after the last update, 128 x H/8 x W/8), or its `context`; the
  context attention derives its stride from C's and the stage's sizes (2 at d = 4, 1 at d = 2 for `layer1`).
SEA-RAFT runs under `torch.no_grad()` with `requires_grad=False` parameters and stays in eval mode.

The pair API is how everything outside the model runs it (the VO runner, the profiler, the benchmarks):
`encode(image) -> FrameFeatures` is the per-frame work (the prepared image and SEA-RAFT's feature-encoder
output), kept and reused by both pairs a frame belongs to; `pair(first, second, intrinsics) -> CUVOOutput`
is the rest (context encoder, refinement, pose network) on one pair or a batch of pairs
(`FrameFeatures.cat`, slices). `pair` is `pose_from_flow(flow(first, second), intrinsics)`, its SEA-RAFT and
pose halves; `forward` is `pair(encode(image0), encode(image1), intrinsics)`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import torch
from torch import nn

from cuvo.errors import UserError
from cuvo.models.flow import SEARAFT, FlowOutput, FrameFeatures, encode_frame, mol_uncertainty, pair_flow
from cuvo.models.flow.accelerate import accelerate
from cuvo.models.flow.accelerate.precision import Precision
from cuvo.models.pose.config import SWITCHES, VARIANTS, PoseNetConfig
from cuvo.models.pose.encoding import encoding_to_motion
from cuvo.models.provenance import WeightsRecord
from cuvo.models.pose.heads import check_pose_input_size
from cuvo.models.pose.inputs import (
    NETWORK_SIZE,
    flow_input,
    intrinsics_layer,
    pose_downscale,
    uncertainty_input,
)
from cuvo.models.pose.posenet import PoseNet, PoseNetOutput
from cuvo.models.pose.precision import run_pose_net
from cuvo.schema import checked_fields, from_dict, to_dict

CONTEXT_SOURCES = ("hidden", "context")
UNCERTAINTY_MODES = ("paper", "exact")


@dataclass(frozen=True)
class CUVOConfig:
    """The full CUVO model."""

    variant: Literal[VARIANTS] = "full"
    """Table VI variant: "baseline", "context" (+C), "uncertainty" (+U) or "full"."""
    flow_variant: str = "S"
    """SEA-RAFT variant ("S": the paper's 8.8 M flow network, or "M")."""
    flow_iters: int = 4
    """SEA-RAFT refinement iterations."""
    uncertainty_mode: Literal[UNCERTAINTY_MODES] = "paper"
    """U from the MoL head: "paper" (Eq. 1 as written) or "exact" (mixture variance)."""
    context_source: Literal[CONTEXT_SOURCES] = "hidden"
    """C: "hidden" (SEA-RAFT's final recurrent state, the paper's "final output feature") or "context"."""
    image_size: tuple[int, int] = NETWORK_SIZE
    """(H, W) of the flow-network input (the paper: 448x640). It must be the 112x160 pose input times one integer
    d >= 1 (`downscale`); frames are preprocessed to it, and a model runs at the size it was trained at (flow
    values are pixels of this input × 0.05)."""
    pose: PoseNetConfig | None = None
    """Pose-network options; None = `PoseNetConfig.for_variant(variant)`. Its +C/+U switches must match."""

    def __post_init__(self):
        if isinstance(self.pose, Mapping):
            object.__setattr__(self, "pose", self.implied({"variant": self.variant, "pose": self.pose})["pose"])
        for name, value in checked_fields(self).items():  # types and choices, as for a config file
            object.__setattr__(self, name, value)
        pose_downscale(self.image_size)
        if self.pose is None:
            object.__setattr__(self, "pose", PoseNetConfig.for_variant(self.variant))
        if self.pose.variant != self.variant:
            raise UserError(f"pose config is the {self.pose.variant!r} variant but the model is {self.variant!r}")

    @property
    def downscale(self) -> int:
        """d: the pose input is the flow-network input `image_size` / d (4 for 448x640, 2 for 224x320)."""
        return pose_downscale(self.image_size)

    @property
    def pose_input_size(self) -> tuple[int, int]:
        """(H, W) of the pose input at `image_size`: always 112x160."""
        return (self.image_size[0] // self.downscale, self.image_size[1] // self.downscale)

    @classmethod
    def implied(cls, data: dict) -> dict:
        """`data` with what `variant` implies filled in: the pose network's `use_context`/`use_uncertainty`
        when `pose` is a mapping that leaves them out (`cuvo.schema` calls this before checking a mapping)."""
        pose, switches = data.get("pose"), SWITCHES.get(data.get("variant", cls.variant))
        if isinstance(pose, Mapping) and switches is not None:
            data = {**data, "pose": {"use_context": switches[0], "use_uncertainty": switches[1], **pose}}
        return data

    def to_dict(self) -> dict:
        """A plain (JSON/YAML-able) dict of every field, the pose config nested under "pose" (`from_dict`
        reverses it)."""
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping, prefix: str = "") -> CUVOConfig:
        """The config from a dict of its fields (missing ones take their defaults, lists are accepted for
        tuples), checked by `cuvo.schema`. `pose` may be a dict of `PoseNetConfig` fields; its
        `use_context`/`use_uncertainty` default to the `variant`'s (`implied`). An unknown key or a wrong type,
        here or in `pose`, is a `ConfigError` naming it."""
        return from_dict(cls, data, prefix)


@dataclass
class CUVOOutput:
    """What `CUVO.forward` returns (B = batch; H x W = flow input; pose input H/d x W/d, d = `config.downscale`,
    written 1/4 below as in the paper)."""

    pose: torch.Tensor
    """(B,6) final pose in the network encoding (NED axes / POSE_STD)."""
    T_c0_c1: torch.Tensor
    """(B,4,4) float64 the motion in the OpenCV frame (maps frame-1 points into frame 0), translation up to
    scale; decoded from `pose` in float64 whatever precision the networks ran in."""
    pose_global: torch.Tensor
    """(B,6) global-branch pose."""
    pose_local: torch.Tensor | None
    """(B,6) uncertainty-selected local pose (None for baseline / context)."""
    pixel_pose: torch.Tensor | None
    """(B,6,H/4,W/4) decoder output `[T_P, R_P]` (None for baseline / context)."""
    uncertainty_T: torch.Tensor | None
    """(B,3,H/4,W/4) `U^T` (None for baseline / context)."""
    uncertainty_R: torch.Tensor | None
    """(B,3,H/4,W/4) `U^R` (None for baseline / context)."""
    patch_weights: torch.Tensor | None
    """(B,6,H/4k,W/4k) selection weights, translation then rotation (None for baseline / context)."""
    flow: torch.Tensor
    """(B,2,H,W) SEA-RAFT's final flow (pixels)."""
    flows: list[torch.Tensor]
    """SEA-RAFT's flows: every iteration's (index 0 = initial regressed flow) with `all_flows=True`, else
    only the final one."""
    infos: list[torch.Tensor]
    """SEA-RAFT's MoL heads (B,4,H,W), one per entry of `flows`."""
    uncertainty: torch.Tensor
    """(B,1,H,W) U at full resolution."""
    context: torch.Tensor
    """(B,128,H/8,W/8) C (the selected SEA-RAFT feature)."""
    flow_input: torch.Tensor
    """(B,2,H/4,W/4) the pose network's flow input (× 0.05)."""
    intrinsics_layer: torch.Tensor
    """(B,2,H/4,W/4) K^c."""
    pose_output: PoseNetOutput = field(repr=False, default=None)
    """The pose network's full output."""


class CUVO(nn.Module):
    """SEA-RAFT (frozen) + CUVO pose network.

    Args:
        config: a `CUVOConfig` (default: the full model with SEA-RAFT-S).
        flow_net: a prebuilt SEA-RAFT (e.g. `cuvo.weights.load_searaft(path)`); default: a fresh one of
            `config.flow_variant`. It is frozen here.
    """

    def __init__(self, config: CUVOConfig | None = None, flow_net: nn.Module | None = None):
        super().__init__()
        self.config = config = config or CUVOConfig()
        if flow_net is None:
            flow_net = SEARAFT(config.flow_variant)
        self.flow_net = flow_net
        self.flow_net.requires_grad_(False)
        self.flow_net.eval()
        self.pose_net = PoseNet(config.pose)
        self.weights_record: WeightsRecord | None = None
        """Where the weights came from (set by the loaders of `cuvo.weights`); None for a model built in code."""
        self.engine_paths: dict = {}
        """{precision: `cuvo.models.flow.accelerate.tune.EnginePath`}: a measured SEA-RAFT path that replaces
        the engine's default for that precision (`use_engine_path`; empty: the defaults)."""

    def use_engine_path(self, precision: str, path) -> None:
        """Run SEA-RAFT through `path` (an `EnginePath`, e.g. `tune(...).path`) whenever `precision` is asked
        for; the path's own precision is what then runs (a tuned "bf16" may be an fp32 path)."""
        self.engine_paths[precision] = path

    @property
    def variant(self) -> str:
        """`baseline`, `context`, `uncertainty` or `full`."""
        return self.config.variant

    def train(self, mode: bool = True) -> CUVO:
        """Set the pose network's mode; SEA-RAFT always stays in eval mode (it is frozen)."""
        super().train(mode)
        self.flow_net.eval()
        return self

    def trainable_parameters(self):
        """The pose network's parameters (SEA-RAFT is frozen)."""
        return self.pose_net.parameters()

    def init_pose_from(self, source) -> None:
        """Stage-2 initialisation: encoder + global heads from a stage-1 or TartanVO pose-network state dict
        (see `PoseNet.load_global_from`). The new modules keep their initialisation."""
        self.pose_net.load_global_from(source)

    def forward(self, image0: torch.Tensor, image1: torch.Tensor, intrinsics: torch.Tensor,
                flow_iters: int | None = None, all_flows: bool = False,
                precision: Precision | str = "fp32") -> CUVOOutput:
        """image0, image1 (B,3,H,W) RGB in [0,255] at the network size `config.image_size` (paper: 448x640; H, W
        multiples of d = `config.downscale`, of 8d for the +U variants, and a 1/d size the FC heads take);
        intrinsics (B,4) `fx, fy, cx, cy` of these images. Returns a `CUVOOutput`:
        `pair(encode(image0), encode(image1), intrinsics)`.

        `all_flows=True` also upsamples SEA-RAFT's intermediate iterations into `flows`/`infos` (for
        inspection); by default only the final flow is, the only one the pose network reads. The frozen SEA-RAFT
        runs through the inference engine (`cuvo.models.flow.accelerate`); `precision` (a `Precision`, or its
        name "fp32" / "bf16") "bf16" runs both networks' matrix work in bfloat16 where it keeps the accuracy
        (`cuvo.models.flow.accelerate.resolve_precision` turns "auto" into one of them for a device)."""
        for name, image in (("image0", image0), ("image1", image1)):
            _check_image(name, image)
        if image0.shape != image1.shape:
            raise UserError(f"CUVO: image0 {tuple(image0.shape)} and image1 {tuple(image1.shape)} differ in shape")
        B, _, H, W = image0.shape
        _check_intrinsics(intrinsics, B)
        self.check_image_size(H, W)
        frame0 = self.encode(image0, flow_iters, precision)
        frame1 = self.encode(image1, flow_iters, precision)
        return self.pair(frame0, frame1, intrinsics, flow_iters, all_flows, precision)

    def encode(self, image: torch.Tensor, flow_iters: int | None = None, precision: Precision | str = "fp32",
               channels_last: bool = False) -> FrameFeatures:
        """The per-frame half of a pair: image (B,3,H,W) RGB in [0,255] at the network size -> `FrameFeatures`
        (the prepared image (B,3,H',W') and SEA-RAFT's feature-encoder output (B,256,H'/8,W'/8), H', W' = H, W
        padded to multiples of 8), to be passed to `pair` as the first or second frame of any pair.

        `flow_iters` (default `config.flow_iters`): the iterations the frame will be used with; at 0 the feature
        encoder is skipped. `precision` as in `forward` (`Precision(emulate=True)`: bf16 numbers on float32
        tensors, for hardware without bf16 kernels); `channels_last`: the prepared image in NHWC memory format
        (for a model converted with `.to(memory_format=torch.channels_last)`). Use the same `flow_iters` and
        `precision` for `pair`."""
        _check_image("image", image)
        self.check_image_size(*image.shape[-2:])
        with torch.no_grad():
            memory_format = torch.channels_last if channels_last else torch.contiguous_format
            return encode_frame(self._flow_engine(precision), image, self._flow_iters(flow_iters),
                                memory_format=memory_format)

    def pair(self, first: FrameFeatures, second: FrameFeatures, intrinsics: torch.Tensor,
             flow_iters: int | None = None, all_flows: bool = False,
             precision: Precision | str = "fp32") -> CUVOOutput:
        """The per-pair half: B pairs (`first[b]`, `second[b]`), each frame from `encode` (a batch of pairs by
        `FrameFeatures.cat` and slices), intrinsics (B,4) `fx, fy, cx, cy` of the (H, W) images -> `CUVOOutput`.

        `pose_from_flow(flow(first, second), intrinsics)`; the options are `forward`'s."""
        for name, frame in (("first", first), ("second", second)):
            if not isinstance(frame, FrameFeatures):
                raise TypeError(f"CUVO.pair: {name} must be FrameFeatures (see CUVO.encode), got {type(frame).__name__}")
        _check_intrinsics(intrinsics, first.batch)
        self.check_image_size(*first.size)
        flow_out = self.flow(first, second, flow_iters, all_flows, precision)
        return self.pose_from_flow(flow_out, intrinsics, precision)

    def flow(self, first: FrameFeatures, second: FrameFeatures, flow_iters: int | None = None,
             all_flows: bool = False, precision: Precision | str = "fp32") -> FlowOutput:
        """The SEA-RAFT half of `pair`: the flow of B pairs from `encode` -> `FlowOutput` (flow (B,2,H,W))."""
        with torch.no_grad():
            return pair_flow(self._flow_engine(precision), first, second, self._flow_iters(flow_iters),
                             intermediate=all_flows)

    def _flow_engine(self, precision: Precision | str):
        """SEA-RAFT through the inference engine in `precision` (the plain model where the engine is off), or
        through the path set by `use_engine_path` for that precision."""
        precision = as_precision(precision)
        path = None if precision.emulate else self.engine_paths.get(precision.name)
        if path is not None:
            return path.engine(self.flow_net)
        return accelerate(self.flow_net, precision.name, emulate=precision.emulate)

    def _flow_iters(self, flow_iters: int | None) -> int:
        return self.config.flow_iters if flow_iters is None else flow_iters

    def check_image_size(self, H: int, W: int) -> None:
        """Raise `UserError` unless (H, W) images fit this model: multiples of d = `config.downscale`, a 1/d
        size the FC heads take, and multiples of d·patch for the +U variants."""
        d = self.config.downscale
        size = f"{self.config.image_size[0]}x{self.config.image_size[1]}"
        if H % d or W % d:
            raise UserError(f"CUVO: image size {H}x{W} must be a multiple of {d} (the downscale of image_size {size})")
        check_pose_input_size(H // d, W // d, self.pose_net.stage_widths["layer5"])
        k = self.pose_net.config.patch_size
        if self.pose_net.config.use_uncertainty and ((H // d) % k or (W // d) % k):
            raise UserError(f"CUVO: the {H // d}x{W // d} pose input of {H}x{W} images does not split "
                            f"into {k}x{k} selection patches (H, W must be multiples of {d * k})")

    def pose_from_flow(self, flow_out: FlowOutput, intrinsics: torch.Tensor,
                       precision: Precision | str = "fp32") -> CUVOOutput:
        """The pose half of `pair` on SEA-RAFT outputs (`flow`'s, or computed elsewhere): `flow_out` a
        `FlowOutput` with flow (B,2,H,W); intrinsics (B,4) of the (H, W) images. U from the last MoL head, flow and K^c at 1/d, C = hidden or context. `precision`
        "bf16" runs the pose network's matrix work in bfloat16 (`cuvo.models.pose.precision`; outputs float32)."""
        d = self.config.downscale
        H, W = flow_out.flow.shape[-2:]
        with torch.no_grad():
            U = mol_uncertainty(flow_out.infos[-1], mode=self.config.uncertainty_mode)
        context = flow_out.hidden if self.config.context_source == "hidden" else flow_out.context

        dtype = next(self.pose_net.parameters()).dtype
        f_in = flow_input(flow_out.flow.to(dtype), downscale=d)
        k_in = intrinsics_layer(intrinsics, (H, W), downscale=d, dtype=dtype).to(f_in.device)
        pose_out = run_pose_net(
            self.pose_net, f_in, k_in, precision=as_precision(precision).name,
            context=context.to(dtype) if self.pose_net.config.use_context else None,
            uncertainty=uncertainty_input(U.to(dtype), downscale=d) if self.pose_net.config.use_uncertainty else None,
        )
        return CUVOOutput(
            pose=pose_out.pose,
            T_c0_c1=encoding_to_motion(pose_out.pose.double()),
            pose_global=pose_out.pose_global,
            pose_local=pose_out.pose_local,
            pixel_pose=pose_out.pixel_pose,
            uncertainty_T=pose_out.uncertainty_T,
            uncertainty_R=pose_out.uncertainty_R,
            patch_weights=pose_out.patch_weights,
            flow=flow_out.flow,
            flows=flow_out.flows,
            infos=flow_out.infos,
            uncertainty=U,
            context=context,
            flow_input=f_in,
            intrinsics_layer=k_in,
            pose_output=pose_out,
        )


def as_precision(precision: Precision | str) -> Precision:
    """A `Precision` from itself or its name ("fp32", "bf16")."""
    return precision if isinstance(precision, Precision) else Precision(precision)


def _check_image(name: str, image) -> None:
    """`UserError` unless `image` is a (B,3,H,W) tensor."""
    if not isinstance(image, torch.Tensor) or image.ndim != 4 or image.shape[1] != 3:
        shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
        raise UserError(f"CUVO: {name} must be (B,3,H,W) RGB in [0,255], got {shape}")


def _check_intrinsics(intrinsics, batch: int) -> None:
    """`UserError` unless `intrinsics` is a (B,4) tensor."""
    if not isinstance(intrinsics, torch.Tensor) or tuple(intrinsics.shape) != (batch, 4):
        shape = tuple(intrinsics.shape) if isinstance(intrinsics, torch.Tensor) else type(intrinsics).__name__
        raise UserError(f"CUVO: intrinsics must be ({batch},4) fx, fy, cx, cy, got {shape}")
