"""Tensor-in, tensor-out wrappers of the parts of a CUVO model that export, with their example inputs.

- `PoseNetGraph`: the pose network, `(flow_input, intrinsics_layer[, context][, uncertainty]) -> pose`, all at
  the pose input size (H/d x W/d; context at 1/8 of the flow-network input). Inputs the variant does not use
  are left out of the signature.
- `FullModelGraph`: SEA-RAFT + pose network, `(image0, image1, intrinsics) -> (pose, flow, uncertainty)`:
  images (B,3,H,W) RGB in [0,255] at the network size, intrinsics (B,4) `fx, fy, cx, cy` of those images;
  pose (B,6) in the network encoding (`cuvo.models.pose.encoding.encoding_to_motion` gives `T_c0_c1`), flow
  (B,2,H,W) in pixels, uncertainty U (B,1,H,W).
Shapes are fixed at export (see docs/export.md for why).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

PARTS = ("pose", "full")


class PoseNetGraph(nn.Module):
    """The pose network as `forward(*inputs) -> pose (B,6)`."""

    def __init__(self, pose_net):
        super().__init__()
        self.pose_net = pose_net
        self.use_context = bool(pose_net.config.use_context)
        self.use_uncertainty = bool(pose_net.config.use_uncertainty)

    def forward(self, flow_input: torch.Tensor, intrinsics_layer: torch.Tensor, *maps: torch.Tensor) -> torch.Tensor:
        maps = list(maps)
        context = maps.pop(0) if self.use_context else None
        uncertainty = maps.pop(0) if self.use_uncertainty else None
        return self.pose_net(flow_input, intrinsics_layer, context=context, uncertainty=uncertainty).pose


class FullModelGraph(nn.Module):
    """SEA-RAFT + pose network as `forward(image0, image1, intrinsics) -> (pose, flow, uncertainty)`."""

    def __init__(self, model, flow_iters: int | None = None):
        super().__init__()
        self.model = model
        self.flow_iters = model.config.flow_iters if flow_iters is None else int(flow_iters)

    def forward(self, image0: torch.Tensor, image1: torch.Tensor, intrinsics: torch.Tensor):
        out = self.model(image0, image1, intrinsics, flow_iters=self.flow_iters)
        return out.pose, out.flow, out.uncertainty


@dataclass
class GraphSpec:
    """One graph to export: the module, example inputs and the names of its inputs and outputs."""

    name: str
    module: nn.Module
    inputs: tuple[torch.Tensor, ...]
    input_names: list[str]
    output_names: list[str]


def example_images(size: tuple[int, int], batch: int = 1, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Two (B,3,H,W) images in [0,255]: a smooth random pattern and the same shifted by 2 px (real flow)."""
    generator = torch.Generator().manual_seed(seed)
    H, W = size
    coarse = torch.rand(batch, 3, max(H // 8, 2), max(W // 8, 2), generator=generator) * 255
    image0 = torch.nn.functional.interpolate(coarse, size=(H, W), mode="bilinear", align_corners=False)
    return image0, torch.roll(image0, shifts=2, dims=-1)


def example_intrinsics(size: tuple[int, int], batch: int = 1) -> torch.Tensor:
    """(B,4) a pinhole camera with a 90° horizontal field of view for a (H, W) image."""
    H, W = size
    return torch.tensor([[W / 2.0, W / 2.0, (W - 1) / 2.0, (H - 1) / 2.0]]).repeat(batch, 1)


def graph_specs(model, parts=PARTS, size: tuple[int, int] | None = None, flow_iters: int | None = None,
                batch: int = 1) -> list[GraphSpec]:
    """The `GraphSpec`s of `parts` for a `CUVO` model at the network size `size` (default
    `cuvo.models.provenance.network_size(model)`)."""
    from cuvo.models.provenance import network_size

    model = model.eval()
    size = tuple(size or network_size(model))
    model.check_image_size(*size)
    image0, image1 = example_images(size, batch)
    intrinsics = example_intrinsics(size, batch)
    specs = []
    for part in parts:
        if part == "full":
            specs.append(GraphSpec("cuvo", FullModelGraph(model, flow_iters), (image0, image1, intrinsics),
                                   ["image0", "image1", "intrinsics"], ["pose", "flow", "uncertainty"]))
        elif part == "pose":
            with torch.no_grad():  # realistic pose-network inputs: the model's own on the example pair
                out = model(image0, image1, intrinsics, flow_iters=flow_iters)
            graph = PoseNetGraph(model.pose_net)
            inputs, names = [out.flow_input, out.intrinsics_layer], ["flow_input", "intrinsics_layer"]
            if graph.use_context:
                inputs.append(out.context)
                names.append("context")
            if graph.use_uncertainty:
                from cuvo.models.pose.inputs import uncertainty_input

                inputs.append(uncertainty_input(out.uncertainty, downscale=model.config.downscale))
                names.append("uncertainty")
            specs.append(GraphSpec("pose_net", graph, tuple(t.detach().contiguous() for t in inputs), names, ["pose"]))
        else:
            raise ValueError(f"unknown part {part!r}; choose from {PARTS}")
    return specs
