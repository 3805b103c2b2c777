"""Temporal reversal, exact and paper modes: the exact backward flow is the rigid flow of (depth 1, T⁻¹, K)
and what the reversed pair renders; splatting recovers it without depth; the paper's form is measured."""

from __future__ import annotations

import pytest
import torch

from cuvo.augment import ReversalParams, TemporalReversal, apply_reversal, invert_flow_splat
from cuvo.augment import functional as fn
from .scene import render_pair, standard_setup
from cuvo.data.sample import collate_pairs
from cuvo.errors import UserError
from cuvo.geometry import in_view, rigid_flow, se3_inverse, transform_to_pose6, warp_backward

SIZE = (120, 176)
KINDS = ["mixed", "forward", "rotation"]


@pytest.fixture(scope="module")
def pairs():
    torch.set_num_threads(1)
    out = {}
    for kind in KINDS:
        scene, T0, T1, K = standard_setup(SIZE, kind)
        out[kind] = (scene, T0, T1, K, render_pair(scene, T0, T1, K, SIZE))
    return out


def interior(mask: torch.Tensor, border: int = 2) -> torch.Tensor:
    out = mask.clone()
    out[:border], out[-border:], out[:, :border], out[:, -border:] = False, False, False, False
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_exact_backward_flow_is_rigid_flow_of_depth1_and_inverse_motion(pairs, kind):
    scene, T0, T1, K, sample = pairs[kind]
    out = apply_reversal(sample, ReversalParams("exact"))
    assert torch.allclose(out.T_c0_c1, se3_inverse(sample.T_c0_c1[None])[0], atol=1e-12, rtol=0)
    expected, in_front = rigid_flow(sample.depth1[None].double(), se3_inverse(sample.T_c0_c1[None]), K[None])
    assert torch.equal(out.valid, out.valid & in_front[0] & in_view(expected)[0])
    err = (expected[0] - out.flow.double()).norm(dim=0)[out.valid]
    assert float(err.max()) < 1e-3
    # the reversed pair rendered directly: the same images, depths, flow, mask and motion
    ref = render_pair(scene, T1, T0, K, SIZE)
    assert torch.equal(out.image0, ref.image0) and torch.equal(out.depth0, ref.depth0)
    assert torch.allclose(out.T_c0_c1, ref.T_c0_c1, atol=1e-9, rtol=0)
    assert torch.equal(out.valid, ref.valid)
    assert float((out.flow - ref.flow).norm(dim=0)[out.valid].max()) < 1e-3


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("with_depth0", [True, False])
def test_splatted_inverse_matches_the_exact_backward_flow(pairs, kind, with_depth0):
    """Without depth 1 the backward flow is the forward flow inverted by splatting, holes and collisions
    masked: it covers nearly all of the exact flow's valid pixels and agrees to a few thousandths of a pixel
    (the rare misses sit on occlusion edges)."""
    *_, sample = pairs[kind]
    exact = apply_reversal(sample, ReversalParams("exact", backward_flow="depth"))
    src = sample if with_depth0 else sample.replace(depth0=None)
    splat = apply_reversal(src.replace(depth1=None), ReversalParams("exact"))  # auto -> splat
    assert splat.meta["augment"][0]["backward_flow"] == "auto"
    both = interior(splat.valid & exact.valid)
    coverage = float(both.sum() / interior(exact.valid).sum())
    false_valid = float((splat.valid & ~exact.valid).float().mean())
    err = (splat.flow - exact.flow).norm(dim=0)[both]
    assert coverage > 0.95 and false_valid < 0.02
    assert float(err.median()) < 0.005 and float(err.quantile(0.99)) < 0.05
    assert float((err > 0.1).float().mean()) < 0.002


def test_splat_holes_are_masked():
    """A forward flow that stretches a region 3x leaves holes between its landing points: marked invalid."""
    H, W = 20, 40
    u = torch.arange(W, dtype=torch.float32)
    flow = torch.zeros(1, 2, H, W)
    flow[0, 0] = torch.where(u < 10, 2 * u, 20.0 + (u - 10) * 0)[None]  # x1 = 3x for x < 10
    flow[0, 0, :, 10:] = 20.0
    backward, valid = invert_flow_splat(flow)
    holes = valid[0, 5, :30]
    assert not holes.all() and holes[::3].all()  # every third target received a landing point
    ok = valid[0]
    x1 = u.expand(H, W)
    expected = torch.where(x1 < 30, -(2 / 3) * x1, torch.full_like(x1, -20.0))
    assert torch.allclose(backward[0, 0][ok], expected[ok], atol=1e-4)


def test_paper_mode_is_the_negated_vector_and_flow(pairs):
    *_, sample = pairs["mixed"]
    out = apply_reversal(sample, ReversalParams("paper"))
    assert torch.allclose(transform_to_pose6(out.T_c0_c1[None]), -transform_to_pose6(sample.T_c0_c1[None]), atol=1e-12)
    assert torch.equal(out.flow, -sample.flow) and torch.equal(out.valid, sample.valid)
    assert torch.equal(out.image0, sample.image1) and torch.equal(out.depth1, sample.depth0)
    # an approximation: the exact backward flow differs by pixels, the exact motion by (I - Rᵀ) t
    exact = apply_reversal(sample, ReversalParams("exact"))
    both = out.valid & exact.valid
    assert float((out.flow - exact.flow).norm(dim=0)[both].mean()) > 0.3
    R, t = sample.T_c0_c1[:3, :3], sample.T_c0_c1[:3, 3]
    assert torch.allclose(out.T_c0_c1[:3, 3] - exact.T_c0_c1[:3, 3], (R.T - torch.eye(3, dtype=R.dtype)) @ t)


@pytest.mark.parametrize("mode", ["exact", "paper"])
def test_reversal_twice_is_identity(pairs, mode):
    *_, sample = pairs["mixed"]
    twice = apply_reversal(apply_reversal(sample, ReversalParams(mode)), ReversalParams(mode))
    assert torch.equal(twice.image0, sample.image0) and torch.equal(twice.image1, sample.image1)
    assert torch.equal(twice.depth0, sample.depth0) and torch.equal(twice.depth1, sample.depth1)
    assert torch.allclose(twice.T_c0_c1, sample.T_c0_c1, atol=1e-12, rtol=0)
    if mode == "paper":
        assert torch.equal(twice.flow, sample.flow) and torch.equal(twice.valid, sample.valid)
    else:
        both = twice.valid & sample.valid
        assert float(both.sum() / sample.valid.sum()) > 0.99
        assert float((twice.flow - sample.flow).norm(dim=0)[both].max()) < 1e-3


def test_exact_reversal_twice_by_splatting(pairs):
    *_, sample = pairs["mixed"]
    src = sample.replace(depth0=None, depth1=None)
    twice = apply_reversal(apply_reversal(src, ReversalParams("exact")), ReversalParams("exact"))
    both = interior(twice.valid & sample.valid)
    assert float(both.sum() / interior(sample.valid).sum()) > 0.9
    err = (twice.flow - sample.flow).norm(dim=0)[both]
    assert float(err.median()) < 0.005 and float(err.quantile(0.99)) < 0.05


def test_image_level_reversal_is_consistent_with_the_inverse_motion(pairs):
    """Stage 2: image 1' warped by the rigid flow of (depth 0', T', K) predicts image 0'; the paper's motion
    does so slightly worse (its translation is off by (I - Rᵀ) t), the unreversed motion much worse."""
    *_, sample = pairs["mixed"]

    def photometric(s, T):
        flow, in_front = rigid_flow(s.depth0[None].double(), T[None], s.intrinsics[None])
        pred = warp_backward(s.image1[None], flow)[0]
        m = interior(in_front[0] & in_view(flow)[0], 3)
        return float((pred - s.image0.double()).abs().mean(0)[m].mean())

    images = sample.replace(flow=None, valid=None)
    exact = apply_reversal(images, ReversalParams("exact"))
    paper = apply_reversal(images, ReversalParams("paper"))
    assert exact.flow is None and exact.valid is None
    assert photometric(exact, exact.T_c0_c1) < 1.0
    good = photometric(exact, exact.T_c0_c1)
    assert photometric(paper, paper.T_c0_c1) > 1.05 * good  # a small but systematic misalignment
    assert photometric(exact, sample.T_c0_c1) > 3 * good  # the unreversed motion: far off


def test_dynamic_pixels_use_the_splatted_flow(pairs):
    """A region marked dynamic: its mask is carried to frame 1 by splatting, and there the backward flow comes
    from splatting the (non-rigid) forward flow instead of from depth."""
    *_, sample = pairs["mixed"]
    dynamic = torch.zeros(SIZE, dtype=torch.bool)
    dynamic[30:60, 40:90] = True
    flow = sample.flow.clone()
    flow[:, dynamic] += torch.tensor([[3.0], [-1.0]])  # the object moves by itself
    moving = sample.replace(flow=flow, dynamic=dynamic)
    out = apply_reversal(moving, ReversalParams("exact"))
    splatted = fn.splat_mask(dynamic[None], flow[None], sample.valid[None], sample.depth0[None])[0]
    assert torch.equal(out.dynamic, splatted) and out.dynamic.sum() > 0.8 * dynamic.sum()
    inv, ok = invert_flow_splat(flow[None], sample.valid[None], sample.depth0[None])
    region = out.dynamic & ok[0]
    assert torch.allclose(out.flow[:, region], inv[0][:, region])
    assert torch.equal(out.valid[out.dynamic], ok[0][out.dynamic])


def test_errors_and_images_only(pairs):
    *_, sample = pairs["mixed"]
    with pytest.raises(UserError, match="depth1"):
        apply_reversal(sample.replace(depth1=None), ReversalParams("exact", backward_flow="depth"))
    with pytest.raises(UserError, match="reversal mode"):
        ReversalParams("approximate")
    out = TemporalReversal("exact")(sample.replace(flow=None, valid=None, dynamic=torch.zeros(SIZE, dtype=torch.bool)))
    assert out.dynamic is None  # cannot be carried to frame 1 without flow


def test_batched_equals_unbatched(pairs):
    *_, sample = pairs["rotation"]
    single = apply_reversal(sample, ReversalParams("exact"))
    batch = apply_reversal(collate_pairs([sample, sample]), ReversalParams("exact"))
    assert torch.allclose(batch.flow[0], single.flow) and torch.equal(batch.valid[1], single.valid)
    assert len(batch.meta) == 2 and batch.meta[0]["augment"][0]["mode"] == "exact"
