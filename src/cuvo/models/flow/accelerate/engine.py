"""`accelerate(model, precision)`: SEA-RAFT inference through the engine's kernels, on the model's own
parameters (nothing is copied or changed; parameter updates are followed).

    engine = accelerate(model, precision="bf16")     # "fp32", "bf16" or "auto"
    out = engine(image1, image2, iters=4)             # a FlowOutput, like model(image1, image2)
    encode_frame(engine, image1); pair_flow(engine, ...)  # frame by frame through the engine (`pairs`)

The engine computes what `SEARAFT` computes, in another order of operations (`encoder`, `refinement`,
`kernels`): equal to the plain modules up to float rounding in fp32 (the reference vectors hold both ways,
tested). In bf16 the matrix work of the feature encoder and of the refinement's motion encoder and ConvNeXt blocks
runs in bfloat16 with float32 accumulation; what carries sub-pixel information stays float32: the
coordinates, the correlation volume (built from the rounded features) and its lookup and sampling, the flow
accumulation, the flow/MoL head and the upsampling head with the convex upsampling, and the context
encoder, whose rounding reaches the initial hidden state and every iteration's context (`FP32_STAGES`; the
choice is measured in docs/searaft.md, Precision).

It is inference only: with autograd or autocast enabled, a model in training mode, or while the model is traced
for export, every call runs the plain model (which autocast handles).
`CUVO_ACCELERATE=0` in the environment, or `accelerate(..., enabled=False)`, turns all of it off:
`accelerate` then returns the plain model itself.
"""

from __future__ import annotations

import os

import torch

from cuvo.errors import UserError
from cuvo.models.flow.accelerate.corr import GemmGridCorrelationPyramid
from cuvo.models.flow.accelerate.derived import tracing
from cuvo.models.flow.accelerate.encoder import encode
from cuvo.models.flow.accelerate.kernels import conv
from cuvo.models.flow.accelerate.precision import FP32, Precision, resolve_precision
from cuvo.models.flow.accelerate.refinement import constant_context, flow_head, update, upsample_logits
from cuvo.models.flow.padder import InputPadder
from cuvo.models.flow.searaft import SEARAFT, FlowOutput, coords_grid

SWITCH = "CUVO_ACCELERATE"
"""Environment variable: "0" (or "off", "false") turns the engine off everywhere."""

STAGES = ("features", "context", "context_stem", "context_head", "refinement", "flow_head", "upsample")
"""The parts of the network a precision applies to: the feature encoder, the context encoder with
`init_conv`, within it its first convolution (`context_stem`) and its last two (`context_head`: the encoder's
final convolution and `init_conv`, which write the initial hidden state and the context; both stay float32
whenever `context` does), the motion encoder and ConvNeXt blocks, the flow/MoL head, the upsampling-weight
head."""

FP32_STAGES = frozenset({"context", "flow_head", "upsample"})
"""Stages that stay float32 in bf16 (measured: docs/searaft.md, Precision)."""


def acceleration_enabled() -> bool:
    """False when `CUVO_ACCELERATE` is set to 0 / off / false."""
    return os.environ.get(SWITCH, "1").strip().lower() not in ("0", "off", "false", "no")


def accelerate(model: SEARAFT, precision: str = "fp32", enabled: bool | None = None,
               emulate: bool = False, fp32_stages: frozenset[str] = FP32_STAGES) -> SEARAFT | AcceleratedSEARAFT:
    """The engine for `model` in `precision` ("fp32", "bf16" or "auto": bf16 only on hardware with native
    bfloat16 matrix units, see `resolve_precision`), or `model` itself where acceleration is off
    (`enabled=False`, or `CUVO_ACCELERATE=0` when `enabled` is None) and the precision is fp32.

    `emulate`: bf16 numbers on float32 tensors (`Precision`), for hardware without bf16 kernels.
    `fp32_stages`: the `STAGES` kept in float32 in bf16."""
    if not isinstance(model, SEARAFT):
        raise TypeError(f"accelerate: expected a SEARAFT, got {type(model).__name__}")
    device = next(model.parameters()).device
    name = resolve_precision(precision, device)
    on = acceleration_enabled() if enabled is None else bool(enabled)
    if not on and name == "fp32":
        return model
    unknown = set(fp32_stages) - set(STAGES)
    if unknown:
        raise UserError(f"accelerate: unknown stages {sorted(unknown)}; stages are {', '.join(STAGES)}")
    return AcceleratedSEARAFT(model, Precision(name, emulate=emulate and name == "bf16"), fused=on,
                              fp32_stages=frozenset(fp32_stages))


class AcceleratedSEARAFT:
    """A `SEARAFT`'s inference through the engine, with the model's interface (`forward`/`__call__`,
    `prepare_image`, `encode_features`, `estimate`, `padder_for`, `check_iters`, `config`).

    Args:
        model: the plain model (read, never changed).
        precision: the `Precision` of the matrix work.
        fused: the engine's kernels and reorderings (False: the plain modules, cast to `precision`; used
            only for bf16 with acceleration switched off).
        fp32_stages: `STAGES` kept in float32 when `precision` is bf16.
    """

    def __init__(self, model: SEARAFT, precision: Precision = FP32, fused: bool = True,
                 fp32_stages: frozenset[str] = FP32_STAGES):
        self.model = model
        self.precision = precision
        self.fused = fused
        self.fp32_stages = fp32_stages

    @property
    def config(self):
        return self.model.config

    def __repr__(self) -> str:
        return f"AcceleratedSEARAFT(precision={self.precision.key!r}, fused={self.fused})"

    def stage(self, name: str) -> Precision:
        """The precision of stage `name` (one of `STAGES`)."""
        return FP32 if name in self.fp32_stages else self.precision

    def _plain(self) -> bool:
        """Whether calls go to the plain model: autograd or autocast on, the model in training mode, or the
        model being traced for export (graphs of standard operators only)."""
        device = next(self.model.parameters()).device.type
        return (torch.is_grad_enabled() or self.model.training or torch.is_autocast_enabled(device)
                or tracing())

    # -- the model's interface ------------------------------------------------------------------------

    def check_iters(self, iters: int | None) -> int:
        return self.model.check_iters(iters)

    def padder_for(self, size) -> InputPadder:
        return self.model.padder_for(size)

    def prepare_image(self, image: torch.Tensor, padder: InputPadder) -> torch.Tensor:
        return self.model.prepare_image(image, padder)

    def __call__(self, image1: torch.Tensor, image2: torch.Tensor, iters: int | None = None,
                 intermediate: bool = True) -> FlowOutput:
        return self.forward(image1, image2, iters, intermediate)

    def forward(self, image1: torch.Tensor, image2: torch.Tensor, iters: int | None = None,
                intermediate: bool = True) -> FlowOutput:
        """`SEARAFT.forward` through the engine."""
        if self._plain():
            return self.model(image1, image2, iters, intermediate)
        iters = self.check_iters(iters)
        padder = self.model.check_pair(image1, image2)
        image1, image2 = self.prepare_image(image1, padder), self.prepare_image(image2, padder)
        features1 = self.encode_features(image1) if iters > 0 else None
        features2 = self.encode_features(image2) if iters > 0 else None
        return self.estimate(image1, image2, features1, features2, padder, iters, intermediate)

    def encode_features(self, prepared_image: torch.Tensor) -> torch.Tensor:
        """`SEARAFT.encode_features`: (B, 3, H', W') -> (B, 256, H'/8, W'/8) float32 (values rounded to the
        features stage's precision), channels-last."""
        if self._plain():
            return self.model.encode_features(prepared_image)
        precision = self.stage("features")
        if not self.fused:
            return self._plain_in(self.model.fnet, precision, prepared_image).float()
        return encode(self.model.fnet, prepared_image, precision).float()

    def estimate(self, image1: torch.Tensor, image2: torch.Tensor, features1: torch.Tensor | None,
                 features2: torch.Tensor | None, padder: InputPadder, iters: int, intermediate: bool = True) -> FlowOutput:
        """`SEARAFT.estimate` through the engine (same arguments and outputs; `hidden` and `context` float32)."""
        if self._plain():
            return self.model.estimate(image1, image2, features1, features2, padder, iters, intermediate)
        if not self.fused:
            return self._estimate_plain_cast(image1, image2, features1, features2, padder, iters, intermediate)
        model, dim = self.model, self.config.dim
        context_precision, refinement = self.stage("context"), self.stage("refinement")
        stem = FP32 if "context_stem" in self.fp32_stages else context_precision
        head = FP32 if "context_head" in self.fp32_stages else context_precision
        context_features = conv(model.init_conv, head.cast(encode(model.cnet, torch.cat([image1, image2], dim=1),
                                                                  context_precision, stem, head)), head)
        hidden, context = (refinement.cast(x).contiguous(memory_format=torch.channels_last)
                           for x in torch.split(context_features, [dim, dim], dim=1))

        flows, infos = [], []
        flow_8x, info_8x, upsample_mask = self._predict(hidden, upsample=intermediate or iters == 0)
        if upsample_mask is not None:
            model._append_upsampled(flows, infos, flow_8x, info_8x, upsample_mask, padder)
        if iters > 0:
            pyramid = GemmGridCorrelationPyramid(features1.float(), features2.float(), self.config.corr_levels,
                                                 self.config.radius)
            batch, _, height, width = flow_8x.shape
            coords0 = coords_grid(batch, height, width, device=flow_8x.device, dtype=flow_8x.dtype)
            constant = constant_context(model.update_block, context, refinement)  # the context's share, once
        for iteration in range(iters):
            corr = pyramid.lookup(coords0 + flow_8x)
            hidden = update(model.update_block, hidden, constant, corr, flow_8x, refinement)
            delta_flow, info_8x, upsample_mask = self._predict(hidden, upsample=intermediate or iteration == iters - 1)
            flow_8x = flow_8x + delta_flow
            if upsample_mask is not None:
                model._append_upsampled(flows, infos, flow_8x, info_8x, upsample_mask, padder)
        return FlowOutput(flow=flows[-1], flows=flows, infos=infos, hidden=hidden.float().contiguous(),
                          context=context.float().contiguous(), pads=padder.pads)

    def _predict(self, hidden: torch.Tensor, upsample: bool) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """`SEARAFT.predict` through the engine: flow update, info, mask logits (None without `upsample`),
        float32."""
        head = flow_head(self.model.flow_head, hidden, self.stage("flow_head"))
        upsample_mask = None
        if upsample:
            upsample_mask = upsample_logits(self.model.upsample_weight, hidden, self.stage("upsample")).mul_(0.25)
        return head[:, :2].float(), head[:, 2:].float(), upsample_mask

    # -- bf16 without the engine's kernels --------------------------------------------------------------

    @staticmethod
    def _plain_in(module: torch.nn.Module, precision: Precision, *inputs: torch.Tensor) -> torch.Tensor:
        """`module(*inputs)` under bf16 autocast where `precision` is bf16 (the plain modules' bf16)."""
        device = inputs[0].device.type
        with torch.autocast(device, dtype=torch.bfloat16, enabled=precision.reduced):
            return module(*inputs)

    def _estimate_plain_cast(self, image1, image2, features1, features2, padder, iters, intermediate) -> FlowOutput:
        """The plain model under bf16 autocast (acceleration switched off, precision bf16); its
        correlation lookup, flow accumulation and upsampling stay float32 (`SEARAFT.predict`)."""
        return self._plain_in(self.model.estimate, self.precision, image1, image2, features1, features2, padder,
                              iters, intermediate)
