"""Context attention (paper Eq. 2–3): CA and PA against their formulas, shapes and checks."""

from __future__ import annotations

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.pose.attention import ChannelAttention, ContextAttention, PixelAttention


def _conv1x1(conv, x):
    return torch.einsum("oc,bchw->bohw", conv.weight[:, :, 0, 0], x) + conv.bias.view(1, -1, 1, 1)


def test_channel_and_pixel_attention_formulas():
    torch.manual_seed(0)
    x = torch.randn(2, 16, 5, 7)
    ca, pa = ChannelAttention(16), PixelAttention(16)
    assert ca.attention[0].out_channels == 2 and pa.attention[2].out_channels == 1
    pooled = x.mean(dim=(2, 3), keepdim=True)
    gate_c = torch.sigmoid(_conv1x1(ca.attention[2], torch.relu(_conv1x1(ca.attention[0], pooled))))
    assert torch.allclose(ca(x), x * gate_c, atol=1e-6)
    gate_p = torch.sigmoid(_conv1x1(pa.attention[2], torch.relu(_conv1x1(pa.attention[0], x))))
    assert gate_p.shape == (2, 1, 5, 7)
    assert torch.allclose(pa(x), x * gate_p, atol=1e-6)


def test_context_attention_equations():
    torch.manual_seed(1)
    block = ContextAttention(feature_channels=64, context_channels=128, stride=2)
    feature, context = torch.rand(1, 64, 28, 40), torch.randn(1, 128, 56, 80)
    out = block(feature, context)
    f_ca = block.channel_attention(feature + torch.relu(block.context_conv(context)))
    assert out.shape == feature.shape
    assert torch.allclose(out, feature + block.pixel_attention(f_ca), atol=1e-6)
    # the context matters
    assert (block(feature, torch.zeros_like(context)) - out).abs().max() > 1e-3


def test_context_attention_size_check():
    block = ContextAttention(64, 128, stride=2)
    with pytest.raises(UserError, match="do not fit the encoder stage"):
        block(torch.zeros(1, 64, 28, 40), torch.zeros(1, 128, 28, 40))
