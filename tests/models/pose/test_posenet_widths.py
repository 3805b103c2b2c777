"""Encoder widths as config fields (a small pose network), the dict round trip, and the context attention's
stride derived from the actual sizes (C from a flow input d times the pose input, d != 4)."""

from __future__ import annotations

import json

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.pose import PoseNet, PoseNetConfig, TartanVOPoseNet, pose_downscale, scaled_widths
from cuvo.models.pose.attention import ContextAttention, fitting_stride
from cuvo.models.summary import config_summary, model_summary
from cuvo.errors import WeightsError
from cuvo.weights.tartanvo import posenet_state_dict

H, W = 112, 160
SMALL_POSE_PARAMS = 5_107_773  # full variant, width multiplier 0.5


def small_config(variant="full", **overrides):
    return PoseNetConfig.for_variant(variant, width_multiplier=0.5, **overrides)


def test_defaults_are_tartanvo_widths():
    config = PoseNetConfig()
    assert config.firstconv_channels == 32
    assert config.stage_channels == (64, 128, 128, 256, 256)
    assert config.stage_blocks == (3, 4, 6, 7, 3)
    assert config.decoder_channels == (288, 288, 128, 64, 32)
    assert config.is_tartanvo_layout
    assert PoseNetConfig.for_variant("full", width_multiplier=1.0) == PoseNetConfig()
    assert scaled_widths(1.0) == {"firstconv_channels": 32, "stage_channels": (64, 128, 128, 256, 256),
                                  "decoder_channels": (288, 288, 128, 64, 32)}


def test_scaled_widths_and_overrides():
    assert scaled_widths(0.5) == {"firstconv_channels": 16, "stage_channels": (32, 64, 64, 128, 128),
                                  "decoder_channels": (144, 144, 64, 32, 16)}
    assert scaled_widths(0.25)["firstconv_channels"] == 8 and scaled_widths(0.1)["stage_channels"][0] == 8
    config = small_config(decoder_channels=(64, 64, 32, 16, 8))
    assert config.stage_channels == (32, 64, 64, 128, 128) and config.decoder_channels == (64, 64, 32, 16, 8)
    assert not config.is_tartanvo_layout and config.variant == "full"
    with pytest.raises(UserError, match="width_multiplier must be a positive number"):
        PoseNetConfig.for_variant("full", width_multiplier=0)
    with pytest.raises(UserError, match="stage_channels needs 5 positive integers"):
        PoseNetConfig(stage_channels=(32, 64))
    with pytest.raises(UserError, match="stage_blocks needs 5 positive integers"):
        PoseNetConfig(stage_blocks=(3, 4, 0, 7, 3))
    with pytest.raises(UserError, match="firstconv_channels must be a positive integer"):
        PoseNetConfig(firstconv_channels=0)
    with pytest.raises(UserError, match=r"stage_channels\[0\]: expected an integer, got 32.5"):
        PoseNetConfig(stage_channels=(32.5, 64, 64, 128, 128))
    assert PoseNetConfig(stage_channels=[32, 64, 64, 128, 128]).stage_channels == (32, 64, 64, 128, 128)


def test_widths_flow_through_the_network():
    config = PoseNetConfig.for_variant("full", firstconv_channels=8, stage_channels=(16, 24, 24, 40, 48),
                                       stage_blocks=(1, 2, 1, 2, 1), decoder_channels=(40, 32, 24, 16, 8))
    net = PoseNet(config)
    assert net.firstconv[0][0].out_channels == 8 and net.firstconv[2][0].out_channels == 8
    assert [len(getattr(net, f"layer{i}")) for i in range(1, 6)] == [1, 2, 1, 2, 1]
    assert [getattr(net, f"layer{i}")[-1].conv2.out_channels for i in range(1, 6)] == [16, 24, 24, 40, 48]
    assert net.voflow_trans[0][0].in_features == net.voflow_rot[0][0].in_features == 48 * 2 * 3
    assert net.context_attention.context_conv.out_channels == 16  # layer1's width
    assert net.context_attention.channel_attention.attention[0].out_channels == 2
    assert [level.conv2[0].out_channels for level in net.decoder.levels] == [40, 32, 24, 16, 8]
    assert net.decoder.levels[0].conv1[0].in_channels == 48 + 40  # layer5 upsampled + layer4 skip
    assert net.decoder.levels[-1].conv1[0].in_channels == 16 + 8  # + firstconv skip
    stages = net.stage_outputs(torch.zeros(1, 4, H, W))
    assert {k: tuple(v.shape[1:]) for k, v in stages.items()} == {
        "firstconv": (8, 56, 80), "layer1": (16, 28, 40), "layer2": (24, 14, 20), "layer3": (24, 7, 10),
        "layer4": (40, 4, 5), "layer5": (48, 2, 3)}
    out = net(torch.randn(2, 2, H, W), torch.randn(2, 2, H, W), torch.randn(2, 128, 56, 80),
              1 + torch.rand(2, 1, H, W))
    assert out.pose.shape == (2, 6) and out.pixel_pose.shape == (2, 6, H, W)
    with pytest.raises(UserError, match="global pose heads take 48x2x3"):
        net(torch.zeros(1, 2, 112, 224), torch.zeros(1, 2, 112, 224))


def test_small_full_pose_network_size_and_backward():
    torch.manual_seed(0)
    net = PoseNet(small_config())
    assert sum(p.numel() for p in net.parameters()) == SMALL_POSE_PARAMS
    flow = torch.randn(1, 2, H, W)
    context = torch.randn(1, 128, 28, 40)  # SEA-RAFT's C for a 224x320 flow input (d = 2)
    out = net(flow, torch.randn(1, 2, H, W), context, 1 + torch.rand(1, 1, H, W))
    out.pose.square().sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None, name
    assert net.context_attention.context_conv.weight.grad.abs().sum() > 0


def test_dict_round_trip():
    for config in (PoseNetConfig(), small_config("uncertainty", weighting="paper", patch_size=16)):
        plain = config.to_dict()
        assert isinstance(plain["stage_channels"], list)
        again = PoseNetConfig.from_dict(json.loads(json.dumps(plain)))
        assert again == config
    assert PoseNetConfig.from_dict({}) == PoseNetConfig()
    assert PoseNetConfig.from_dict({"stage_channels": [32, 64, 64, 128, 128]}).stage_channels == (32, 64, 64, 128, 128)
    with pytest.raises(UserError, match="unknown key 'stage_width'"):
        PoseNetConfig.from_dict({"stage_width": [1, 2, 3, 4, 5]})
    with pytest.raises(UserError, match="expected a mapping"):
        PoseNetConfig.from_dict([("use_context", True)])


def test_tartanvo_weights_refuse_other_widths(shared_dir):
    ref = torch.load(shared_dir / "reference" / "tartanvo_posenet_ref.pt", weights_only=True)
    net = PoseNet(small_config())
    with pytest.raises(WeightsError, match=r"shape mismatches: .*TartanVO's weights fit only TartanVO's widths"):
        net.load_global_from(posenet_state_dict({f"module.flowPoseNet.{n}": t for n, t in ref["state_dict"].items()}))
    fewer_blocks = PoseNet(PoseNetConfig.for_variant("baseline", stage_blocks=(3, 4, 6, 6, 3)))
    with pytest.raises(WeightsError, match="unexpected keys: layer4.6"):
        fewer_blocks.load_global_from(ref["state_dict"])
    small_tartanvo = TartanVOPoseNet(**small_config().encoder_layout())
    assert not small_tartanvo.is_tartanvo_layout and TartanVOPoseNet().is_tartanvo_layout
    with pytest.raises(WeightsError, match="shape mismatches"):
        from cuvo.models.state_dict import load_strict
        load_strict(small_tartanvo, ref["state_dict"])


def test_stage2_init_between_small_networks():
    torch.manual_seed(0)
    stage1 = PoseNet(small_config("baseline"))
    stage2 = PoseNet(small_config("full"))
    stage2.load_global_from(posenet_state_dict({"state_dict": stage1.state_dict()}, extra="ignore"))
    for name, value in stage1.state_dict().items():
        assert torch.equal(stage2.state_dict()[name], value), name


def test_fitting_stride():
    assert fitting_stride((56, 80), (28, 40)) == 2
    assert fitting_stride((28, 40), (28, 40)) == 1
    assert fitting_stride((112, 160), (28, 40)) == 4
    assert fitting_stride((50, 80), (25, 40)) == 2
    assert fitting_stride((36, 68), (18, 34)) == 2
    assert fitting_stride((42, 60), (28, 40)) is None  # d = 3: ratio 1.5
    assert fitting_stride((14, 20), (28, 40)) is None  # coarser than the stage
    assert fitting_stride((28, 80), (28, 40)) is None


def test_adaptive_context_attention_derives_the_stride():
    torch.manual_seed(0)
    block = ContextAttention(16, 32, stride=2, adaptive=True)
    conv = block.context_conv
    feature = torch.rand(1, 16, 28, 40)
    for context_size, stride in (((56, 80), 2), ((28, 40), 1), ((112, 160), 4)):
        context = torch.randn(1, 32, *context_size)
        expected = torch.nn.functional.conv2d(context, conv.weight, conv.bias, stride=stride, padding=1).relu()
        assert torch.allclose(block.context_term(context, (28, 40)), expected, atol=1e-6)
        assert block(feature, context).shape == feature.shape
    # no integer stride: stride-1 conv, resized bilinearly to the stage
    for context_size in ((42, 60), (14, 20)):
        context = torch.randn(1, 32, *context_size)
        full = torch.nn.functional.conv2d(context, conv.weight, conv.bias, padding=1)
        expected = torch.nn.functional.interpolate(full, size=(28, 40), mode="bilinear", align_corners=False).relu()
        assert torch.allclose(block.context_term(context, (28, 40)), expected, atol=1e-6)
    # fixed (non-adaptive) blocks keep the strict check
    with pytest.raises(UserError, match="do not fit the encoder stage"):
        ContextAttention(16, 32, stride=2)(feature, torch.zeros(1, 32, 28, 40))


@pytest.mark.parametrize("d,stage", [(2, "layer1"), (1, "layer1"), (3, "layer1"), (2, "firstconv"), (8, "layer2")])
def test_posenet_takes_context_of_other_flow_sizes(d, stage):
    torch.manual_seed(0)
    net = PoseNet(small_config("context", context_stage=stage)).eval()
    context = torch.randn(1, 128, -(-d * H // 8), -(-d * W // 8))
    flow, k = torch.randn(1, 2, H, W), torch.randn(1, 2, H, W)
    with torch.no_grad():
        with_c = net(flow, k, context=context).pose
        assert (with_c - net(flow, k).pose).abs().max() > 0
    with pytest.raises(UserError, match=r"context must be \(1, 128, 56, 80\) .*got \(1, 128, 28, 80\)"):
        net(flow, k, context=torch.zeros(1, 128, 28, 80))


def test_pose_downscale():
    assert pose_downscale((448, 640)) == 4 and pose_downscale((224, 320)) == 2 and pose_downscale((112, 160)) == 1
    for bad in ((300, 400), (224, 640), (56, 80), (0, 0)):
        with pytest.raises(UserError, match="must be the 112x160 pose input times one integer"):
            pose_downscale(bad)
    with pytest.raises(UserError, match="two integers"):
        pose_downscale((224.5, 320))


def test_model_summary_options():
    small = model_summary("full", image_size=(224, 320), width_multiplier=0.5, include_flow=False)
    assert small["pose_params"] == SMALL_POSE_PARAMS and small["pose_input"] == (112, 160)
    assert small["downscale"] == 2 and small["widths"]["stage_channels"] == (32, 64, 64, 128, 128)
    assert sum(small["pose_parts"].values()) == SMALL_POSE_PARAMS
    assert small["pose_macs"] == 465_899_328
    paper = model_summary("full", include_flow=False)
    assert paper["downscale"] == 4 and paper["pose_params"] == 19_923_545
    # other sizes keep TartanVO's 1/4
    assert model_summary("baseline", image_size=(288, 544), include_flow=False)["pose_input"] == (72, 136)
    with pytest.raises(UserError, match="not both"):
        model_summary("full", pose_config=small_config(), width_multiplier=0.5)
    from cuvo.models import CUVOConfig

    s = config_summary(CUVOConfig(image_size=(224, 320), pose=small_config()), include_flow=False)
    assert s["pose_params"] == SMALL_POSE_PARAMS and s["downscale"] == 2
