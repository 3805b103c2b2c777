"""Losses (paper Eq. 19–24) and the batched forward of the views."""

from __future__ import annotations

import math

import pytest
import torch

from cuvo.losses import (
    EPS,
    analogous_loss,
    normalize_translation,
    pose_loss,
    pose_loss_per_sample,
    translation_direction_error_deg,
)
from cuvo.train.views import forward_views


def test_normalize_translation_unit_and_guarded():
    t = torch.tensor([[3.0, 0.0, 4.0], [0.0, 0.0, 0.0], [1e-9, 0.0, 0.0]], dtype=torch.float64)
    n = normalize_translation(t)
    assert torch.allclose(n[0], torch.tensor([0.6, 0.0, 0.8], dtype=torch.float64))
    assert torch.equal(n[1], torch.zeros(3, dtype=torch.float64))  # zero stays zero, no NaN
    assert torch.allclose(n[2], torch.tensor([1e-9 / EPS, 0.0, 0.0], dtype=torch.float64))  # divided by ε
    assert torch.isfinite(n).all()


def test_normalize_translation_gradient_finite_at_zero():
    t = torch.zeros(2, 3, requires_grad=True)
    normalize_translation(t).sum().backward()
    assert torch.isfinite(t.grad).all()


def test_pose_loss_by_hand():
    pred = torch.tensor([[0.0, 0.0, 2.0, 0.1, -0.2, 0.3]])
    target = torch.tensor([[0.0, 3.0, 0.0, 0.0, 0.0, 0.0]])
    # T_norm: (0,0,1) vs (0,1,0) -> |.|_1 = 2; R: 0.1 + 0.2 + 0.3 = 0.6
    loss = pose_loss(pred, target)
    assert loss.trans.item() == pytest.approx(2.0)
    assert loss.rot.item() == pytest.approx(0.6)
    assert loss.total.item() == pytest.approx(2.6)
    weighted = pose_loss(pred, target, trans_weight=0.5, rot_weight=0.5)  # TartanVO's averaging
    assert weighted.total.item() == pytest.approx(1.3)


def test_pose_loss_scale_invariant_in_translation():
    g = torch.Generator().manual_seed(0)
    pred, target = torch.randn(5, 6, generator=g), torch.randn(5, 6, generator=g)
    scaled = pred.clone()
    scaled[:, :3] *= 7.5
    assert torch.allclose(pose_loss(pred, target).trans, pose_loss(scaled, target).trans, atol=1e-6)


def test_pose_loss_sample_weight_excludes_samples():
    g = torch.Generator().manual_seed(1)
    pred, target = torch.randn(4, 6, generator=g), torch.randn(4, 6, generator=g)
    w = torch.tensor([1.0, 0.0, 1.0, 0.0])
    masked = pose_loss(pred, target, sample_weight=w)
    kept = pose_loss(pred[[0, 2]], target[[0, 2]])
    assert torch.allclose(masked.total, kept.total)
    none = pose_loss(pred, target, sample_weight=torch.zeros(4))
    assert none.total.item() == 0.0


def test_pose_loss_keeps_float32_under_bf16():
    pred = torch.randn(3, 6).to(torch.bfloat16)
    target = torch.randn(3, 6)
    trans, rot = pose_loss_per_sample(pred, target)
    assert trans.dtype == torch.float32 and rot.dtype == torch.float32


def test_pose_loss_shape_errors():
    with pytest.raises(ValueError, match=r"\(B,6\)"):
        pose_loss(torch.zeros(3, 5), torch.zeros(3, 5))
    with pytest.raises(ValueError, match="differ"):
        pose_loss(torch.zeros(3, 6), torch.zeros(2, 6))


def test_analogous_loss_is_weighted_sum_of_views():
    g = torch.Generator().manual_seed(2)
    preds = [torch.randn(4, 6, generator=g) for _ in range(4)]
    targets = [torch.randn(4, 6, generator=g) for _ in range(4)]
    weights = (1.0, 0.5, 0.25, 2.0)
    joint = analogous_loss(preds, targets, weights)
    expected = sum(w * pose_loss(p, t).total for w, p, t in zip(weights, preds, targets))
    assert torch.allclose(joint.total, expected)
    assert len(joint.views) == 4 and joint.weights == weights
    single = analogous_loss(preds[:1], targets[:1], (1.0,))
    assert torch.allclose(single.total, pose_loss(preds[0], targets[0]).total)


def test_analogous_loss_argument_errors():
    with pytest.raises(ValueError, match="one prediction"):
        analogous_loss([torch.zeros(1, 6)], [torch.zeros(1, 6)], (1.0, 1.0))
    with pytest.raises(ValueError, match="at least one"):
        analogous_loss([], [], ())


def test_translation_direction_error():
    pred = torch.tensor([[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]])
    target = torch.tensor([[2.0, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0]])
    err = translation_direction_error_deg(pred, target)
    assert err.tolist() == pytest.approx([0.0, 90.0, 90.0], abs=1e-4)


def test_batched_views_forward_equals_separate_passes():
    """The pose network has no batch-dependent layers: one forward over all views = one forward per view."""
    from cuvo.models.pose.config import PoseNetConfig
    from cuvo.models.pose.posenet import PoseNet

    torch.manual_seed(0)
    net = PoseNet(PoseNetConfig.for_variant("baseline")).eval()
    g = torch.Generator().manual_seed(3)
    views = [{"flow_input": torch.randn(2, 2, 112, 160, generator=g),
              "intrinsics_layer": torch.randn(2, 2, 112, 160, generator=g)} for _ in range(3)]

    def fn(b):
        return net(b["flow_input"], b["intrinsics_layer"]).pose

    with torch.no_grad():
        joint = forward_views(fn, views, batched=True)
        chunked = forward_views(fn, views, batched=True, max_batch=4)
        separate = forward_views(fn, views, batched=False)
    for a, b, c in zip(joint, chunked, separate):
        assert a.shape == (2, 6)
        assert torch.allclose(a, c, atol=1e-5, rtol=1e-4)
        assert torch.allclose(b, c, atol=1e-5, rtol=1e-4)


def test_analogous_loss_gradient_matches_sum_of_view_gradients():
    torch.manual_seed(0)
    lin = torch.nn.Linear(8, 6)
    xs = [torch.randn(3, 8) for _ in range(3)]
    targets = [torch.randn(3, 6) for _ in range(3)]
    weights = (1.0, 0.7, 0.3)
    preds = forward_views(lambda b: lin(b["x"]), [{"x": x} for x in xs])
    analogous_loss(preds, targets, weights).total.backward()
    joint_grad = lin.weight.grad.clone()
    lin.zero_grad()
    for w, x, t in zip(weights, xs, targets):
        (w * pose_loss(lin(x), t).total).backward()
    assert torch.allclose(joint_grad, lin.weight.grad, atol=1e-6)
    assert math.isfinite(float(joint_grad.abs().sum()))


def test_l1_translation_term_has_an_antipodal_local_minimum_and_l2_has_none():
    """Why `trans_distance="l2"` exists: near T̂ = −T the L1 term of Eq. 20 decreases *towards* the antipode, the
    Euclidean distance increases away from the target everywhere."""
    target = torch.tensor([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    for r in (0.05, 0.1, 0.2):
        near = torch.tensor([[-math.sqrt(1 - 2 * r * r), r, r, 0.0, 0.0, 0.0]])
        exact = torch.tensor([[-1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
        l1_near, _ = pose_loss_per_sample(near, target)
        l1_exact, _ = pose_loss_per_sample(exact, target)
        assert float(l1_near) == pytest.approx(1 + math.sqrt(1 - 2 * r * r) + 2 * r, abs=1e-6)
        assert float(l1_near) > float(l1_exact)  # moving off the antipode costs: a local minimum
        l2_near, _ = pose_loss_per_sample(near, target, trans_distance="l2")
        l2_exact, _ = pose_loss_per_sample(exact, target, trans_distance="l2")
        assert float(l2_near) < float(l2_exact) == pytest.approx(2.0)  # the antipode is the maximum
        cos = -math.sqrt(1 - 2 * r * r)
        assert float(l2_near) == pytest.approx(math.sqrt(2 - 2 * cos), abs=1e-6)


def test_l2_translation_distance_is_finite_at_zero_and_rejects_unknown_names():
    p = torch.tensor([[0.3, 0.4, 0.5, 0.1, 0.0, 0.0]], requires_grad=True)
    trans, _ = pose_loss_per_sample(p, p.detach().clone(), trans_distance="l2")
    trans.sum().backward()
    assert float(trans.detach()) == pytest.approx(1e-6, abs=1e-6) and torch.isfinite(p.grad).all()
    with pytest.raises(ValueError, match="trans_distance"):
        pose_loss_per_sample(p, p, trans_distance="cos")
