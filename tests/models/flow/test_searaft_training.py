"""MoL uncertainty, the MoL negative log-likelihood with gamma weighting, and fine-tuning steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.flow import SEARAFT, endpoint_error, mol_nll, mol_uncertainty, sequence_mol_loss, train_step
from cuvo.models.flow.finetune import make_optimizer


pytestmark = pytest.mark.usefixtures("one_thread")


def random_info(batch=2, height=3, width=4, seed=0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    info = torch.randn(batch, 4, height, width, generator=generator, dtype=torch.float64) * 2
    info[:, 2] += 1.0
    return info


# -- uncertainty ------------------------------------------------------------------------------------


def test_paper_uncertainty_is_eq1_with_cuvo_component_order():
    info = random_info()
    w1, w2 = info[:, 1:2], info[:, 0:1]  # CUVO component 1 = official 1, component 2 = official 0
    beta2 = info[:, 2:3].clamp(0, 10)
    eq1 = (2 * torch.exp(w1) + torch.exp(w2 + 2 * beta2)) / (torch.exp(w1) + torch.exp(w2))
    assert torch.allclose(mol_uncertainty(info, "paper"), eq1, rtol=1e-12)
    assert mol_uncertainty(info).shape == (2, 1, 3, 4)


def test_exact_uncertainty_is_the_mixture_variance():
    info = torch.tensor([[[[0.3]], [[-0.4]], [[0.8]], [[-2.0]]]], dtype=torch.float64)  # (1,4,1,1)
    pi = torch.softmax(info[0, :2, 0, 0], dim=0).numpy()
    scales = np.array([math.exp(0.8), 1.0])  # official component 0 (log b = 0.8), component 1 (log b clamped to 0)
    rng = np.random.default_rng(0)
    component = rng.random(2_000_000) < pi[0]
    samples = rng.laplace(0.0, np.where(component, scales[0], scales[1]))
    exact = float(mol_uncertainty(info, "exact"))
    assert exact == pytest.approx(2 * (pi[1] + pi[0] * math.exp(1.6)), rel=1e-12)
    assert samples.var() == pytest.approx(exact, rel=0.01)
    paper = float(mol_uncertainty(info, "paper"))
    assert exact - paper == pytest.approx(pi[0] * math.exp(1.6), rel=1e-12)


def test_uncertainty_clamps_log_scale_and_is_stable_for_large_logits():
    info = torch.zeros(1, 4, 1, 2)
    info[0, 0] = torch.tensor([200.0, -200.0])  # all weight on the large component / on the small one
    info[0, 2] = torch.tensor([25.0, 25.0])  # clamped to var_max = 10
    paper = mol_uncertainty(info)
    assert torch.allclose(paper[0, 0, 0], torch.tensor([math.exp(20.0), 2.0]), rtol=1e-5)
    with pytest.raises(UserError, match="mode="):
        mol_uncertainty(info, mode="variance")
    with pytest.raises(UserError, match=r"\(B,4,H,W\)"):
        mol_uncertainty(info[:, :3])


# -- loss -------------------------------------------------------------------------------------------


def test_mol_nll_is_the_laplace_mixture_negative_log_density():
    info = random_info(seed=1)
    generator = torch.Generator().manual_seed(2)
    pred = torch.randn(2, 2, 3, 4, generator=generator, dtype=torch.float64) * 3
    gt = torch.randn(2, 2, 3, 4, generator=generator, dtype=torch.float64) * 3
    nll = mol_nll(pred, info, gt)
    pi = torch.softmax(info[:, :2], dim=1)
    b_large, b_small = torch.exp(info[:, 2].clamp(0, 10)), torch.exp(info[:, 3].clamp(0, 0))
    for c in range(2):
        e = (gt[:, c] - pred[:, c]).abs()
        density = pi[:, 0] / (2 * b_large) * torch.exp(-e / b_large) + pi[:, 1] / (2 * b_small) * torch.exp(-e / b_small)
        assert torch.allclose(nll[:, c], -torch.log(density), rtol=1e-10)


def test_sequence_loss_gamma_weights_and_masks():
    generator = torch.Generator().manual_seed(3)
    gt = torch.randn(1, 2, 4, 4, generator=generator)
    gt[0, :, 0, 0] = 500.0  # above max_flow: ignored
    valid = torch.ones(1, 4, 4)
    valid[0, 3, 3] = 0
    flows = [torch.randn(1, 2, 4, 4, generator=generator) for _ in range(3)]
    flows[1][0, 0, 2, 2] = float("nan")  # non-finite NLL: ignored
    infos = [torch.randn(1, 4, 4, 4, generator=generator) for _ in range(3)]
    keep = torch.ones(1, 4, 4, dtype=torch.bool)
    keep[0, 0, 0] = keep[0, 3, 3] = False
    expected = 0.0
    for i, (flow, info) in enumerate(zip(flows, infos)):
        nll = mol_nll(flow, info, gt)
        mask = keep[:, None].expand_as(nll) & torch.isfinite(nll)
        expected += 0.85 ** (2 - i) * float(nll[mask].mean())
    loss = sequence_mol_loss(flows, infos, gt, valid, gamma=0.85)
    assert float(loss) == pytest.approx(expected, rel=1e-6)


def shifted_pairs(shifts, height=96, width=128, seed=0):
    """Smooth random textures and crops moved by integer (u, v): image2(x) = image1(x - (u, v))."""
    generator = torch.Generator().manual_seed(seed)
    margin = 8
    canvas = torch.rand(len(shifts), 3, (height + 2 * margin) // 4, (width + 2 * margin) // 4, generator=generator)
    canvas = torch.nn.functional.interpolate(canvas, scale_factor=4, mode="bicubic", align_corners=False)
    canvas = canvas.clamp(0, 1) * 255
    image1, image2 = [], []
    for b, (u, v) in enumerate(shifts):
        image1.append(canvas[b, :, margin : margin + height, margin : margin + width])
        image2.append(canvas[b, :, margin - v : margin - v + height, margin - u : margin - u + width])
    flow = torch.tensor(shifts, dtype=torch.float32)[:, :, None, None].expand(len(shifts), 2, height, width)
    return torch.stack(image1), torch.stack(image2), flow.contiguous()


@pytest.mark.slow
def test_a_few_fine_tuning_steps_lower_the_epe():
    torch.manual_seed(0)
    model = SEARAFT("S")
    image1, image2, flow_gt = shifted_pairs([(3, 1), (-2, 2)], height=64, width=96)
    model.eval()
    with torch.no_grad():
        before = endpoint_error(model(image1, image2, iters=2).flow, flow_gt)
    optimizer, _ = make_optimizer(model, lr=1e-5)  # from random init, larger steps first blow the flow up
    losses = [train_step(model, optimizer, image1, image2, flow_gt, iters=2)["loss"] for _ in range(8)]
    model.eval()
    with torch.no_grad():
        after = endpoint_error(model(image1, image2, iters=2).flow, flow_gt)
    assert np.isfinite(losses).all()
    assert losses[-1] < losses[0]
    assert after < 0.9 * before, (before, after)
