"""Geometry: SO(3)/SE(3), quaternions, NED <-> OpenCV frames, pinhole cameras, rigid flow and warping.

Everything is batched torch, float32 or float64, with poses named by their frames (`T_a_b` maps points
from b into a).
"""

from cuvo.geometry.camera import (
    backproject,
    intrinsics_to_matrix,
    matrix_to_intrinsics,
    pixel_grid,
    project,
    resize_intrinsics,
)
from cuvo.geometry.flow import in_view, rigid_flow, warp_backward
from cuvo.geometry.frames import (
    R_CV_NED,
    R_NED_CV,
    cv_to_ned_transform,
    cv_to_ned_vectors,
    ned_to_cv_transform,
    ned_to_cv_vectors,
)
from cuvo.geometry.quaternion import (
    matrix_to_quaternion_wxyz,
    matrix_to_quaternion_xyzw,
    quaternion_wxyz_to_matrix,
    quaternion_xyzw_to_matrix,
)
from cuvo.geometry.se3 import (
    compose_motions,
    make_transform,
    pose6_to_transform,
    relative_motions,
    se3_compose,
    se3_exp,
    se3_inverse,
    se3_log,
    transform_points,
    transform_to_pose6,
)
from cuvo.geometry.so3 import hat, rotation_angle, so3_exp, so3_log, vee

__all__ = [name for name in dir() if not name.startswith("_")]
