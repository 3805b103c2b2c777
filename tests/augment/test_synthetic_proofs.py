"""Proofs against the project's synthetic renderer (`cuvo.synthetic`), on its `handheld` and `driving`
motions: the transformed scene is rendered directly (rolled cameras, the reversed pair) and compared with the
transformed ground truth. Independent of our own geometry code: the renderer has its own rasteriser, flow
and occlusion masks."""

from __future__ import annotations

import pytest
import torch

import cuvo.synthetic.world as world_mod
from cuvo.augment import ReversalParams, RotationParams, apply_reversal, apply_rotation
from .scene import rolled_pose

SIZE = (160, 224)


@pytest.fixture(scope="module", params=["handheld", "driving"])
def world_pair(request):
    torch.set_num_threads(1)
    cfg = world_mod.SynthConfig(frames=5, seed=4, style=request.param, width=SIZE[1], height=SIZE[0])
    world = world_mod.build_world(cfg)
    T = torch.from_numpy(world.T_w_c.copy())
    sample = world_mod.render_pair(world, T[2].numpy(), T[3].numpy(), world.intrinsics, SIZE)
    return world, T[2], T[3], sample


def interior(mask: torch.Tensor, border: int = 3) -> torch.Tensor:
    out = mask.clone()
    out[:border], out[-border:], out[:, :border], out[:, -border:] = False, False, False, False
    return out


@pytest.mark.parametrize("theta", [0.5, -2.3])
def test_rotation_matches_rendered_rolled_cameras(world_pair, theta):
    world, T0, T1, sample = world_pair
    out = apply_rotation(sample, RotationParams(theta))
    ref = world_mod.render_pair(world, rolled_pose(T0, theta).numpy(), rolled_pose(T1, theta).numpy(),
                                out.intrinsics.numpy(), SIZE)
    assert torch.allclose(out.T_c0_c1, ref.T_c0_c1, atol=1e-9, rtol=0)
    both = interior(out.valid & ref.valid)
    assert float(both.sum() / interior(ref.valid).sum()) > 0.8  # the mask keeps most pixels
    err = (out.flow - ref.flow).norm(dim=0)[both]
    assert float(err.max()) < 0.05, float(err.max())


def test_exact_reversal_matches_the_rendered_reversed_pair(world_pair):
    world, T0, T1, sample = world_pair
    ref = world_mod.render_pair(world, T1.numpy(), T0.numpy(), world.intrinsics, SIZE)
    out = apply_reversal(sample, ReversalParams("exact"))
    assert torch.allclose(out.T_c0_c1, ref.T_c0_c1, atol=1e-9, rtol=0)
    both = out.valid & ref.valid
    # our occlusion test and the renderer's masks agree on almost every pixel
    assert float((out.valid ^ ref.valid).float().mean()) < 0.02
    assert float((out.flow - ref.flow).norm(dim=0)[both].max()) < 0.05
    splat = apply_reversal(sample.replace(depth1=None), ReversalParams("exact"))
    both = interior(splat.valid & ref.valid)
    err = (splat.flow - ref.flow).norm(dim=0)[both]
    assert float(both.sum() / interior(ref.valid).sum()) > 0.85
    assert float(err.median()) < 0.005 and float(err.quantile(0.99)) < 0.1
