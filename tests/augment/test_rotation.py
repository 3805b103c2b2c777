"""Rotation with the largest-inscribed-rectangle crop, proven against geometry: the rotated flow is the rigid
flow of the rolled scene (resampled depth + motion + intrinsics, and a direct rendering of the rolled
cameras), the rotated images are what the rolled camera sees, and theta then -theta gives the input back."""

from __future__ import annotations

import math

import pytest
import torch

from cuvo.augment import Rotation, RotationParams, apply_rotation, largest_inscribed_rect, rotation_affine
from cuvo.augment import functional as fn
from .scene import render_pair, rolled_pose, standard_setup
from cuvo.data.sample import collate_pairs
from cuvo.errors import UserError
from cuvo.geometry import rigid_flow, warp_backward

SIZE = (120, 176)
ANGLES = [0.35, 1.2, -2.4, math.pi / 2]


@pytest.fixture(scope="module")
def setup():
    torch.set_num_threads(1)
    scene, T0, T1, K = standard_setup(SIZE, "mixed")
    return scene, T0, T1, K, render_pair(scene, T0, T1, K, SIZE)


def interior(mask: torch.Tensor, border: int = 3) -> torch.Tensor:
    out = mask.clone()
    out[:border], out[-border:], out[:, :border], out[:, -border:] = False, False, False, False
    return out


# ------------------------------------------------------------------------------ the inscribed rectangle


def _inside_turned(w, h, W, H, theta):
    """Are the corners of a centred w x h rectangle inside a W x H rectangle turned by theta?"""
    c, s = math.cos(theta), math.sin(theta)
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * w / 2, sy * h / 2
            xr, yr = c * x - s * y, s * x + c * y  # turn back into the original's frame
            if abs(xr) > W / 2 + 1e-9 or abs(yr) > H / 2 + 1e-9:
                return False
    return True


@pytest.mark.parametrize("theta", [0.0, 0.2, 0.7, math.pi / 4, 1.3, math.pi / 2, 2.0, math.pi, 4.4])
@pytest.mark.parametrize("aspect", [640 / 448, 1.0, 0.6])
def test_largest_inscribed_rect_fits_and_is_maximal(theta, aspect):
    W, H = 640, 480
    w, h = largest_inscribed_rect(W, H, theta, aspect)
    assert abs(w / h - aspect) < 1e-12
    assert _inside_turned(w, h, W, H, theta)
    assert not _inside_turned(w * 1.001, h * 1.001, W, H, theta)


def test_largest_inscribed_rect_values():
    assert largest_inscribed_rect(640, 448, 0.0, 640 / 448) == pytest.approx((640, 448))
    assert largest_inscribed_rect(640, 448, math.pi, 640 / 448) == pytest.approx((640, 448))
    # a quarter turn of a landscape image: the output landscape rectangle must fit in the portrait one
    w, h = largest_inscribed_rect(640, 448, math.pi / 2, 640 / 448)
    assert w == pytest.approx(448) and h == pytest.approx(448 * 448 / 640)


def test_rotation_affine_identity_and_support():
    g = rotation_affine((448, 640), 0.0)
    assert torch.allclose(g.A, torch.tensor([[1.0, 0, 0], [0, 1.0, 0]], dtype=torch.float64), atol=1e-12)
    for theta in (0.3, 2.0, -1.0):
        g = rotation_affine((448, 640), theta, (224, 320))
        xs, ys = fn.source_coordinates(g.A[None], (224, 320))
        # every output pixel samples inside the input image, and the crop is tight (touches the border)
        assert float(xs.min()) >= -0.5 and float(xs.max()) <= 639.5
        assert float(ys.min()) >= -0.5 and float(ys.max()) <= 447.5
        margin = min(float(xs.min()) + 0.5, 639.5 - float(xs.max()), float(ys.min()) + 0.5, 447.5 - float(ys.max()))
        assert margin < 2.0 / g.scale


# --------------------------------------------------------------------------------- geometric proofs


@pytest.mark.parametrize("theta", ANGLES)
def test_flow_equals_rigid_flow_of_rotated_depth_motion_intrinsics(setup, theta):
    """Stage 1 (flow level), depth + motion + K directly: rigid_flow(depth0', T', K') == flow' (0.05 px)."""
    *_, sample = setup
    out = apply_rotation(sample.replace(image0=None, image1=None), RotationParams(theta))
    expected, in_front = rigid_flow(out.depth0[None].double(), out.T_c0_c1[None], out.intrinsics[None])
    valid = interior(out.valid & in_front[0])
    err = (expected[0] - out.flow.double()).norm(dim=0)[valid]
    assert valid.float().mean() > 0.5
    assert float(err.max()) < 0.05, float(err.max())


@pytest.mark.parametrize("theta", ANGLES)
def test_matches_the_rendered_rolled_cameras(setup, theta):
    """The rolled scene rendered directly (cameras `T_w_c Qᵀ`, the new intrinsics, the output size): flow
    within 0.05 px on valid pixels away from the borders, motion exact, depth and images close."""
    scene, T0, T1, K, sample = setup
    out = apply_rotation(sample, RotationParams(theta))
    ref = render_pair(scene, rolled_pose(T0, theta), rolled_pose(T1, theta), out.intrinsics, SIZE)
    assert torch.allclose(out.T_c0_c1, ref.T_c0_c1, atol=1e-9, rtol=0)
    assert out.intrinsics[0] == out.intrinsics[1]
    both = interior(out.valid & ref.valid)
    assert both.float().mean() > 0.5
    err = (out.flow - ref.flow).norm(dim=0)[both]
    assert float(err.max()) < 0.05, float(err.max())
    depth_err = ((out.depth0 - ref.depth0).abs() / ref.depth0)[both]
    assert float(depth_err.median()) < 1e-5 and float(depth_err.quantile(0.99)) < 5e-3
    # stage 2: the resampled images are the rolled camera's images (bilinear resampling of a smooth texture)
    im = (out.image0 - ref.image0).abs().mean(0)[interior(torch.ones(SIZE, dtype=torch.bool))]
    # (the only large differences are on colour edges between surfaces, where bilinear blends two colours)
    assert float(im.median()) < 0.5 and float(im.mean()) < 1.0 and float((im > 10).float().mean()) < 0.03
    wrong = apply_rotation(sample, RotationParams(-theta))  # the other sense of rotation: clearly different
    assert float((wrong.image0 - ref.image0).abs().mean()) > 8 * float(im.mean())


def test_images_are_consistent_with_the_rotated_geometry(setup):
    """Stage 2: image 1' warped by the rigid flow of (depth0', T', K') predicts image 0' as well as in the
    original pair; with the unrotated motion it does not."""
    *_, sample = setup

    def photometric(s, T):
        flow, in_front = rigid_flow(s.depth0[None].double(), T[None], s.intrinsics[None])
        pred = warp_backward(s.image1[None], flow)[0]
        m = interior(s.valid & in_front[0])
        return float((pred - s.image0.double()).abs().mean(0)[m].mean())

    base = photometric(sample, sample.T_c0_c1)
    for theta in (0.6, 2.2):
        out = apply_rotation(sample, RotationParams(theta))
        assert photometric(out, out.T_c0_c1) < base + 1.0
        assert photometric(out, sample.T_c0_c1) > 3 * base


@pytest.mark.parametrize("center", ["principal", (40.0, 70.0)])
def test_other_centres_and_output_sizes(setup, center):
    """Any rotation centre and an output size of another aspect ratio: still the rolled camera."""
    scene, T0, T1, K, sample = setup
    K = K.clone()
    K[2:] += torch.tensor([7.3, -4.1], dtype=torch.float64)  # off-centre principal point
    sample = render_pair(scene, T0, T1, K, SIZE)
    theta, out_size = 0.8, (64, 112)
    out = apply_rotation(sample, RotationParams(theta, center=center, out_size=out_size))
    assert out.flow.shape == (2, *out_size)
    ref = render_pair(scene, rolled_pose(T0, theta), rolled_pose(T1, theta), out.intrinsics, out_size)
    both = interior(out.valid & ref.valid)
    assert float((out.flow - ref.flow).norm(dim=0)[both].max()) < 0.05


def test_rotation_without_depth_still_close(setup):
    """Without depth the motion-boundary test uses the flow alone; a few sub-0.1 px jumps can slip through."""
    scene, T0, T1, K, sample = setup
    theta = 1.0
    out = apply_rotation(sample.replace(depth0=None, depth1=None, image0=None, image1=None), RotationParams(theta))
    ref = render_pair(scene, rolled_pose(T0, theta), rolled_pose(T1, theta), out.intrinsics, SIZE, images=False)
    err = (out.flow - ref.flow).norm(dim=0)[interior(out.valid & ref.valid)]
    assert float(err.quantile(0.999)) < 0.05 and float(err.max()) < 0.2


# ----------------------------------------------------------------------------------------- identities


@pytest.mark.parametrize("theta", [0.5, -2.0, math.pi / 2])
def test_theta_then_minus_theta_gives_the_input_back(setup, theta):
    """Without the crop (input grid kept), rotating back restores the input inside the valid region."""
    *_, sample = setup
    there = apply_rotation(sample, RotationParams(theta, crop=False))
    back = apply_rotation(there, RotationParams(-theta, crop=False))
    assert torch.allclose(back.T_c0_c1, sample.T_c0_c1, atol=1e-12, rtol=0)
    assert torch.allclose(back.intrinsics, sample.intrinsics, atol=1e-9)
    valid = interior(back.valid & sample.valid)
    assert valid.float().mean() > 0.3
    assert float((back.flow - sample.flow).norm(dim=0)[valid].max()) < 0.05
    img = (back.image0 - sample.image0).abs().mean(0)[valid]
    assert float(img.mean()) < 1.5
    if theta == math.pi / 2:  # a quarter turn about the centre of an even-sized image: a permutation
        assert float(img.max()) < 1e-2


def test_quarter_turns_are_permutations():
    """A quarter turn about the centre of a square image permutes its pixels, counter-clockwise as displayed
    (numpy / torch `rot90`)."""
    square = torch.arange(36, dtype=torch.float32).reshape(1, 1, 6, 6)
    for k in (1, 2, 3):
        A = rotation_affine((6, 6), k * math.pi / 2, crop=False).A
        out = fn.warp_images(square, A, (6, 6))
        assert torch.allclose(out, torch.rot90(square, k, dims=(-2, -1)), atol=1e-4)


# ------------------------------------------------------------------------------- intrinsics and policy


def test_anisotropic_camera_is_rejected_or_resampled(setup):
    scene, T0, T1, K, _ = setup
    Ka = K.clone()
    Ka[1] = 0.8 * K[0]  # fy != fx
    sample = render_pair(scene, T0, T1, Ka, SIZE)
    with pytest.raises(UserError, match="square pixels"):
        apply_rotation(sample, RotationParams(0.7))
    theta = 0.7
    out = apply_rotation(sample, RotationParams(theta, anisotropic="resample"))
    assert out.intrinsics[0] == pytest.approx(float(out.intrinsics[1]))
    ref = render_pair(scene, rolled_pose(T0, theta), rolled_pose(T1, theta), out.intrinsics, SIZE)
    both = interior(out.valid & ref.valid)
    assert float((out.flow - ref.flow).norm(dim=0)[both].max()) < 0.05


def test_intrinsics_layer_is_rebuilt_from_the_new_intrinsics(setup):
    *_, sample = setup
    sample = sample.replace(intrinsics_layer=fn.tartanvo_layer(sample.intrinsics[None], SIZE, (30, 44))[0])
    out = apply_rotation(sample, RotationParams(1.0))
    expected = fn.tartanvo_layer(out.intrinsics[None], SIZE, (30, 44))[0]
    assert torch.allclose(out.intrinsics_layer, expected)
    # theta = 0 changes nothing
    same = apply_rotation(sample, RotationParams(0.0))
    assert torch.allclose(same.intrinsics_layer, sample.intrinsics_layer, atol=1e-6)
    assert torch.allclose(same.flow, sample.flow, atol=1e-5) and torch.equal(same.valid, sample.valid)


def test_dynamic_mask_and_validity(setup):
    *_, sample = setup
    dynamic = torch.zeros(SIZE, dtype=torch.bool)
    dynamic[40:60, 50:90] = True
    out = apply_rotation(sample.replace(dynamic=dynamic), RotationParams(math.pi))  # a half turn
    assert torch.equal(out.dynamic, torch.rot90(dynamic, 2))
    assert out.valid.dtype == torch.bool and out.flow.dtype == sample.flow.dtype


# ------------------------------------------------------------------------------------------- sampling


def test_samplers_are_driven_by_the_generator():
    uniform = Rotation()
    draws = [uniform.sample_params(torch.Generator().manual_seed(5)).theta for _ in range(3)]
    assert draws[0] == draws[1] == draws[2]
    g = torch.Generator().manual_seed(0)
    thetas = [uniform.sample_params(g).degrees for _ in range(200)]
    assert all(0 <= t < 360 for t in thetas) and max(thetas) - min(thetas) > 300
    fixed = Rotation(angles=(90, 180, 270))
    g = torch.Generator().manual_seed(1)
    values = {round(fixed.sample_params(g).degrees, 9) for _ in range(60)}
    assert values == {90.0, 180.0, 270.0}
    with pytest.raises(UserError):
        Rotation(angles=())
    with pytest.raises(UserError):
        RotationParams(0.1, center="middle")


def test_batched_equals_unbatched(setup):
    *_, sample = setup
    params = RotationParams(0.9, out_size=(60, 88))
    single = apply_rotation(sample, params)
    batch = apply_rotation(collate_pairs([sample, sample]), params)
    assert torch.allclose(batch.flow[1], single.flow) and torch.allclose(batch.image1[0], single.image1)
    assert torch.allclose(batch.intrinsics[0], single.intrinsics)
    assert batch.meta[1]["augment"][0]["theta"] == pytest.approx(0.9)


def test_uint8_images_take_the_fast_path_and_agree(setup):
    """uint8 image pairs (kept uint8 until collation, as decoded) are resampled by OpenCV in fixed point:
    the same images as the float path up to rounding, and still uint8."""
    *_, sample = setup
    rounded = sample.replace(image0=sample.image0.round(), image1=sample.image1.round())
    as_u8 = rounded.replace(image0=rounded.image0.to(torch.uint8), image1=rounded.image1.to(torch.uint8))
    for params in (RotationParams(1.1), RotationParams(-0.4, crop=False)):
        f = apply_rotation(rounded, params)
        u = apply_rotation(as_u8, params)
        assert u.image0.dtype == torch.uint8 and u.image1.dtype == torch.uint8
        diff = (f.image1 - u.image1.float()).abs()
        assert float(diff.max()) <= 1.0 and float(diff.mean()) < 0.3
        assert torch.equal(f.T_c0_c1, u.T_c0_c1) and torch.equal(f.flow, u.flow)
