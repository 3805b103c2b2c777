"""The full CUVO model: frozen SEA-RAFT -> pose network, the four variants at the paper's sizes, stage-2 init."""

from __future__ import annotations

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models import CUVO, CUVOConfig, PoseNet, PoseNetConfig
from cuvo.models.flow import SEARAFT, mol_uncertainty
from cuvo.models.flow.accelerate import accelerate
from cuvo.models.pose.encoding import encoding_to_motion
from cuvo.models.pose.inputs import flow_input, intrinsics_layer, uncertainty_input
from cuvo.weights.tartanvo import posenet_state_dict


POSE_PARAMS = {"baseline": 15_135_142, "context": 15_210_559, "uncertainty": 19_848_128, "full": 19_923_545}


def image_pair(height, width, seed=0):
    """A smooth random canvas and a copy shifted by (3, 2) px, values in [0, 255]."""
    gen = torch.Generator().manual_seed(seed)
    coarse = torch.rand(1, 3, height // 16 + 2, width // 16 + 2, generator=gen)
    canvas = torch.nn.functional.interpolate(coarse, size=(height + 8, width + 8), mode="bilinear",
                                             align_corners=False) * 255
    return canvas[:, :, 4:4 + height, 4:4 + width].contiguous(), canvas[:, :, 2:2 + height, 1:1 + width].contiguous()


def intrinsics_for(height, width):
    return torch.tensor([[0.5 * width, 0.5 * width, 0.5 * width - 0.5, 0.5 * height - 0.5]])


@pytest.fixture(scope="module")
def flow_net():
    torch.manual_seed(0)
    return SEARAFT("S")


def randomise(module, seed, scale=0.05):
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * scale)


# SEA-RAFT with 1 iteration for the full model; 0 (initial flow only, the cheap path) for the others
@pytest.mark.parametrize("variant,iters", [("baseline", 0), ("context", 0), ("uncertainty", 0), ("full", 1)])
def test_variants_forward_backward_at_paper_size(variant, iters, flow_net):
    torch.manual_seed(0)
    model = CUVO(CUVOConfig(variant=variant, flow_iters=iters), flow_net=flow_net).train()
    assert not model.flow_net.training and model.pose_net.training
    image0, image1 = image_pair(448, 640)
    out = model(image0, image1, intrinsics_for(448, 640))
    assert out.pose.shape == out.pose_global.shape == (1, 6)
    assert out.T_c0_c1.shape == (1, 4, 4)
    assert out.T_c0_c1.dtype == torch.float64 and torch.allclose(out.T_c0_c1, encoding_to_motion(out.pose.double()))
    assert out.flow.shape == (1, 2, 448, 640) and len(out.flows) == len(out.infos) == 1
    assert out.flow_input.shape == out.intrinsics_layer.shape == (1, 2, 112, 160)
    assert out.uncertainty.shape == (1, 1, 448, 640) and out.context.shape == (1, 128, 56, 80)
    local = variant in ("uncertainty", "full")
    assert (out.pixel_pose is not None) == local
    if local:
        assert out.pixel_pose.shape == (1, 6, 112, 160)
        assert out.uncertainty_T.shape == out.uncertainty_R.shape == (1, 3, 112, 160)
        assert out.patch_weights.shape == (1, 6, 14, 20)
        assert torch.allclose(out.pose, 0.5 * (out.pose_global + out.pose_local), atol=1e-6)
    out.pose.square().sum().backward()
    assert all(p.grad is None and not p.requires_grad for p in model.flow_net.parameters())
    assert all(p.grad is not None for p in model.pose_net.parameters())
    assert sum(p.numel() for p in model.trainable_parameters()) == POSE_PARAMS[variant]


def test_pose_inputs_are_built_from_searaft_outputs(flow_net):
    model = CUVO(CUVOConfig(variant="full", flow_iters=0, uncertainty_mode="exact", context_source="context"),
                 flow_net=flow_net).eval()
    image0, image1 = image_pair(288, 544, seed=1)
    K = intrinsics_for(288, 544)
    with torch.no_grad():
        out = model(image0, image1, K)
        direct = accelerate(flow_net)(image0, image1, iters=0)  # CUVO runs SEA-RAFT through the engine
        again = model.pose_net(flow_input(direct.flow), intrinsics_layer(K, (288, 544)), direct.context,
                               uncertainty_input(mol_uncertainty(direct.infos[-1], mode="exact")))
    assert torch.equal(out.flow, direct.flow)
    assert torch.equal(out.context, direct.context)
    assert torch.allclose(out.flow_input, flow_input(direct.flow))
    assert torch.allclose(out.uncertainty, mol_uncertainty(direct.infos[-1], mode="exact"))
    assert torch.allclose(out.pose, again.pose, atol=1e-6)
    with torch.no_grad():
        hidden_model = CUVO(CUVOConfig(variant="context", flow_iters=0), flow_net=flow_net).eval()
        assert torch.equal(hidden_model(image0, image1, K).context, direct.hidden)


def test_size_checks(flow_net):
    model = CUVO(CUVOConfig(variant="baseline"), flow_net=flow_net)
    K = intrinsics_for(256, 512)
    with pytest.raises(UserError, match="global pose heads take 256x2x3"):
        model(torch.zeros(1, 3, 256, 512), torch.zeros(1, 3, 256, 512), K)
    with pytest.raises(UserError, match="multiple of 4"):
        model(torch.zeros(1, 3, 450, 640), torch.zeros(1, 3, 450, 640), K)
    with pytest.raises(UserError, match=r"intrinsics must be \(1,4\)"):
        model(torch.zeros(1, 3, 448, 640), torch.zeros(1, 3, 448, 640), torch.zeros(4))
    with pytest.raises(UserError, match="differ in shape"):
        model(torch.zeros(1, 3, 448, 640), torch.zeros(1, 3, 448, 320), K)
    full = CUVO(CUVOConfig(variant="full", flow_iters=0), flow_net=flow_net)
    with pytest.raises(UserError, match="8x8 selection patches"):  # pose input 100x160, checked before SEA-RAFT
        full(torch.zeros(1, 3, 400, 640), torch.zeros(1, 3, 400, 640), intrinsics_for(400, 640))
    with pytest.raises(UserError, match="pose config is the 'baseline' variant"):
        CUVOConfig(variant="full", pose=PoseNetConfig.for_variant("baseline"))


def test_stage2_init_reproduces_stage1_outputs(flow_net, tmp_path):
    """After loading a stage-1 checkpoint, `baseline` gives the stage-1 pose and the global branch of `full`
    the stage-1 global pose (on the stage-1 inputs: flow and K^c, no C)."""
    image0, image1 = image_pair(288, 544, seed=2)
    K = intrinsics_for(288, 544)
    stage1 = {}
    for variant in ("baseline", "full"):
        torch.manual_seed(10)
        stage1[variant] = PoseNet(PoseNetConfig.for_variant(variant)).eval()
        randomise(stage1[variant], seed=11)
        torch.save({"state_dict": stage1[variant].state_dict(), "epoch": 200}, tmp_path / f"stage1_{variant}.pt")

    baseline = CUVO(CUVOConfig(variant="baseline", flow_iters=0), flow_net=flow_net).eval()
    baseline.init_pose_from(posenet_state_dict(tmp_path / "stage1_baseline.pt", extra="ignore"))
    with torch.no_grad():
        out = baseline(image0, image1, K)
        expected = stage1["baseline"](out.flow_input, out.intrinsics_layer).pose
    assert expected.abs().max() > 1e-2
    assert torch.allclose(out.pose, expected, atol=1e-6)

    full = CUVO(CUVOConfig(variant="full", flow_iters=0), flow_net=flow_net).eval()
    decoder_before = full.pose_net.decoder.head.weight.clone()
    full.init_pose_from(posenet_state_dict(tmp_path / "stage1_full.pt", extra="ignore"))
    assert torch.equal(full.pose_net.decoder.head.weight, decoder_before)
    with torch.no_grad():
        got = full.pose_net(out.flow_input, out.intrinsics_layer).pose_global
        expected = stage1["full"](out.flow_input, out.intrinsics_layer).pose_global
    assert torch.allclose(got, expected, atol=1e-6)


# -- the small configuration: 224x320 flow input (downscale 2), widths x 0.5 ---------------------------------

SMALL_POSE_PARAMS = 5_107_773


def small_config(**overrides):
    return CUVOConfig(variant="full", image_size=(224, 320),
                      pose=PoseNetConfig.for_variant("full", width_multiplier=0.5), **overrides)


def test_default_configs_are_the_paper():
    config = CUVOConfig()
    assert config.image_size == (448, 640) and config.downscale == 4 and config.pose_input_size == (112, 160)
    assert config.pose == PoseNetConfig.for_variant("full") and config.pose.is_tartanvo_layout
    assert config.pose.stage_channels == (64, 128, 128, 256, 256) and config.pose.firstconv_channels == 32


def test_small_config_forward_backward_at_224x320(flow_net):
    torch.manual_seed(0)
    config = small_config(flow_iters=1)
    assert config.downscale == 2 and config.pose_input_size == (112, 160)
    model = CUVO(config, flow_net=flow_net).train()
    assert sum(p.numel() for p in model.trainable_parameters()) == SMALL_POSE_PARAMS
    image0, image1 = image_pair(224, 320, seed=3)
    K = intrinsics_for(224, 320)
    out = model(image0, image1, K)
    assert out.pose.shape == (1, 6) and out.flow.shape == (1, 2, 224, 320) and len(out.flows) == 1
    assert out.flow_input.shape == out.intrinsics_layer.shape == (1, 2, 112, 160)
    assert out.context.shape == (1, 128, 28, 40)  # = layer1's 28x40 grid: the context conv runs at stride 1
    assert out.pixel_pose.shape == (1, 6, 112, 160) and out.patch_weights.shape == (1, 6, 14, 20)
    # the inputs follow the derived downscale 2
    assert torch.allclose(out.flow_input, flow_input(out.flow, downscale=2))
    assert torch.allclose(out.intrinsics_layer, intrinsics_layer(K, (224, 320), downscale=2))
    with torch.no_grad():
        again = model.pose_net(out.flow_input, out.intrinsics_layer, out.context,
                               uncertainty_input(out.uncertainty, downscale=2))
    assert torch.allclose(out.pose, again.pose, atol=1e-6)
    out.pose.square().sum().backward()
    assert all(p.grad is None for p in model.flow_net.parameters())
    for name, p in model.pose_net.named_parameters():
        assert p.grad is not None, name
    assert model.pose_net.context_attention.context_conv.weight.grad.abs().sum() > 0


def test_small_config_widths_flow_through():
    config = small_config()
    assert config.pose.firstconv_channels == 16 and config.pose.stage_channels == (32, 64, 64, 128, 128)
    net = PoseNet(config.pose)
    assert net.stage_widths == {"firstconv": 16, "layer1": 32, "layer2": 64, "layer3": 64, "layer4": 128,
                                "layer5": 128}
    assert net.voflow_trans[0][0].in_features == 768
    assert net.context_attention.context_conv.out_channels == 32
    assert net.decoder.levels[0].conv1[0].in_channels == 128 + 128


def test_image_size_must_give_an_integer_downscale():
    for bad in ((300, 400), (224, 640), (448, 320), (56, 80)):
        with pytest.raises(UserError, match=r"must be the 112x160 pose input times one integer d >= 1"):
            CUVOConfig(image_size=bad)
    with pytest.raises(UserError, match=r"image_size: expected list of 2 \(integer, integer\), got 1 values"):
        CUVOConfig(image_size=(224,))
    assert CUVOConfig(image_size=[224, 320]).image_size == (224, 320)
    assert CUVOConfig(image_size=(112, 160)).downscale == 1


def test_small_model_rejects_paper_size_images(flow_net):
    model = CUVO(small_config(flow_iters=0), flow_net=flow_net)
    with pytest.raises(UserError, match="global pose heads take 128x2x3"):  # 448x640 / 2 = 224x320 pose input
        model(torch.zeros(1, 3, 448, 640), torch.zeros(1, 3, 448, 640), intrinsics_for(448, 640))
    with pytest.raises(UserError, match="multiple of 2"):
        model(torch.zeros(1, 3, 225, 320), torch.zeros(1, 3, 225, 320), intrinsics_for(225, 320))


def test_config_dict_round_trip():
    import json

    for config in (CUVOConfig(), small_config(flow_iters=2, uncertainty_mode="exact"),
                   CUVOConfig(variant="baseline", image_size=(224, 320))):
        plain = config.to_dict()
        assert plain["image_size"] == list(config.image_size) and isinstance(plain["pose"], dict)
        assert CUVOConfig.from_dict(json.loads(json.dumps(plain))) == config
    assert CUVOConfig.from_dict({}) == CUVOConfig()
    # the pose switches default to the variant's
    config = CUVOConfig.from_dict({"variant": "context", "image_size": [224, 320],
                                   "pose": {"stage_channels": [32, 64, 64, 128, 128]}})
    assert config.pose.variant == "context" and config.pose.stage_channels == (32, 64, 64, 128, 128)
    with pytest.raises(UserError, match="unknown key 'imagesize' \\(did you mean 'image_size'\\?\\)"):
        CUVOConfig.from_dict({"imagesize": [224, 320]})
    with pytest.raises(UserError, match="unknown key 'pose.width'"):
        CUVOConfig.from_dict({"pose": {"width": 0.5}})
    with pytest.raises(UserError, match="variant: expected one of 'baseline', 'context', 'uncertainty', 'full', got 'huge'"):
        CUVOConfig(variant="huge")  # built in code: the same check as a file
    with pytest.raises(UserError, match="pose.weighting: expected one of 'negated', 'paper', got 'softmax'"):
        CUVOConfig.from_dict({"pose": {"weighting": "softmax"}})
