"""The plain-tensor core of analogy augmentation (docs/design.md §4): motions, flows, intrinsics, maps and images.

Everything is batched and stateless; the `PairSample` transforms (`reversal`, `mirror`, `rotation`) are thin
wrappers around these functions, and external checks may call them directly.

Conventions (docs/design.md §2): `T` is (B,4,4) `T_c0_c1` (pose of camera 1 in camera 0) in the OpenCV frame
(x right, y down, z forward); flow is (B,2,H,W) with channel 0 = u (along the width), `flow = x1 - x0` on
frame 0's grid; intrinsics `K` are (B,4) `fx, fy, cx, cy` with pixel centres at integer coordinates;
`size` is (H, W); `axis` is ``"horizontal"`` (mirror u: x -> W-1-x) or ``"vertical"`` (mirror v); angles are
radians and a positive `theta` turns the picture counter-clockwise as displayed (image y axis down).

Image-space resampling uses an affine map `A` (B,2,3), float64, from input pixel coordinates to output pixel
coordinates: `p_out = A[:, :, :2] @ p_in + A[:, :, 2]` (`cuvo.augment.rotation.rotation_affine` builds it for
rotate + crop + resize in one map).

Augmentation runs on the data-loading side: the functions expect CPU tensors (`warp_images` also accepts
images on another device; the field and flow functions build their grids on the CPU).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from cuvo.augment.splat import forward_splat, invert_flow_splat, splat_mask
from cuvo.errors import UserError
from cuvo.geometry.flow import in_view
from cuvo.geometry.se3 import pose6_to_transform, se3_inverse, transform_to_pose6
from cuvo.models.pose.inputs import Resize, transformed_intrinsics_layer

__all__ = [
    "affine_intrinsics",
    "affine_roll",
    "backward_flow_from_depth",
    "FieldSampler",
    "forward_splat",
    "invert_flow_splat",
    "mirror_intrinsics",
    "mirror_intrinsics_layer",
    "mirror_map",
    "mirror_matrix",
    "mirror_flow",
    "mirror_motion",
    "motion_boundary_blocks",
    "reverse_flow_paper",
    "reverse_motion",
    "roll_matrix",
    "rotate_flow",
    "rotate_motion",
    "source_coordinates",
    "splat_mask",
    "tartanvo_layer",
    "warp_field",
    "warp_images",
]

AXES = ("horizontal", "vertical")


# ----------------------------------------------------------------------------------------------- checks


def _check_T(T: torch.Tensor) -> None:
    if not isinstance(T, torch.Tensor) or T.ndim != 3 or T.shape[-2:] != (4, 4):
        shape = tuple(T.shape) if isinstance(T, torch.Tensor) else type(T).__name__
        raise UserError(f"T must be (B,4,4) T_c0_c1, got {shape}")


def _check_flow(flow: torch.Tensor) -> None:
    if not isinstance(flow, torch.Tensor) or flow.ndim != 4 or flow.shape[1] != 2:
        shape = tuple(flow.shape) if isinstance(flow, torch.Tensor) else type(flow).__name__
        raise UserError(f"flow must be (B,2,H,W), got {shape}")


def _check_K(K: torch.Tensor) -> None:
    if not isinstance(K, torch.Tensor) or K.ndim != 2 or K.shape[1] != 4:
        shape = tuple(K.shape) if isinstance(K, torch.Tensor) else type(K).__name__
        raise UserError(f"intrinsics must be (B,4) fx, fy, cx, cy, got {shape}")


def _axis_index(axis: str) -> int:
    """0 for a horizontal mirror (acts on x / u / width), 1 for a vertical one (y / v / height)."""
    if axis not in AXES:
        raise UserError(f"mirror axis must be 'horizontal' or 'vertical', got {axis!r}")
    return AXES.index(axis)


def _check_A(A: torch.Tensor, batch: int) -> torch.Tensor:
    if not isinstance(A, torch.Tensor) or A.shape[-2:] != (2, 3):
        raise UserError(f"affine map must be (B,2,3) or (2,3), got {getattr(A, 'shape', type(A).__name__)}")
    A = A.to(torch.float64)
    if A.ndim == 2:
        A = A.unsqueeze(0)
    if A.shape[0] == 1 and batch > 1:
        A = A.expand(batch, 2, 3)
    if A.shape[0] != batch:
        raise UserError(f"affine map batch {A.shape[0]} does not match the data batch {batch}")
    return A


# ----------------------------------------------------------------------------------------------- motion


def reverse_motion(T: torch.Tensor, mode: str = "exact") -> torch.Tensor:
    """Motion of the time-reversed pair (frame 1 becomes frame 0).

    Args:
        T: (B,4,4) `T_c0_c1`, OpenCV frame.
        mode: ``"exact"``: `T⁻¹ = [Rᵀ, -Rᵀ t]`. ``"paper"``: the transform of the negated 6-vector
            `[-t, -r]` (the paper's `T_1 = -I_6`), i.e. `[Rᵀ, -t]`: right in rotation, off by `(I - Rᵀ) t` in
            translation (first order in the rotation angle).
    Returns:
        (B,4,4) `T_c0'_c1'` with c0' = c1, c1' = c0.
    """
    _check_T(T)
    if mode == "exact":
        return se3_inverse(T)
    if mode == "paper":
        return pose6_to_transform(-transform_to_pose6(T))
    raise UserError(f"reversal mode must be 'exact' or 'paper', got {mode!r}")


def mirror_matrix(axis: str, dtype: torch.dtype = torch.float64, device=None) -> torch.Tensor:
    """(4,4) homogeneous reflection of the camera frame: diag(-1,1,1,1) (horizontal) or diag(1,-1,1,1)."""
    M = torch.eye(4, dtype=dtype, device=device)
    M[_axis_index(axis), _axis_index(axis)] = -1
    return M


def mirror_motion(T: torch.Tensor, axis: str) -> torch.Tensor:
    """Motion seen by the mirrored camera pair: conjugation `M T M` (M its own inverse), still a proper rigid
    motion. Horizontal: t -> (-tx, ty, tz), rotation vector r -> (rx, -ry, -rz); vertical: t -> (tx, -ty, tz),
    r -> (-rx, ry, -rz).

    Args:
        T: (B,4,4) `T_c0_c1`, OpenCV frame.
        axis: ``"horizontal"`` (image u flipped) or ``"vertical"`` (v flipped).
    """
    _check_T(T)
    M = mirror_matrix(axis, T.dtype, T.device)
    return M @ T @ M


def roll_matrix(theta, dtype: torch.dtype = torch.float64, device=None) -> torch.Tensor:
    """(B,3,3) `Q` mapping old camera coordinates to the rolled camera's (X' = Q X) for a picture turned by
    `theta` counter-clockwise as displayed: `Q = [[cos, sin, 0], [-sin, cos, 0], [0, 0, 1]]`, i.e. the camera
    turned by +theta about its optical axis z (x towards y). `theta`: float or (B,) tensor, radians."""
    theta = torch.as_tensor(theta, dtype=dtype, device=device).reshape(-1)
    c, s = torch.cos(theta), torch.sin(theta)
    Q = torch.zeros(theta.shape[0], 3, 3, dtype=dtype, device=device)
    Q[:, 0, 0], Q[:, 0, 1], Q[:, 1, 0], Q[:, 1, 1], Q[:, 2, 2] = c, s, -s, c, 1
    return Q


def rotate_motion(T: torch.Tensor, theta) -> torch.Tensor:
    """Motion seen by the rolled camera pair of a picture rotation: `Q T Qᵀ` (t -> Q t, r -> Q r).

    Args:
        T: (B,4,4) `T_c0_c1`, OpenCV frame.
        theta: float or (B,) tensor, radians; positive turns the picture counter-clockwise as displayed.
    """
    _check_T(T)
    Q = roll_matrix(theta, T.dtype, T.device)
    if Q.shape[0] not in (1, T.shape[0]):
        raise UserError(f"theta has {Q.shape[0]} angles for a batch of {T.shape[0]} motions")
    Q4 = torch.zeros(Q.shape[0], 4, 4, dtype=T.dtype, device=T.device)
    Q4[:, :3, :3] = Q
    Q4[:, 3, 3] = 1
    return Q4 @ T @ Q4.transpose(-1, -2)


# ------------------------------------------------------------------------------------- mirrors (pixels)


def mirror_map(x: torch.Tensor, axis: str) -> torch.Tensor:
    """Flip any (...,H,W) image, mask or depth map: horizontal flips the last (width) dimension."""
    return torch.flip(x, dims=[-1 if _axis_index(axis) == 0 else -2])


def mirror_flow(flow: torch.Tensor, axis: str) -> torch.Tensor:
    """Flow of the mirrored pair: horizontal `F'(W-1-x, y) = (-u, v)`, vertical `F'(x, H-1-y) = (u, -v)`.

    Args:
        flow: (B,2,H,W). Returns a new (B,2,H,W) tensor.
    """
    _check_flow(flow)
    i = _axis_index(axis)
    out = mirror_map(flow, axis)
    sign = torch.ones(2, dtype=flow.dtype, device=flow.device)
    sign[i] = -1
    return out * sign.view(1, 2, 1, 1)


def mirror_intrinsics(K: torch.Tensor, size: tuple[int, int], axis: str) -> torch.Tensor:
    """Intrinsics of the mirrored images: `cx' = W-1-cx` (horizontal) or `cy' = H-1-cy` (vertical).

    Args:
        K: (B,4) `fx, fy, cx, cy`; size: (H, W) of the images the intrinsics belong to.
    """
    _check_K(K)
    H, W = size
    i = _axis_index(axis)
    out = K.clone()
    out[:, 2 + i] = (W - 1 if i == 0 else H - 1) - K[:, 2 + i]
    return out


def mirror_intrinsics_layer(layer: torch.Tensor, axis: str) -> torch.Tensor:
    """TartanVO intrinsics layer (B,2,h,w) of the mirrored images: flipped with the same pixel map, and the
    matching channel negated (K_x for horizontal, K_y for vertical).

    TartanVO builds `K_x = (u - cx + 0.5)/fx`: this is its construction applied to the mirrored camera in its
    own half-pixel convention (`cx' = W - cx`); against our integer-centre `cx' = W-1-cx` it differs by the
    constant `1/fx` of the original camera (the +0.5 is not mirror-symmetric).
    """
    if layer.ndim != 4 or layer.shape[1] != 2:
        raise UserError(f"intrinsics layer must be (B,2,h,w), got shape {tuple(layer.shape)}")
    i = _axis_index(axis)
    out = mirror_map(layer, axis)
    sign = torch.ones(2, dtype=layer.dtype, device=layer.device)
    sign[i] = -1
    return out * sign.view(1, 2, 1, 1)


# ------------------------------------------------------------------------------------------- reversal


def reverse_flow_paper(flow: torch.Tensor) -> torch.Tensor:
    """The paper's reversed flow `M_1 F = -F`, left on frame 0's grid (an approximation of the backward flow:
    the true one is `-F(x0)` placed at `x1 = x0 + F(x0)`)."""
    _check_flow(flow)
    return -flow


def backward_flow_from_depth(
    depth1: torch.Tensor,
    T_c0_c1: torch.Tensor,
    K: torch.Tensor,
    depth0: torch.Tensor | None = None,
    occlusion_tolerance: float = 0.03,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Exact backward flow (frame 1 -> frame 0) of a static scene: the rigid flow of (depth 1, T⁻¹, K).

    Args:
        depth1: (B,H,W) z-depth of frame 1.
        T_c0_c1: (B,4,4) forward motion (the function inverts it).
        K: (B,4) intrinsics of both frames.
        depth0: optional (B,H,W) depth of frame 0 for the occlusion test: a frame-1 pixel whose point lies
            farther in frame 0 than `(1 + occlusion_tolerance)` x depth0 at its target (interpolated bilinearly
            in inverse depth) is hidden there (invalid).
    Returns:
        (flow (B,2,H,W) x0 - x1 on frame 1's grid, valid (B,H,W): in front of camera 0, inside image 0,
        finite positive depth, not occluded).
    """
    _check_T(T_c0_c1)
    _check_K(K)
    if depth1.ndim != 3 or depth1.shape[0] != T_c0_c1.shape[0]:
        raise UserError(f"depth1 must be (B,H,W) matching T_c0_c1, got shape {tuple(depth1.shape)}")
    B, H, W = depth1.shape
    dtype = torch.float64
    z = depth1.to(dtype)
    k = K.to(dtype)
    fx, fy, cx, cy = (k[:, i].view(B, 1, 1) for i in range(4))
    u = torch.arange(W, dtype=dtype).view(1, 1, W)
    v = torch.arange(H, dtype=dtype).view(1, H, 1)
    xr, yr = (u - cx) / fx, (v - cy) / fy  # (B,1,W), (B,H,1): the ray of every pixel of frame 1
    T = T_c0_c1.to(dtype)
    R, t = T[:, :3, :3], T[:, :3, 3]
    # the point of frame 1 in frame 0: X0 = z (R ray) + t, ray = (xr, yr, 1); broadcast per row / column
    X0, Y0, Z0 = (z * (R[:, i, 0].view(B, 1, 1) * xr + (R[:, i, 1].view(B, 1, 1) * yr + R[:, i, 2].view(B, 1, 1)))
                  + t[:, i].view(B, 1, 1) for i in range(3))
    good = torch.isfinite(z) & (z > 0) & (Z0 > 1e-6)
    Zs = torch.where(good, Z0, torch.ones((), dtype=dtype))
    flow_u = fx * X0 / Zs + cx - u
    flow_v = fy * Y0 / Zs + cy - v
    flow = torch.stack([flow_u, flow_v], dim=1).to(depth1.dtype if depth1.is_floating_point() else torch.float32)
    x1, y1 = flow_u + u, flow_v + v
    valid = good & (x1 >= 0) & (x1 <= W - 1) & (y1 >= 0) & (y1 <= H - 1)
    if depth0 is not None:
        # the inverse depth of frame 0 at the target, bilinear (exact on planes, even at grazing angles);
        # across a depth edge it mixes in the front surface, so points just behind an occluder count as hidden
        ok0 = torch.isfinite(depth0) & (depth0 > 0)
        inv0 = torch.where(ok0, 1.0 / depth0.clamp_min(1e-30), torch.zeros_like(depth0)).to(torch.float32)
        gx = torch.where(valid, 2 * x1 / max(W - 1, 1) - 1, torch.full_like(x1, -2.0))
        gy = torch.where(valid, 2 * y1 / max(H - 1, 1) - 1, torch.full_like(y1, -2.0))
        grid = torch.stack([gx, gy], dim=-1).to(torch.float32)
        inv_at = F.grid_sample(inv0.unsqueeze(1), grid, mode="bilinear", padding_mode="border", align_corners=True)[:, 0]
        valid = valid & (Z0 * inv_at <= 1 + occlusion_tolerance)
    return torch.where(valid.unsqueeze(1), flow, torch.zeros_like(flow)), valid


# ------------------------------------------------------------------------------------ affine resampling


def _inverse_affine(A: torch.Tensor) -> torch.Tensor:
    """(B,2,3) float64 affine maps -> their inverses (closed-form 2x2 inverse; no linalg call overhead)."""
    a, b, c = A[:, 0, 0], A[:, 0, 1], A[:, 0, 2]
    d, e, f = A[:, 1, 0], A[:, 1, 1], A[:, 1, 2]
    det = a * e - b * d
    if not bool((det.abs() > 1e-300).all()):
        raise UserError("affine map is singular")
    ia, ib, idd, ie = e / det, -b / det, -d / det, a / det
    row0 = torch.stack([ia, ib, -(ia * c + ib * f)], dim=-1)
    row1 = torch.stack([idd, ie, -(idd * c + ie * f)], dim=-1)
    return torch.stack([row0, row1], dim=1)


def source_coordinates(A: torch.Tensor, out_size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """(B,Ho,Wo) float64 x and y, in input pixels, of every output pixel centre of the affine map `A`."""
    A = _check_A(A, A.shape[0] if A.ndim == 3 else 1)
    Ai = _inverse_affine(A)
    Ho, Wo = out_size
    u = torch.arange(Wo, dtype=torch.float64).view(1, 1, Wo)
    v = torch.arange(Ho, dtype=torch.float64).view(1, Ho, 1)
    x = Ai[:, 0, 0, None, None] * u + (Ai[:, 0, 1, None, None] * v + Ai[:, 0, 2, None, None])
    y = Ai[:, 1, 0, None, None] * u + (Ai[:, 1, 1, None, None] * v + Ai[:, 1, 2, None, None])
    return x, y


def _normalised_grid(A: torch.Tensor, in_size: tuple[int, int], out_size: tuple[int, int], dtype) -> torch.Tensor:
    """(B,Ho,Wo,2) `grid_sample` grid (align_corners=False) of the affine map, built in one pass per axis."""
    H, W = in_size
    Ho, Wo = out_size
    Ai = _inverse_affine(A)
    # normalised x_n = (2 x + 1)/W - 1 with x = Ai (u, v, 1): fold the scaling into the coefficients (float64)
    scale = torch.tensor([2.0 / W, 2.0 / H], dtype=torch.float64).view(1, 2, 1)
    An = Ai * scale
    An[:, :, 2] += torch.tensor([1.0 / W - 1, 1.0 / H - 1], dtype=torch.float64)
    An = An.to(dtype)
    u = torch.arange(Wo, dtype=dtype).view(1, 1, Wo)
    v = torch.arange(Ho, dtype=dtype).view(1, Ho, 1)
    grid = torch.empty(A.shape[0], Ho, Wo, 2, dtype=dtype)
    for k in range(2):
        torch.add(An[:, k, 0, None, None] * u, An[:, k, 1, None, None] * v + An[:, k, 2, None, None], out=grid[..., k])
    return grid


def warp_images(
    images: torch.Tensor | list[torch.Tensor], A: torch.Tensor, out_size: tuple[int, int], fill: str = "border"
) -> torch.Tensor | list[torch.Tensor]:
    """Resample (B,C,H,W) images with the affine map `A` (input -> output pixels), bilinear, one pass.

    Args:
        images: (B,C,H,W) float (`grid_sample`, bilinear) or uint8 (OpenCV `warpAffine`, bilinear in fixed
            point, about 4x faster; stays uint8), or a list/tuple of such tensors of one size (e.g. both images
            of a pair): they share one sampling grid and come back as a list.
        A: (B,2,3) or (2,3) float64 affine map; out_size: (Ho, Wo).
        fill: ``"border"`` (replicate the edge; right for outputs inside the input's support, where sample
            points can fall in the half-pixel rim) or ``"zeros"`` (outside the input is 0).
    """
    many = isinstance(images, (list, tuple))
    batch = list(images) if many else [images]
    for x in batch:
        if x.ndim != 4 or x.shape[-2:] != batch[0].shape[-2:] or x.shape[0] != batch[0].shape[0]:
            raise UserError(f"images must be (B,C,H,W) of one size, got shape {tuple(x.shape)}")
    A = _check_A(A, batch[0].shape[0])
    if all(x.dtype == torch.uint8 and x.device.type == "cpu" for x in batch):
        out = [_warp_uint8(x, A, out_size, fill) for x in batch]
        return out if many else out[0]
    dtype = batch[0].dtype if batch[0].dtype in (torch.float32, torch.float64) else torch.float32
    grid = _normalised_grid(A, tuple(batch[0].shape[-2:]), out_size, dtype).to(batch[0].device)
    out = [F.grid_sample(x.to(dtype), grid, mode="bilinear", padding_mode=fill, align_corners=False) for x in batch]
    return out if many else out[0]


def _warp_uint8(x: torch.Tensor, A: torch.Tensor, out_size: tuple[int, int], fill: str) -> torch.Tensor:
    """uint8 images: OpenCV's fixed-point bilinear `warpAffine`, plane by plane (about 4x faster than
    `grid_sample` on float; sample positions quantised to 1/32 pixel, values rounded to integers)."""
    import cv2

    x = x.contiguous()
    B, C = x.shape[:2]
    Ho, Wo = out_size
    out = torch.empty(B, C, Ho, Wo, dtype=torch.uint8)
    src, dst = x.numpy(), out.numpy()
    border = cv2.BORDER_REPLICATE if fill == "border" else cv2.BORDER_CONSTANT
    for b in range(B):
        M = A[b].numpy()
        for c in range(C):
            cv2.warpAffine(src[b, c], M, (Wo, Ho), dst=dst[b, c], flags=cv2.INTER_LINEAR, borderMode=border,
                           borderValue=0)
    return out


def _pair_flags(f: torch.Tensor, ok: torch.Tensor, threshold: float, relative: bool, dim: int,
                jumps_only: bool = False) -> torch.Tensor:
    """Edge flag of every neighbour pair (j, j+1) along `dim` (-1 or -2) of a (B,C,H,W) field.

    With `d_k` the differences of consecutive pairs, the second differences next to the pair are
    `s0 = d_j - d_{j-1}` and `s1 = d_{j+1} - d_j`. Bilinear interpolation inside the pair errs by up to the
    jump `J` for a jump between the two pixels (then `s0 ≈ J`, `s1 ≈ -J`), by up to a quarter of the slope
    change `|b - a|` for a crease (a change of slope, e.g. where two faces of an object meet;
    `|s0| + |s1| ≈ |b - a|`), and by about `|s| / 8` for a smooth field of curvature `s`. Where the four
    second differences `s_{j-1}, s0, s1, s_{j+2}` agree within the threshold the field is smooth there and the
    pair is flagged when `|s0| / 8` exceeds `threshold`; elsewhere when `max(|s0|, |s1|)` does (absolute, or
    relative to the pair's magnitude). The test errs on the safe side: thin structures and pairs next to a
    jump are flagged too. With `jumps_only`, a pair is flagged when both `|s0|` and `|s1|` exceed the
    threshold (cheaper; blind to creases).
    """
    n = f.shape[dim]
    m = n - 1
    d = f.narrow(dim, 1, m) - f.narrow(dim, 0, m)  # (B,C,...) pair differences
    pair_ok = ok.narrow(dim, 1, m) & ok.narrow(dim, 0, m)  # (B,...)
    d = torch.where(pair_ok.unsqueeze(1), d, torch.zeros((), dtype=d.dtype))
    # pad by two pairs on each side once; the neighbours are then views
    pad = [0, 0] * (-dim - 1) + [2, 2]
    dp = F.pad(d, pad)
    okp = F.pad(pair_ok.unsqueeze(1).to(torch.uint8), pad).bool()
    if relative:
        limit = threshold * 0.5 * (f.narrow(dim, 1, m).abs() + f.narrow(dim, 0, m).abs())
    else:
        limit = threshold
    # second differences between consecutive pairs, once; s_{j-1}, s0, s1, s_{j+2} of pair j are views
    S = dp.narrow(dim, 1, m + 3) - dp.narrow(dim, 0, m + 3)
    VS = okp.narrow(dim, 1, m + 3) & okp.narrow(dim, 0, m + 3)
    s_m, s_0, s_1, s_p = (S.narrow(dim, k, m) for k in range(4))
    v_m, v_0, v_1, v_p = (VS.narrow(dim, k, m) for k in range(4))
    zero = torch.zeros((), dtype=d.dtype)
    a0 = torch.where(v_0, s_0.abs(), zero)
    a1 = torch.where(v_1, s_1.abs(), zero)
    if jumps_only:  # a jump between the two pixels moves the pair's difference away from both neighbours'
        big0, big1 = a0 > limit, a1 > limit
        return pair_ok & ((big0 & (big1 | ~v_1)) | (big1 & ~v_0)).any(1)
    # smooth where the four second differences agree within the limit: then bilinear errs by the curvature
    # |s| / 8 only; elsewhere (a jump, a crease, a thin structure) by up to max(|s0|, |s1|)
    hi = torch.maximum(torch.maximum(s_m, s_0), torch.maximum(s_1, s_p))
    lo = torch.minimum(torch.minimum(s_m, s_0), torch.minimum(s_1, s_p))
    smooth = v_m & v_0 & v_1 & v_p & (hi - lo <= limit)
    flagged = torch.where(smooth, a0 * 0.125 > limit, torch.maximum(a0, a1) > limit)
    return pair_ok & flagged.any(1)


def motion_boundary_blocks(
    field: torch.Tensor, valid: torch.Tensor | None = None, threshold: float = 0.05, relative: bool = False,
    jumps_only: bool = False,
) -> torch.Tensor:
    """(B,H,W) bool: the 2x2 block with top-left pixel (i, j) straddles a discontinuity of `field`.

    A neighbour pair is an edge when bilinear interpolation between its two pixels would err by more than
    `threshold` (absolute, or relative to the pair's magnitude), estimated from the differences along the line:
    a jump between the pixels, a crease (a change of slope, e.g. where two faces of an object meet) next to
    them, or strong curvature (see `_pair_flags`). A block is flagged when any of its four pairs is. Used to
    stop bilinear interpolation from smearing across motion (or depth) boundaries.

    Args:
        field: (B,C,H,W) (flow: C = 2; inverse depth with `relative=True`: C = 1).
        valid: (B,H,W) bool; pairs touching invalid pixels are ignored.
        jumps_only: only look for jumps (both second differences next to the pair above `threshold`): cheaper,
            blind to creases; used for depth maps, where the flow test covers what matters for the flow.
    """
    if field.ndim != 4:
        raise UserError(f"field must be (B,C,H,W), got shape {tuple(field.shape)}")
    B, _, H, W = field.shape
    f = field.to(torch.float32 if field.dtype != torch.float64 else field.dtype)
    ok = torch.isfinite(f).all(1)
    if valid is not None:
        ok = ok & valid.bool()
    f = torch.where(torch.isfinite(f), f, torch.zeros_like(f))
    blocks = torch.zeros(B, H + 1, W + 1, dtype=torch.bool)
    # block (i, j) holds pixels (i..i+1, j..j+1): the horizontal pairs (i, j) and (i+1, j), the vertical pairs
    # (i, j) and (i, j+1)
    if W >= 3:
        fx = _pair_flags(f, ok, threshold, relative, -1, jumps_only)  # (B,H,W-1): pair (j, j+1) in row i
        blocks[:, :H, : W - 1] |= fx
        blocks[:, : H - 1, : W - 1] |= fx[:, 1:]  # row i+1's pair also belongs to block (i, j)
    if H >= 3:
        fy = _pair_flags(f, ok, threshold, relative, -2, jumps_only)  # (B,H-1,W): pair (i, i+1) in column j
        blocks[:, : H - 1, :W] |= fy
        blocks[:, : H - 1, : W - 1] |= fy[:, :, 1:]  # column j+1's pair also belongs to block (i, j)
    return blocks[:, :H, :W].contiguous()


class FieldSampler:
    """The sampling grids of one affine map, shared by every field resampled with it (`warp_field`).

    Holds the `grid_sample` grid (align_corners=False) of the output pixel centres, the grid shifted by half
    a pixel (its nearest sample is the top-left pixel of the 2x2 block around each point, for edge-flag
    lookups), the support mask and the largest bilinear weight of every output pixel.
    """

    def __init__(self, A: torch.Tensor, in_size: tuple[int, int], out_size: tuple[int, int], batch: int = 1):
        self.A = _check_A(A, batch)
        self.in_size, self.out_size = tuple(in_size), tuple(out_size)
        self._grids: dict = {}
        H, W = self.in_size
        xs, ys = source_coordinates(self.A, self.out_size)
        eps = 1e-6
        self.support = (xs >= -0.5 - eps) & (xs <= W - 0.5 + eps) & (ys >= -0.5 - eps) & (ys <= H - 0.5 + eps)
        fx, fy = xs - torch.floor(xs), ys - torch.floor(ys)
        self.wmax = (torch.maximum(fx, 1 - fx) * torch.maximum(fy, 1 - fy)).to(torch.float32)

    def grids(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        if dtype not in self._grids:
            H, W = self.in_size
            grid = _normalised_grid(self.A, self.in_size, self.out_size, dtype)
            block = grid - torch.tensor([1.0 / W, 1.0 / H], dtype=dtype)  # half a pixel up-left: nearest = floor
            self._grids[dtype] = (grid, block)
        return self._grids[dtype]


def warp_field(
    field: torch.Tensor,
    A: torch.Tensor | FieldSampler,
    out_size: tuple[int, int],
    valid: torch.Tensor | None = None,
    edges: torch.Tensor | None = None,
    edge_policy: str = "nearest",
    max_invalid_weight: float = 0.02,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Resample a dense (B,C,H,W) field (flow, depth) with the affine map `A`, without smearing edges.

    Each output pixel takes the bilinear average of the *valid* input pixels around its source point,
    except in 2x2 blocks flagged in `edges` (see `motion_boundary_blocks`), where it takes the nearest input
    pixel instead. Values are not transformed (rotate flow vectors with `rotate_flow`).

    Args:
        field: (B,C,H,W) float; A: (B,2,3) or (2,3), or a `FieldSampler` (shared grids); out_size: (Ho, Wo).
        valid: (B,H,W) bool validity of the input (None = all valid).
        edges: (B,H,W) bool block flags, or None.
        edge_policy: ``"nearest"``: flagged pixels keep the nearest value and stay valid; ``"invalid"``: they
            keep the nearest value but are marked invalid (which surface the new pixel's ray meets is unknown).
        max_invalid_weight: an interpolated output pixel is invalid when more than this share of its bilinear
            weight falls on invalid input pixels or outside the image (the half-pixel rim): renormalising over
            the rest would be an extrapolation.
    Returns:
        (field (B,C,Ho,Wo), valid (B,Ho,Wo)). Values are dense: where no valid input pixel is at hand the
        nearest input value is copied (whatever the input holds there). An output pixel is valid when its source
        point lies inside the input image (pixel-centre support [-0.5, W-0.5] x [-0.5, H-0.5]) and its
        interpolation used valid input pixels only (up to `max_invalid_weight`); in a flagged block, when its
        nearest input pixel is valid and ``edge_policy="nearest"`` (or the point sits on that pixel).
    """
    if edge_policy not in ("nearest", "invalid"):
        raise UserError(f"edge_policy must be 'nearest' or 'invalid', got {edge_policy!r}")
    if field.ndim != 4:
        raise UserError(f"field must be (B,C,H,W), got shape {tuple(field.shape)}")
    B, C, H, W = field.shape
    sampler = A if isinstance(A, FieldSampler) else FieldSampler(A, (H, W), out_size, B)
    if sampler.in_size != (H, W) or sampler.out_size != tuple(out_size):
        raise UserError(f"sampler built for {sampler.in_size} -> {sampler.out_size}, field is {(H, W)} -> {out_size}")
    wdtype = field.dtype if field.dtype == torch.float64 else torch.float32
    grid, block_grid = sampler.grids(wdtype)
    f = field.to(wdtype)
    ok_in = torch.isfinite(f).all(1) if valid is None else valid.bool() & torch.isfinite(f).all(1)
    okf = ok_in.unsqueeze(1).to(wdtype)
    # one bilinear pass over (valid-masked values, validity): zeros padding, so 1 - weight is the weight that
    # fell on invalid or out-of-image pixels
    masked = torch.where(ok_in.unsqueeze(1), f, torch.zeros((), dtype=wdtype))
    lin = F.grid_sample(torch.cat([masked, okf], 1), grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    wsum = lin[:, C]
    interp = lin[:, :C] / wsum.clamp_min(1e-12).unsqueeze(1)
    near = F.grid_sample(torch.cat([f, okf], 1), grid, mode="nearest", padding_mode="border", align_corners=False)
    nearest, nvalid = near[:, :C], (near[:, C] > 0.5) & sampler.support
    ok = sampler.support & (wsum > 0) & (1 - wsum <= max_invalid_weight)
    # no interpolation where none is needed (points on a pixel, up to float32 grid rounding): exact copies
    use_nearest = (wsum <= 0) | (sampler.wmax >= 1 - 1e-5)
    if edges is not None:
        flagged = F.grid_sample(edges.to(wdtype).unsqueeze(1), block_grid, mode="nearest", padding_mode="border",
                                align_corners=False)[:, 0] > 0.5
        use_nearest = use_nearest | flagged
        # a sample point (almost) on a pixel takes that pixel's value, which is then right whatever the edge
        on_pixel = sampler.wmax >= 1 - max_invalid_weight
        ok = torch.where(flagged, nvalid & (on_pixel | (edge_policy == "nearest")), ok)
    out = torch.where(use_nearest.unsqueeze(1), nearest, interp)
    return out.to(field.dtype), ok


def rotate_flow(
    flow: torch.Tensor,
    A: torch.Tensor | FieldSampler,
    out_size: tuple[int, int],
    valid: torch.Tensor | None = None,
    edges: torch.Tensor | None = None,
    edge_policy: str = "invalid",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Flow of a pair whose two images are both resampled by the affine map `A`: the field is resampled
    (`warp_field`, edge-aware; by default pixels at motion boundaries are marked invalid) and its vectors
    mapped by the linear part, `F'(A x) = L F(x)`.

    Returns (flow (B,2,Ho,Wo), valid (B,Ho,Wo)); valid also requires the target `x + F'(x)` to lie inside the
    output image (a crop cuts frame 1 as well).
    """
    _check_flow(flow)
    sampler = A if isinstance(A, FieldSampler) else FieldSampler(A, tuple(flow.shape[-2:]), out_size, flow.shape[0])
    out, ok = warp_field(flow, sampler, out_size, valid, edges, edge_policy)
    L = sampler.A[:, :, :2].to(out.dtype)
    out = torch.einsum("bij,bjhw->bihw", L, out)
    ok = ok & in_view(out)
    return out, ok


def affine_intrinsics(K: torch.Tensor, A: torch.Tensor, tolerance: float = 1e-9) -> torch.Tensor:
    """Intrinsics of images resampled by the affine map `A`, which must turn the camera's pixel grid into a
    square-pixel rotated one: `A_L diag(fx, fy) = f' P` with P a rotation. Then `fx' = fy' = f'` and the
    principal point maps like a pixel, `(cx', cy') = A (cx, cy)`.

    Raises UserError when `A` does not preserve the pinhole model (e.g. fx != fy under a rotation without the
    compensating anisotropic scaling).
    """
    _check_K(K)
    A = _check_A(A, K.shape[0])
    Kd = K.to(torch.float64)
    Mf = A[:, :, :2] * Kd[:, None, :2]  # L @ diag(fx, fy)
    m00, m01, m10, m11 = Mf[:, 0, 0], Mf[:, 0, 1], Mf[:, 1, 0], Mf[:, 1, 1]
    det = m00 * m11 - m01 * m10
    if not bool((det > 0).all()):
        raise UserError("affine intrinsics: the map reflects the image; use the mirror transforms for that")
    f = det.sqrt()
    # Mf / f must be a rotation [[c, s], [-s, c]]: equal diagonal, opposite off-diagonal
    err = torch.maximum((m00 - m11).abs(), (m01 + m10).abs()) / f
    if float(err.max()) > tolerance * 1e3 + 1e-9:
        raise UserError(
            "affine intrinsics: the map does not keep square pixels for this camera (fx != fy needs the "
            f"compensating anisotropic scaling); orthogonality error {float(err.max()):.3g}"
        )
    cx = A[:, 0, 0] * Kd[:, 2] + A[:, 0, 1] * Kd[:, 3] + A[:, 0, 2]
    cy = A[:, 1, 0] * Kd[:, 2] + A[:, 1, 1] * Kd[:, 3] + A[:, 1, 2]
    return torch.stack([f, f, cx, cy], dim=-1).to(K.dtype)


def affine_roll(K: torch.Tensor, A: torch.Tensor) -> torch.Tensor:
    """(B,) roll angle theta (radians, picture counter-clockwise positive) of the camera behind the affine map:
    `A_L diag(fx, fy) / f' = P = [[cos, sin], [-sin, cos]]`."""
    _check_K(K)
    A = _check_A(A, K.shape[0])
    Mf = A[:, :, :2] * K.to(torch.float64)[:, None, :2]
    return torch.atan2(Mf[:, 0, 1] - Mf[:, 1, 0], Mf[:, 0, 0] + Mf[:, 1, 1])


def tartanvo_layer(K: torch.Tensor, size: tuple[int, int], layer_size: tuple[int, int]) -> torch.Tensor:
    """TartanVO's intrinsics layer (B,2,h,w) for images of `size` with intrinsics `K`: the layer at (H, W)
    resized bilinearly to `layer_size` (`cuvo.models.pose.inputs.transformed_intrinsics_layer`)."""
    _check_K(K)
    return transformed_intrinsics_layer(K, size, (Resize(int(layer_size[0]), int(layer_size[1])),))
