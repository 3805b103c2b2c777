"""The pose network's from-scratch init keeps the output dependent on the input (cuvo.models.pose.init)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from cuvo.models.pose.config import PoseNetConfig
from cuvo.models.pose.posenet import PoseNet

pytestmark = pytest.mark.usefixtures("one_thread")


def _output_spread(weight_init: str) -> float:
    torch.manual_seed(0)
    config = dataclasses.replace(PoseNetConfig.for_variant("baseline", width_multiplier=0.5), weight_init=weight_init)
    net = PoseNet(config).eval()
    generator = torch.Generator().manual_seed(1)
    flow = torch.randn(8, 2, 112, 160, generator=generator) * 0.2
    k = torch.randn(8, 2, 112, 160, generator=generator) * 0.4
    with torch.no_grad():
        pose = net(flow, k).pose
    return float(pose.std(0).mean() / pose.abs().mean())


def test_he_init_output_depends_on_the_input_and_pytorch_default_hardly_does():
    he, default = _output_spread("he"), _output_spread("pytorch")
    assert he > 0.05  # measured 0.53: inputs move the output by a sizeable fraction of its magnitude
    assert default < 0.01 * he  # measured 1.4e-4: the vanishing signal the "he" init exists for


def test_he_init_zeroes_the_residual_branches_and_biases():
    net = PoseNet(PoseNetConfig.for_variant("baseline", width_multiplier=0.25)).requires_grad_(False)
    block = net.layer3[1]
    assert float(block.conv2.weight.abs().max()) == 0.0 and float(block.conv1[0].bias.abs().max()) == 0.0
    std = float(block.conv1[0].weight.std())
    fan_in = block.conv1[0].weight[0].numel()
    assert std == pytest.approx((2.0 / fan_in) ** 0.5, rel=0.1)
