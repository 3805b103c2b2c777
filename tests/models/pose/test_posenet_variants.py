"""CUVO pose network: the four Table VI variants, the decoder and U maps, fusion, stage-1 inputs, stage-2 init."""

from __future__ import annotations

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.pose import PoseNet, PoseNetConfig, TartanVOPoseNet, UNetDecoder, UncertaintyMaps
from cuvo.models.pose.selection import select_by_uncertainty
from cuvo.errors import WeightsError
from cuvo.weights.tartanvo import posenet_state_dict

H, W = 112, 160


def inputs(batch=1, seed=0):
    gen = torch.Generator().manual_seed(seed)
    flow = torch.randn(batch, 2, H, W, generator=gen) * 0.5
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float32), torch.arange(W, dtype=torch.float32), indexing="ij")
    k = torch.stack([(4 * u + 2 - 320) / 320, (4 * v + 2 - 224) / 320])[None].repeat(batch, 1, 1, 1)
    context = torch.randn(batch, 128, H // 2, W // 2, generator=gen)
    uncertainty = 1 + torch.rand(batch, 1, H, W, generator=gen) * 3
    return flow, k, context, uncertainty


def randomise(net: torch.nn.Module, seed: int = 0, scale: float = 0.05) -> None:
    """Perturb every parameter so outputs depend on the input (the default init is nearly input-independent)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * scale)


@pytest.mark.parametrize("variant", ["baseline", "context", "uncertainty", "full"])
def test_variants_forward_backward(variant):
    torch.manual_seed(0)
    net = PoseNet(PoseNetConfig.for_variant(variant))
    assert net.variant == variant
    flow, k, context, uncertainty = inputs(batch=2)
    flow.requires_grad_(True)
    out = net(flow, k, context=context, uncertainty=uncertainty)
    assert out.pose.shape == out.pose_global.shape == (2, 6)
    out.pose.square().sum().backward()
    assert flow.grad.abs().sum() > 0
    for name, p in net.named_parameters():
        assert p.grad is not None, name
    local = variant in ("uncertainty", "full")
    assert (out.pose_local is not None) == local
    if local:
        assert out.pixel_pose.shape == (2, 6, H, W)
        assert out.uncertainty_T.shape == out.uncertainty_R.shape == (2, 3, H, W)
        assert out.patch_weights.shape == out.selected_pose.shape == (2, 6, 14, 20)
        assert torch.allclose(out.pose, 0.5 * out.pose_global + 0.5 * out.pose_local, atol=1e-6)
        assert net.decoder.head.weight.grad.abs().sum() > 0
        assert net.uncertainty_maps.conv_T.weight.grad.abs().sum() > 0
        assert net.uncertainty_maps.conv_R.weight.grad.abs().sum() > 0
    else:
        assert torch.equal(out.pose, out.pose_global)
    if variant in ("context", "full"):
        assert net.context_attention.context_conv.weight.grad.abs().sum() > 0


def test_local_pose_is_the_selection_of_the_decoder_output():
    torch.manual_seed(0)
    net = PoseNet(PoseNetConfig(alpha_global=0.3, alpha_local=0.7))
    randomise(net)
    flow, k, context, uncertainty = inputs()
    with torch.no_grad():
        out = net(flow, k, context, uncertainty)
        u_T, u_R = net.uncertainty_maps(uncertainty)
        sel_T = select_by_uncertainty(out.pixel_pose[:, :3], u_T, 8)
        sel_R = select_by_uncertainty(out.pixel_pose[:, 3:], u_R, 8)
    assert torch.allclose(out.pose_local, torch.cat([sel_T.local, sel_R.local], 1), atol=1e-6)
    assert torch.allclose(out.pose, 0.3 * out.pose_global + 0.7 * out.pose_local, atol=1e-6)


@pytest.mark.parametrize("stage", ["firstconv", "layer2"])
def test_context_attention_at_other_stages(stage):
    torch.manual_seed(0)
    net = PoseNet(PoseNetConfig.for_variant("context", context_stage=stage))
    assert net.context_attention.context_conv.stride == ((1, 1) if stage == "firstconv" else (4, 4))
    flow, k, context, _ = inputs()
    with torch.no_grad():
        assert net(flow, k, context=context).pose.shape == (1, 6)
        # the C term reaches the output through the attention
        assert (net(flow, k, context=context).pose - net(flow, k).pose).abs().max() > 0
    with pytest.raises(UserError, match="context_stage: expected one of 'firstconv', 'layer1'"):
        PoseNetConfig(context_stage="layer9")


def test_identity_init_of_uncertainty_maps():
    maps = UncertaintyMaps()
    u = torch.rand(2, 1, 16, 24)
    u_T, u_R = maps(u)
    assert torch.equal(u_T, u.expand(-1, 3, -1, -1)) and torch.equal(u_R, u.expand(-1, 3, -1, -1))
    # replicate padding: a constant map stays constant even with random weights
    random_maps = UncertaintyMaps(init="default")
    c_T, _ = random_maps(torch.full((1, 1, 16, 24), 2.0))
    assert (c_T - c_T[:, :, :1, :1]).abs().max() < 1e-6


def test_decoder_uses_skips_and_input():
    torch.manual_seed(0)
    dec = UNetDecoder()
    feats = [torch.rand(1, c, h, w) for c, (h, w) in zip((32, 64, 128, 128, 256, 256),
                                                          ((56, 80), (28, 40), (14, 20), (7, 10), (4, 5), (2, 3)))]
    x = torch.rand(1, 4, H, W)
    out = dec(feats, x)
    assert out.shape == (1, 6, H, W)
    for i in range(6):
        changed = list(feats)
        changed[i] = changed[i] + 1.0
        assert (dec(changed, x) - out).abs().max() > 1e-6, i
    assert (dec(feats, x + 1.0) - out).abs().max() > 1e-6


def test_stage1_inputs_missing_context_and_uncertainty():
    torch.manual_seed(0)
    full = PoseNet(PoseNetConfig.for_variant("full"))
    randomise(full)
    base = PoseNet(PoseNetConfig.for_variant("baseline"))
    base.load_state_dict(full.global_state_dict())
    flow, k, context, uncertainty = inputs()
    with torch.no_grad():
        out = full(flow, k)  # stage 1: no C (attention skipped), constant U
        ref = base(flow, k)
        with_c = full(flow, k, context=context)
    assert torch.allclose(out.pose_global, ref.pose, atol=1e-6)
    assert (with_c.pose_global - out.pose_global).abs().max() > 1e-4
    # constant U = 1: uniform patch weights, the first pixel of every patch
    assert torch.allclose(out.patch_weights, torch.full_like(out.patch_weights, 1 / 280))
    assert torch.equal(out.selected_pose, out.pixel_pose[:, :, ::8, ::8])
    strict = PoseNet(PoseNetConfig(missing_context="error", missing_uncertainty="error"))
    with pytest.raises(UserError, match="needs context features"):
        strict(flow, k, uncertainty=uncertainty)
    with pytest.raises(UserError, match="needs an uncertainty map"):
        strict(flow, k, context=context)


def test_input_checks():
    net = PoseNet()
    flow, k, context, uncertainty = inputs()
    with pytest.raises(UserError, match="flow_input must be"):
        net(flow[:, :1], k)
    with pytest.raises(UserError, match="must match flow_input"):
        net(flow, torch.zeros(2, 2, H, W))
    with pytest.raises(UserError, match=r"context must be \(1, 128, 56, 80\)"):
        net(flow, k, context=context[:, :, :28])
    with pytest.raises(UserError, match=r"uncertainty must be \(1, 1, 112, 160\)"):
        net(flow, k, context=context, uncertainty=uncertainty[:, :, :56])
    with pytest.raises(UserError, match="global pose heads take 256x2x3"):
        net(torch.zeros(1, 2, 112, 224), torch.zeros(1, 2, 112, 224))
    with pytest.raises(UserError, match="does not split into 8x8"):
        net(torch.zeros(1, 2, 100, 160), torch.zeros(1, 2, 100, 160))
    with pytest.raises(UserError, match="unknown CUVO variant"):
        PoseNetConfig.for_variant("+C")


def test_parameter_counts_against_the_paper():
    counts = {v: sum(p.numel() for p in PoseNet(PoseNetConfig.for_variant(v)).parameters())
              for v in ("baseline", "context", "uncertainty", "full")}
    assert counts["baseline"] == 15_135_142  # TartanVO's VOFlowRes
    assert abs(counts["full"] - 19.92e6) <= 0.005e6  # the paper rounds to 0.01 M
    assert counts["full"] == 19_923_545
    assert counts["context"] - counts["baseline"] == counts["full"] - counts["uncertainty"] == 75_417


def test_stage2_initialisation_from_stage1_checkpoint(tmp_path):
    torch.manual_seed(0)
    stage1 = PoseNet(PoseNetConfig.for_variant("full"))
    randomise(stage1, seed=3)
    torch.save({"model": stage1.state_dict(), "epoch": 200}, tmp_path / "stage1.pt")
    flow, k, context, uncertainty = inputs(seed=5)

    torch.manual_seed(1)
    stage2 = PoseNet(PoseNetConfig.for_variant("full"))
    fresh = {n: t.clone() for n, t in stage2.state_dict().items()}
    stage2.load_global_from(posenet_state_dict(tmp_path / "stage1.pt", extra="ignore"))
    with torch.no_grad():
        expected = stage1(flow, k, uncertainty=uncertainty).pose_global
        got = stage2(flow, k, uncertainty=uncertainty).pose_global
    assert torch.allclose(got, expected, atol=1e-6)
    for name, value in stage2.state_dict().items():
        if name.startswith(("context_attention.", "decoder.", "uncertainty_maps.")):
            assert torch.equal(value, fresh[name]), name  # new modules stay at their initialisation
        else:
            assert torch.equal(value, stage1.state_dict()[name]), name

    base = PoseNet(PoseNetConfig.for_variant("baseline"))
    cuvo_checkpoint = {f"pose_net.{n}": t for n, t in stage1.state_dict().items()}
    base.load_global_from(posenet_state_dict(cuvo_checkpoint, extra="ignore"))
    with torch.no_grad():
        assert torch.allclose(base(flow, k).pose, expected, atol=1e-6)

    partial = {n: t for n, t in stage1.state_dict().items() if not n.startswith("layer5.2.")}
    with pytest.raises(WeightsError, match="missing keys: layer5.2.conv1.0.bias"):
        base.load_global_from(partial)
    with pytest.raises(WeightsError, match="takes a state dict .* got PosixPath"):
        base.load_global_from(tmp_path / "stage1.pt")  # files are read in cuvo.weights, not by the network


def test_stage2_initialisation_from_tartanvo_reference(shared_dir):
    ref = torch.load(shared_dir / "reference" / "tartanvo_posenet_ref.pt", weights_only=True)
    net = PoseNet(PoseNetConfig.for_variant("full")).eval()
    net.load_global_from(posenet_state_dict({f"module.flowPoseNet.{n}": t for n, t in ref["state_dict"].items()}))
    x = ref["input"]
    with torch.no_grad():
        out = net(x[:, :2], x[:, 2:])
    assert (out.pose_global - ref["output"]).abs().max() <= 1e-5
    assert isinstance(net, TartanVOPoseNet)
