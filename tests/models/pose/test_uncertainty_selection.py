"""Uncertainty selection over k x k patches (paper Eq. 4–5) on hand-built examples, and its gradients."""

from __future__ import annotations

import math

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.pose.selection import select_by_uncertainty

# one channel, 4x4, k = 2 -> four patches; rows of U and of values V = 10*row + col
U = torch.tensor([
    [5.0, 1.0, 3.0, 9.0],
    [2.0, 4.0, 7.0, 0.5],
    [0.0, 6.0, 8.0, 4.0],
    [3.0, 3.0, 2.0, 6.0],
])
V = torch.tensor([[10.0 * r + c for c in range(4)] for r in range(4)])
# patch (0,0): min 1 at (0,1) -> 1; (0,1): min 0.5 at (1,3) -> 13; (1,0): min 0 at (2,0) -> 20;
# (1,1): min 2 at (3,2) -> 32
PICKED = [1.0, 13.0, 20.0, 32.0]
U_MIN = [1.0, 0.5, 0.0, 2.0]
INDEX = [1, 3, 0, 2]


def softmax(xs):
    e = [math.exp(x) for x in xs]
    return [x / sum(e) for x in e]


def test_hand_built_negated_weighting():
    sel = select_by_uncertainty(V.view(1, 1, 4, 4), U.view(1, 1, 4, 4), patch_size=2)
    weights = softmax([-u for u in U_MIN])
    assert sel.values.flatten().tolist() == PICKED
    assert sel.uncertainty.flatten().tolist() == U_MIN
    assert sel.index.flatten().tolist() == INDEX
    assert sel.weights.shape == (1, 1, 2, 2)
    assert sel.weights.flatten().tolist() == pytest.approx(weights, abs=1e-6)
    assert sel.local.shape == (1, 1)
    assert sel.local.item() == pytest.approx(sum(w * p for w, p in zip(weights, PICKED)), abs=1e-5)
    # the lowest-uncertainty patch (U = 0) weighs most
    assert sel.weights.flatten().argmax().item() == 2


def test_hand_built_paper_weighting_and_channels_are_independent():
    values = torch.stack([V, -V]).view(1, 2, 4, 4)
    unc = torch.stack([U, U.flip(-1)]).view(1, 2, 4, 4)
    sel = select_by_uncertainty(values, unc, patch_size=2, weighting="paper")
    w0 = softmax(U_MIN)
    assert sel.weights[0, 0].flatten().tolist() == pytest.approx(w0, abs=1e-6)
    assert sel.local[0, 0].item() == pytest.approx(sum(w * p for w, p in zip(w0, PICKED)), abs=1e-5)
    # channel 1: U mirrored left-right, values -V: patch (0,0) now holds U row0 [9,3] row1 [0.5,7] -> min 0.5
    # at (1,0) -> -10; (0,1): [1,5],[4,2] -> 1 at (0,2) -> -2; (1,0): [4,8],[6,2] -> 2 at (3,1) -> -31;
    # (1,1): [6,0],[3,3] -> 0 at (2,3) -> -23
    assert sel.values[0, 1].flatten().tolist() == [-10.0, -2.0, -31.0, -23.0]
    w1 = softmax([0.5, 1.0, 2.0, 0.0])
    assert sel.local[0, 1].item() == pytest.approx(sum(w * p for w, p in zip(w1, [-10, -2, -31, -23])), abs=1e-5)


def test_ties_pick_the_first_pixel_and_constant_uncertainty_gives_uniform_weights():
    sel = select_by_uncertainty(V.view(1, 1, 4, 4), torch.ones(1, 1, 4, 4), patch_size=2)
    assert sel.index.flatten().tolist() == [0, 0, 0, 0]
    assert sel.values.flatten().tolist() == [0.0, 2.0, 20.0, 22.0]
    assert sel.weights.flatten().tolist() == pytest.approx([0.25] * 4)


def test_gradients_reach_selected_values_and_uncertainties():
    values = V.view(1, 1, 4, 4).clone().requires_grad_(True)
    unc = U.view(1, 1, 4, 4).clone().requires_grad_(True)
    sel = select_by_uncertainty(values, unc, patch_size=2)
    sel.local.sum().backward()
    weights = softmax([-u for u in U_MIN])
    local = sum(w * p for w, p in zip(weights, PICKED))
    expected_v = torch.zeros(4, 4)
    expected_u = torch.zeros(4, 4)
    for (r, c), w, p in zip([(0, 1), (1, 3), (2, 0), (3, 2)], weights, PICKED):
        expected_v[r, c] = w
        expected_u[r, c] = -w * (p - local)  # d/du of softmax(-u)·p
    assert torch.allclose(values.grad[0, 0], expected_v, atol=1e-6)
    assert torch.allclose(unc.grad[0, 0], expected_u, atol=1e-4)


def test_paper_size_gives_280_patches():
    gen = torch.Generator().manual_seed(0)
    values, unc = torch.randn(2, 3, 112, 160, generator=gen), torch.rand(2, 3, 112, 160, generator=gen)
    sel = select_by_uncertainty(values, unc, patch_size=8)
    assert sel.weights.shape == (2, 3, 14, 20)
    assert torch.allclose(sel.weights.sum(dim=(-2, -1)), torch.ones(2, 3))
    # brute force over patches for one (b, c)
    patch = unc[1, 2, 8 * 5:8 * 6, 8 * 7:8 * 8]
    r, c = divmod(int(patch.argmin()), 8)
    assert sel.values[1, 2, 5, 7] == values[1, 2, 8 * 5 + r, 8 * 7 + c]


def test_size_and_patch_checks():
    with pytest.raises(UserError, match="does not split into 8x8 patches"):
        select_by_uncertainty(torch.zeros(1, 3, 112, 164), torch.zeros(1, 3, 112, 164))
    with pytest.raises(UserError, match="same shape"):
        select_by_uncertainty(torch.zeros(1, 3, 16, 16), torch.zeros(1, 1, 16, 16))
    with pytest.raises(UserError, match="positive integer"):
        select_by_uncertainty(torch.zeros(1, 3, 16, 16), torch.zeros(1, 3, 16, 16), patch_size=0)
    with pytest.raises(UserError, match="weighting"):
        select_by_uncertainty(torch.zeros(1, 3, 16, 16), torch.zeros(1, 3, 16, 16), weighting="max")
