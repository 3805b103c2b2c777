"""OpenCV's DIS dense optical flow (Kroeger et al., ECCV 2016) as a flow front end.

    flow = dis_flow(frame0, frame1, preset="ultrafast")      # (H,W,2) float32 pixels, x1 - x0
    out = pose_on_dis_flow(model, images0, images1, intrinsics)   # a CUVOOutput without SEA-RAFT

DIS needs no weights, so it gives the pose network flow from real images for users without flow weights
(`cuvo run --flow dis`, `VORunner(flow="dis")`), and it separates the two halves of the error in
`cuvo.experiments.error_sources` (the pose network on flow it did not make). Frames are turned to 8-bit
grayscale, DIS's input; colour is not used.

DIS gives neither SEA-RAFT's context features C nor its uncertainty U, so the pose network runs on DIS flow as
in stage 1: context attention skipped, a constant U (`PoseNetConfig.missing_context` / `missing_uncertainty`).
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from cuvo.errors import UserError
from cuvo.models.cuvo import CUVOOutput
from cuvo.models.pose.encoding import encoding_to_motion
from cuvo.models.pose.inputs import flow_input, intrinsics_layer
from cuvo.models.pose.precision import run_pose_net
from cuvo.vo.baselines import to_gray_uint8

PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
           "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}
"""OpenCV's three DIS presets, by name (coarse-to-fine patch search; `medium` adds more patches and
variational refinement iterations, at several times the cost of `ultrafast`)."""


def dis_flow(image0, image1, preset: str = "ultrafast") -> np.ndarray:
    """Dense flow from `image0` to `image1`.

    Args:
        image0, image1: (H,W) or (H,W,3) images of the same size (uint8, or float in [0,255]), or (3,H,W) tensors.
        preset: a key of `PRESETS`.

    Returns:
        (H,W,2) float32 flow in pixels, channel 0 = u (width), 1 = v (height).
    """
    estimator = cv2.DISOpticalFlow_create(PRESETS[check_preset(preset)])
    gray0, gray1 = to_gray_uint8(image0), to_gray_uint8(image1)
    if gray0.shape != gray1.shape:
        raise UserError(f"DIS flow needs two frames of one size, got {gray0.shape} and {gray1.shape}")
    return estimator.calc(gray0, gray1, None).astype(np.float32, copy=False)


def check_preset(preset: str) -> str:
    """`preset` if it is a key of `PRESETS`, else a `UserError` naming the choices."""
    if preset not in PRESETS:
        raise UserError(f"unknown DIS preset {preset!r}; choose one of {', '.join(PRESETS)}")
    return preset


def dis_flow_batch(first: torch.Tensor, second: torch.Tensor, preset: str = "ultrafast") -> torch.Tensor:
    """DIS flow of B pairs: `first`, `second` (B,3,H,W) RGB in [0,255] (host tensors) -> (B,2,H,W) float32."""
    if first.ndim != 4 or first.shape[1] != 3 or first.shape != second.shape:
        raise ValueError(f"expected two (B,3,H,W) batches of one shape, got {tuple(first.shape)} and "
                         f"{tuple(second.shape)}")
    flows = [dis_flow(a, b, preset) for a, b in zip(first, second)]
    return torch.from_numpy(np.stack(flows)).permute(0, 3, 1, 2).contiguous()


def pose_net_on_flow(model, flow: torch.Tensor, intrinsics: torch.Tensor, precision: str = "fp32"):
    """A CUVO model's pose network on given flow, as in stage 1 (no context C, a constant U): flow (B,2,H,W) in
    pixels at the network size, intrinsics (B,4) `fx, fy, cx, cy` of the first frames in pixels of (H, W)
    -> (`PoseNetOutput`, the pose network's flow input, its intrinsics layer), on the pose network's device."""
    if intrinsics.shape != (len(flow), 4):
        raise ValueError(f"intrinsics: expected ({len(flow)},4), got {tuple(intrinsics.shape)}")
    parameter = next(model.pose_net.parameters())
    d = model.config.downscale
    H, W = flow.shape[-2:]
    f_in = flow_input(flow.to(parameter.device, parameter.dtype), downscale=d)
    k_in = intrinsics_layer(intrinsics, (H, W), downscale=d, dtype=parameter.dtype).to(parameter.device)
    return run_pose_net(model.pose_net, f_in, k_in, precision=precision), f_in, k_in


def pose_on_dis_flow(model, first: torch.Tensor, second: torch.Tensor, intrinsics: torch.Tensor,
                     preset: str = "ultrafast", precision: str = "fp32") -> CUVOOutput:
    """A CUVO model's pose network on the DIS flow of B pairs; its SEA-RAFT is never called.

    Args:
        model: a `cuvo.models.cuvo.CUVO` (only `pose_net` and `config.downscale` are used).
        first, second: (B,3,H,W) RGB in [0,255] at the network size (host tensors: DIS runs on the CPU).
        intrinsics: (B,4) `fx, fy, cx, cy` of the first frames, in pixels of (H, W).
        preset: a key of `PRESETS`.
        precision: the pose network's matrix work, "fp32" or "bf16" (`cuvo.models.pose.precision`).

    Returns:
        a `CUVOOutput` whose `flow` is DIS's (B,2,H,W) (`flows` = [flow], `infos` = []); `uncertainty` is NaN
        (B,1,H,W) and `context` None: DIS gives neither. The pose network's own outputs (`uncertainty_T`, ...)
        are what it computes from the constant U, not from the frames.
    """
    check_preset(preset)
    if intrinsics.shape != (len(first), 4):
        raise ValueError(f"intrinsics: expected ({len(first)},4), got {tuple(intrinsics.shape)}")
    H, W = first.shape[-2:]
    flow = dis_flow_batch(first, second, preset).to(next(model.pose_net.parameters()).device)
    pose_out, f_in, k_in = pose_net_on_flow(model, flow, intrinsics, precision)
    return CUVOOutput(
        pose=pose_out.pose, T_c0_c1=encoding_to_motion(pose_out.pose.double()), pose_global=pose_out.pose_global,
        pose_local=pose_out.pose_local, pixel_pose=pose_out.pixel_pose, uncertainty_T=pose_out.uncertainty_T,
        uncertainty_R=pose_out.uncertainty_R, patch_weights=pose_out.patch_weights, flow=flow, flows=[flow],
        infos=[], uncertainty=torch.full((len(flow), 1, H, W), float("nan"), device=flow.device), context=None,
        flow_input=f_in, intrinsics_layer=k_in, pose_output=pose_out,
    )
