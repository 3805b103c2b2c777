"""Mirrors, proven against geometry: the mirrored flow is the rigid flow of the mirrored scene, the mirrored
images are what a mirrored camera renders, and mirroring twice is the identity."""

from __future__ import annotations

import pytest
import torch

from cuvo.augment import HorizontalMirror, MirrorParams, VerticalMirror, apply_mirror
from cuvo.augment import functional as fn
from .scene import mirrored_pose, render_pair, standard_setup
from cuvo.data.sample import collate_pairs
from cuvo.geometry import rigid_flow, warp_backward

SIZE = (120, 176)
AXES = ["horizontal", "vertical"]


@pytest.fixture(scope="module")
def setup():
    torch.set_num_threads(1)
    scene, T0, T1, K = standard_setup(SIZE, "mixed")
    sample = render_pair(scene, T0, T1, K, SIZE, meta={"sequence": "test"})
    return scene, T0, T1, K, sample


def interior(mask: torch.Tensor, border: int = 2) -> torch.Tensor:
    out = mask.clone()
    out[:border], out[-border:], out[:, :border], out[:, -border:] = False, False, False, False
    return out


@pytest.mark.parametrize("axis", AXES)
def test_flow_equals_rigid_flow_of_mirrored_depth_motion_intrinsics(setup, axis):
    """Stage 1 (flow level): depth + motion + K directly."""
    *_, sample = setup
    out = apply_mirror(sample.replace(image0=None, image1=None), MirrorParams(axis))
    expected, in_front = rigid_flow(out.depth0[None].double(), out.T_c0_c1[None], out.intrinsics[None])
    valid = interior(out.valid & in_front[0])
    err = (expected[0] - out.flow.double()).norm(dim=0)[valid]
    assert valid.float().mean() > 0.5
    assert float(err.max()) < 0.05 and float(err.max()) < 1e-3  # a permutation: exact up to float32 storage


@pytest.mark.parametrize("axis", AXES)
def test_matches_the_rendered_mirrored_cameras(setup, axis):
    """The transformed scene rendered directly: cameras with the mirrored (improper) frame `T_w_c M`, the
    mirrored intrinsics. Images (stage 2), depth, flow, valid mask and motion all agree."""
    scene, T0, T1, K, sample = setup
    out = apply_mirror(sample, MirrorParams(axis))
    Km = fn.mirror_intrinsics(K[None], SIZE, axis)[0]
    ref = render_pair(scene, mirrored_pose(T0, axis), mirrored_pose(T1, axis), Km, SIZE)
    assert torch.allclose(out.intrinsics, ref.intrinsics, atol=1e-12)
    assert torch.allclose(out.T_c0_c1, ref.T_c0_c1, atol=1e-9, rtol=0)
    assert torch.allclose(out.image0, ref.image0, atol=1e-2) and torch.allclose(out.image1, ref.image1, atol=1e-2)
    finite = torch.isfinite(ref.depth0)
    assert torch.allclose(out.depth0[finite], ref.depth0[finite], rtol=1e-5)
    both = interior(out.valid & ref.valid)
    assert (out.valid ^ ref.valid).float().mean() < 1e-3
    assert float((out.flow - ref.flow).norm(dim=0)[both].max()) < 0.05


@pytest.mark.parametrize("axis", AXES)
def test_images_are_consistent_with_the_mirrored_geometry(setup, axis):
    """Stage 2 (image level): warping the mirrored image 1 with the rigid flow of the mirrored geometry gives
    the mirrored image 0 — as well as for the original pair, and much better than with the unmirrored motion."""
    *_, sample = setup
    out = apply_mirror(sample, MirrorParams(axis))

    def photometric(s, T):
        flow, in_front = rigid_flow(s.depth0[None].double(), T[None], s.intrinsics[None])
        pred = warp_backward(s.image1[None], flow)[0]
        m = interior(s.valid & in_front[0], 3)
        return float((pred - s.image0.double()).abs().mean(0)[m].mean())

    base = photometric(sample, sample.T_c0_c1)
    mirrored = photometric(out, out.T_c0_c1)
    wrong = photometric(out, sample.T_c0_c1)
    assert mirrored < base + 0.05
    assert wrong > 5 * mirrored


@pytest.mark.parametrize("axis", AXES)
def test_mirror_twice_is_identity(setup, axis):
    *_, sample = setup
    sample = sample.replace(dynamic=torch.zeros(SIZE, dtype=torch.bool), intrinsics_layer=torch.randn(2, 30, 44))
    twice = apply_mirror(apply_mirror(sample, MirrorParams(axis)), MirrorParams(axis))
    for name in ("image0", "image1", "flow", "valid", "depth0", "depth1", "dynamic", "intrinsics_layer",
                 "intrinsics"):
        assert torch.equal(getattr(twice, name), getattr(sample, name)), name
    assert torch.allclose(twice.T_c0_c1, sample.T_c0_c1, atol=1e-12, rtol=0)
    assert [r["axis"] for r in twice.meta["augment"]] == [axis, axis]
    assert "augment" not in sample.meta  # the input is never modified


def test_intrinsics_layer_follows_the_mirror():
    """The layer flips with the pixels and its matching channel changes sign; it stays TartanVO's construction
    for the mirrored camera up to the constant 1/fx of its +0.5 half-pixel term."""
    K = torch.tensor([[320.0, 320.0, 319.5, 223.5]], dtype=torch.float64)
    layer = fn.tartanvo_layer(K, (448, 640), (112, 160))
    h = fn.mirror_intrinsics_layer(layer, "horizontal")
    rebuilt = fn.tartanvo_layer(fn.mirror_intrinsics(K, (448, 640), "horizontal"), (448, 640), (112, 160))
    diff = rebuilt - h
    assert torch.allclose(diff[:, 0], torch.full_like(diff[:, 0], 1 / 320.0), atol=1e-6)
    assert torch.allclose(diff[:, 1], torch.zeros_like(diff[:, 1]), atol=1e-6)


def test_batched_equals_unbatched_and_classes(setup):
    *_, sample = setup
    batch = collate_pairs([sample, sample])
    for transform, axis in ((HorizontalMirror(), "horizontal"), (VerticalMirror(), "vertical")):
        params = transform.sample_params(torch.Generator().manual_seed(0))
        assert params == MirrorParams(axis)
        single = transform(sample)
        batched = transform.apply(batch, params)
        assert torch.equal(batched.flow[1], single.flow) and torch.equal(batched.image0[0], single.image0)
        assert torch.allclose(batched.T_c0_c1[0], single.T_c0_c1)
        assert batched.meta[0]["augment"][-1]["axis"] == axis
