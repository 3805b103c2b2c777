"""The paper's augmentation matrices (§III-B, Eqs. 8-18), as documented constants.

The paper writes each pose transform as a 6x6 matrix `T_n` acting on the pose 6-vector
`P = [Tx, Ty, Tz, Rx, Ry, Rz]` in TartanAir's NED body axes (x forward, y right, z down) — our network
encoding up to the elementwise `POSE_STD`, which has one value for all translation and one for all rotation
components and so commutes with every matrix here — and each flow transform as a 2x2 `M_n` on `(u, v)`.
Our transforms are derived in the OpenCV frame (`cuvo.augment.functional`); `tests/augment/test_paper_matrices.py`
shows where the two agree:

| n | transform | paper `T_n` | paper `M_n` | relation to ours |
|---|---|---|---|---|
| 1 | temporal reversal | `-I_6` | `-I_2` | approximation: exact is `T⁻¹ = [Rᵀ, -Rᵀ t]`; `-I_6` gets the rotation right and the translation off by `(I - Rᵀ) t`; `-I_2` leaves `-F` on frame 0's grid instead of at `x + F` |
| 2 | rotation by theta | `R_theta` | `R_theta^F` | equal (`T_2(theta)` below, our sign convention; the flow also scales by the crop-resize factor) |
| 3 | horizontal mirror | diag(1,-1,1,-1,1,-1) | diag(-1,1) | equal (conjugation by diag(-1,1,1) in OpenCV axes) |
| 4 | vertical mirror | diag(1,1,-1,-1,-1,1) | diag(1,-1) | equal (conjugation by diag(1,-1,1)) |

The paper's text labels the reversal matrices `T_1 = -I_2` and `M_1 = -I_6`; since `T_n` acts on the 6-vector
and `M_n` on the 2-vector flow, the subscripts are swapped there: `T_1 = -I_6`, `M_1 = -I_2` here. The paper
does not fix the sign of `R_theta`; `T_2(theta)` follows our convention (positive theta turns the picture
counter-clockwise as displayed, i.e. the camera rolls by +theta about its forward axis).
"""

from __future__ import annotations

import math

import torch

from cuvo.models.pose.encoding import encoding_to_motion, motion_to_encoding

T_1 = -torch.eye(6, dtype=torch.float64)
"""Temporal reversal on the NED 6-vector (the paper's `T_1`): an approximation of `T⁻¹`."""
M_1 = -torch.eye(2, dtype=torch.float64)
"""Temporal reversal on the flow, in place (the paper's `M_1`): an approximation of the backward flow."""
T_3 = torch.diag(torch.tensor([1.0, -1.0, 1.0, -1.0, 1.0, -1.0], dtype=torch.float64))
"""Horizontal mirror on the NED 6-vector: y (right) and the rotations about x and z change sign."""
M_3 = torch.diag(torch.tensor([-1.0, 1.0], dtype=torch.float64))
"""Horizontal mirror on the flow, applied at the mirrored pixel `(W-1-x, y)`."""
T_4 = torch.diag(torch.tensor([1.0, 1.0, -1.0, -1.0, -1.0, 1.0], dtype=torch.float64))
"""Vertical mirror on the NED 6-vector: z (down) and the rotations about x and y change sign."""
M_4 = torch.diag(torch.tensor([1.0, -1.0], dtype=torch.float64))
"""Vertical mirror on the flow, applied at the mirrored pixel `(x, H-1-y)`."""


def R_theta(theta: float) -> torch.Tensor:
    """(3,3) map of NED vectors under a picture rotation by `theta` (radians, counter-clockwise as displayed):
    the camera rolls by +theta about x (forward), vectors map by `Rx(theta)ᵀ = [[1,0,0],[0,c,s],[0,-s,c]]`."""
    c, s = math.cos(theta), math.sin(theta)
    return torch.tensor([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]], dtype=torch.float64)


def T_2(theta: float) -> torch.Tensor:
    """(6,6) rotation on the NED 6-vector (the paper's `T_2 = R_theta`): `R_theta` on translation and rotation."""
    T = torch.zeros(6, 6, dtype=torch.float64)
    T[:3, :3] = R_theta(theta)
    T[3:, 3:] = R_theta(theta)
    return T


def M_2(theta: float, scale: float = 1.0) -> torch.Tensor:
    """(2,2) rotation on the flow (the paper's `R_theta^F`), times the crop-resize `scale` of the output:
    `scale · [[cos, sin], [-sin, cos]]` in image axes (y down)."""
    c, s = math.cos(theta), math.sin(theta)
    return scale * torch.tensor([[c, s], [-s, c]], dtype=torch.float64)


def apply_paper_matrix(T_n: torch.Tensor, T_c0_c1: torch.Tensor) -> torch.Tensor:
    """(B,4,4) motion whose network encoding is `T_n @ encoding(T_c0_c1)` — the paper's `P' = T_n P`."""
    pose = motion_to_encoding(T_c0_c1)
    return encoding_to_motion(pose @ T_n.to(pose.dtype).T)
