"""The network pose encoding (docs/design.md §2.1), in one place.

TartanVO's pose network (and so ours, to load its weights unchanged) predicts a 6-vector
`[tx, ty, tz, rx, ry, rz]`: the translation and rotation vector of the pair motion `T_c0_c1` expressed in NED
body axes (x forward = z_cv, y right = x_cv, z down = y_cv), divided elementwise by `POSE_STD`.
"""

from __future__ import annotations

import torch

from cuvo.geometry.frames import cv_to_ned_vectors, ned_to_cv_vectors
from cuvo.geometry.se3 import pose6_to_transform, transform_to_pose6

POSE_STD = torch.tensor([0.13, 0.13, 0.13, 0.013, 0.013, 0.013], dtype=torch.float64)


def motion_to_encoding(T_c0_c1: torch.Tensor) -> torch.Tensor:
    """(B,4,4) motion in the OpenCV frame -> (B,6) network encoding (NED axes, / POSE_STD)."""
    pose_cv = transform_to_pose6(T_c0_c1)
    pose_ned = torch.cat([cv_to_ned_vectors(pose_cv[..., :3]), cv_to_ned_vectors(pose_cv[..., 3:])], dim=-1)
    return pose_ned / POSE_STD.to(dtype=pose_ned.dtype, device=pose_ned.device)


def encoding_to_motion(pose: torch.Tensor) -> torch.Tensor:
    """(B,6) network encoding -> (B,4,4) motion `T_c0_c1` in the OpenCV frame (inverse of the above)."""
    if pose.shape[-1] != 6:
        raise ValueError(f"pose encoding must be (...,6), got shape {tuple(pose.shape)}")
    pose_ned = pose * POSE_STD.to(dtype=pose.dtype, device=pose.device)
    pose_cv = torch.cat([ned_to_cv_vectors(pose_ned[..., :3]), ned_to_cv_vectors(pose_ned[..., 3:])], dim=-1)
    return pose6_to_transform(pose_cv)
