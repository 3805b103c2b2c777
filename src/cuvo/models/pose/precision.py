"""The pose network in bfloat16 for inference: its convolutions and linear layers under bf16 autocast (on
the CPU with AMX / AVX-512-BF16, and on CUDA), every output back in float32.

Against float32 with the bundled model on real KITTI pairs the pose in the network encoding stays within
1 % of its norm (tests/models/flow/test_bf16_accuracy.py), so the whole network runs in bf16.
"""

from __future__ import annotations

import dataclasses

import torch

from cuvo.models.pose.posenet import PoseNet, PoseNetOutput


def run_pose_net(pose_net: PoseNet, *inputs, precision: str = "fp32", **kwargs) -> PoseNetOutput:
    """`pose_net(*inputs, **kwargs)` with the matrix work in `precision` ("fp32" or "bf16"); the outputs are
    float32 either way (the caller's float64 geometry reads them)."""
    if precision not in ("fp32", "bf16"):
        raise ValueError(f"run_pose_net: precision must be 'fp32' or 'bf16', got {precision!r}")
    if precision == "fp32":
        return pose_net(*inputs, **kwargs)
    device = next(pose_net.parameters()).device.type
    with torch.autocast(device, dtype=torch.bfloat16):
        out = pose_net(*inputs, **kwargs)
    return dataclasses.replace(out, **{field.name: getattr(out, field.name).float()
                                       for field in dataclasses.fields(out)
                                       if isinstance(getattr(out, field.name), torch.Tensor)})
