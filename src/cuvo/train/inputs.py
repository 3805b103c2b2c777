"""From a (possibly augmented) training pair to what the network and the loss take.

Stage 1 (ground-truth flow): `stage1_inputs(sample, network_size)` -> the pose network's flow input
(flow × 0.05 at the 112x160 pose size: 1/4 of a 448x640 network, 1/d of a 112x160·d one), the intrinsics
layer K^c and the target encoding.

Samples at the network size (448x640) get exactly `cuvo.data.preprocess.pose_network_input` (bilinear 1/4
flow × 0.05 and TartanVO's K^c; a preprocessed `intrinsics_layer` is used when the sample carries one). A sample of
another size (H, W) — the smoke presets generate flow directly at the 112x160 pose size — is treated as a
camera that was resized from the network size: the flow is resized bilinearly to the pose size and its
vectors are rescaled to network-size pixels (u × W_net/W, v × H_net/H), and the intrinsics are mapped to the
network size with the resize rule `fx' = s·fx`, `cx' = (cx + 0.5)·s − 0.5`. At the network size both paths
are identical.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from cuvo.data.sample import PairSample
from cuvo.errors import UserError
from cuvo.geometry.camera import resize_intrinsics
from cuvo.models.pose.encoding import motion_to_encoding
from cuvo.models.pose.inputs import DOWNSCALE, FLOW_SCALE, NETWORK_SIZE, intrinsics_layer, pose_downscale


def all_finite(x: torch.Tensor) -> bool:
    """True when every value of `x` is finite. A finite sum proves it (NaN and ±inf propagate) and is ~20x
    faster than `isfinite(x).all()` on a 448x640 image; only a non-finite sum pays for the exact check."""
    return bool(torch.isfinite(x.sum())) or bool(torch.isfinite(x).all())




def network_downscale(network_size) -> int:
    """Flow-network size -> pose-input downscale: d when `network_size` is 112x160 times an integer d (448x640 -> 4,
    the bundled model's 112x160 -> 1), else TartanVO's 4 (other sizes keep the old 1/4 rule)."""
    try:
        return pose_downscale(tuple(network_size))
    except UserError:
        return DOWNSCALE


def pose_inputs_from_flow(flow: torch.Tensor, intrinsics: torch.Tensor, network_size=NETWORK_SIZE,
                          layer: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """(B,2,H,W) flow in pixels of its own grid, (B,4) intrinsics of that grid -> (flow input (B,2,h,w) × 0.05,
    K^c (B,2,h,w)) with (h, w) = network_size / 4. See the module docstring for sizes other than the network's.
    `layer` = a preprocessed K^c at (h, w) to use instead of the one built from `intrinsics`."""
    if flow.ndim != 4 or flow.shape[1] != 2:
        raise UserError(f"flow must be (B,2,H,W), got {tuple(flow.shape)}")
    H, W = flow.shape[-2:]
    Hn, Wn = network_size
    downscale = network_downscale(network_size)
    h, w = Hn // downscale, Wn // downscale
    sx, sy = Wn / W, Hn / H
    if (H, W) != (h, w):
        small = F.interpolate(flow, size=(h, w), mode="bilinear", align_corners=False, antialias=False)
    else:
        small = flow
    scale = torch.tensor([sx, sy], dtype=small.dtype, device=small.device).view(1, 2, 1, 1)
    flow_in = small * scale * FLOW_SCALE
    if layer is None:
        k_net = resize_intrinsics(intrinsics.to(torch.float64), sx, sy)
        layer = intrinsics_layer(k_net, (Hn, Wn), downscale, dtype=flow_in.dtype)
    elif tuple(layer.shape[-2:]) != (h, w):
        raise UserError(f"the sample's intrinsics_layer is {tuple(layer.shape[-2:])}, the pose input is {(h, w)}")
    return flow_in, layer.to(device=flow_in.device, dtype=flow_in.dtype)


def stage1_inputs(sample: PairSample, network_size=NETWORK_SIZE, zero_invalid: bool = True) -> dict[str, torch.Tensor]:
    """An unbatched stage-1 sample -> {"flow_input" (2,h,w), "intrinsics_layer" (2,h,w), "target" (6,)} float32.

    `zero_invalid`: flow is set to 0 where `sample.valid` is False. Raises ValueError for a non-finite flow in
    the valid region or a non-finite motion (reported as bad data by the caller).
    """
    if sample.flow is None:
        raise UserError("stage 1 needs ground-truth flow (the sample has none)")
    flow = sample.flow.to(torch.float32)
    valid = sample.valid
    if valid is not None:
        valid = valid.to(torch.bool)
        if not all_finite(flow[:, valid]):
            raise ValueError("non-finite flow values in the valid region")
        if zero_invalid:
            flow = torch.where(valid.unsqueeze(0), flow, torch.zeros_like(flow))
        else:
            flow = torch.nan_to_num(flow, nan=0.0, posinf=0.0, neginf=0.0)
    elif not all_finite(flow):
        raise ValueError("non-finite flow values")
    if not bool(torch.isfinite(sample.T_c0_c1).all()) or not bool(torch.isfinite(sample.intrinsics).all()):
        raise ValueError("non-finite motion or intrinsics")
    layer = sample.intrinsics_layer
    flow_in, k_in = pose_inputs_from_flow(flow[None], sample.intrinsics.reshape(1, 4), network_size,
                                          None if layer is None else layer[None])
    target = motion_to_encoding(sample.T_c0_c1.to(torch.float64).reshape(1, 4, 4))[0].to(torch.float32)
    return {"flow_input": flow_in[0].contiguous(), "intrinsics_layer": k_in[0].contiguous(), "target": target}


def stage2_inputs(sample: PairSample, image_size: tuple[int, int] | None = None) -> dict[str, torch.Tensor]:
    """An unbatched stage-2 sample -> {"image0", "image1" (3,H,W) in [0,255], "intrinsics" (4,) float64,
    "target" (6,) float32}; images are resized bilinearly to `image_size` when given (intrinsics follow).

    uint8 images stay uint8 (rounded to the nearest byte after a resize), so batches cross to the training
    device at a quarter of the float32 size; the consumer converts (`Stage2Task.predict`). Other images come
    back float32."""
    if sample.image0 is None or sample.image1 is None:
        raise UserError("stage 2 needs images (the sample has none)")
    as_bytes = sample.image0.dtype == torch.uint8 and sample.image1.dtype == torch.uint8
    img0, img1 = sample.image0, sample.image1
    if not as_bytes:
        img0, img1 = img0.to(torch.float32), img1.to(torch.float32)
    K = sample.intrinsics.to(torch.float64)
    if image_size is not None and tuple(img0.shape[-2:]) != tuple(image_size):
        H, W = img0.shape[-2:]
        pair = torch.stack([img0, img1]).to(torch.float32)
        pair = F.interpolate(pair, size=tuple(image_size), mode="bilinear", align_corners=False, antialias=True)
        pair = pair.clamp(0, 255)
        if as_bytes:
            pair = pair.round().to(torch.uint8)
        img0, img1 = pair[0], pair[1]
        K = resize_intrinsics(K, image_size[1] / W, image_size[0] / H)
    if not as_bytes:
        for name, img in (("image0", img0), ("image1", img1)):
            if not all_finite(img):
                raise ValueError(f"non-finite values in {name}")
    if not bool(torch.isfinite(sample.T_c0_c1).all()) or not bool(torch.isfinite(K).all()):
        raise ValueError("non-finite motion or intrinsics")
    target = motion_to_encoding(sample.T_c0_c1.to(torch.float64).reshape(1, 4, 4))[0].to(torch.float32)
    return {"image0": img0.contiguous(), "image1": img1.contiguous(), "intrinsics": K, "target": target}
