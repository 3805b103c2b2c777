"""The inference fast paths of SEA-RAFT give the numbers of the plain formulas: fused linear + GELU, the
in-place residual, channels-last correlation and upsampling, the regrouped lookup grid (the official
reference vectors are checked through them in test_searaft_reference.py; these pin each one alone)."""

import sys

import pytest
import torch
import torch.nn.functional as F

from cuvo.allocator import keep_freed_memory
from cuvo.models.flow.convnext import FUSED_LINEAR_GELU, ConvNextBlock, fused_inference, linear_gelu
from cuvo.models.flow.corr import CorrelationPyramid, all_pairs_correlation, bilinear_sample
from cuvo.models.flow.extractor import ResidualBlock
from cuvo.models.flow.upsample import convex_upsample

CL = torch.channels_last


def _randn(*shape, seed=0):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed))


def test_linear_gelu_equals_the_two_modules():
    linear = torch.nn.Linear(24, 40)
    x = _randn(2, 5, 7, 24)
    with torch.no_grad():
        fused = linear_gelu(x, linear)
        plain = F.gelu(linear(x))
    assert fused.shape == (2, 5, 7, 40)
    assert torch.allclose(fused, plain, rtol=1e-5, atol=1e-6)


def test_convnext_block_inference_equals_autograd_path():
    """The inference path folds the layer scale into pwconv2 and pwconv2's bias into `final`."""
    torch.manual_seed(0)
    block = ConvNextBlock(24, 8, layer_scale_init=0.5)
    with torch.no_grad():  # a layer scale and biases that are not all alike
        block.gamma.copy_(torch.linspace(-1.5, 2.0, 24))
        block.pwconv2.bias.copy_(torch.linspace(-0.3, 0.4, 24))
    x = _randn(1, 24, 9, 11)
    with torch.no_grad():
        assert FUSED_LINEAR_GELU and fused_inference(x, block.final.weight)  # this torch build takes the fast path
        fast = block(x)
    slow = block(x.requires_grad_())  # grad enabled: unfused modules
    assert fast.shape == (1, 8, 9, 11) and fast.is_contiguous(memory_format=CL)
    assert torch.allclose(fast, slow.detach(), rtol=1e-5, atol=1e-6)
    slow.sum().backward()
    assert x.grad is not None and block.pwconv1.weight.grad is not None


@pytest.mark.parametrize("input_nonnegative", [False, True])
def test_residual_block_in_place_inference_equals_autograd_path(input_nonnegative):
    """Inference adds in place, fuses a projected shortcut's sum and ReLU into its 1x1 convolution, and skips
    the final ReLU of an identity block whose input is a ReLU output (then exactly the identity)."""
    torch.manual_seed(0)
    for stride, channels in ((1, 6), (2, 10)):
        block = ResidualBlock(6, channels, stride=stride, input_nonnegative=input_nonnegative).eval()
        for bn in (block.bn1, block.bn2, getattr(block, "bn3", block.bn1)):  # statistics with negative outputs
            bn.running_mean.uniform_(-0.5, 0.5)
        x = _randn(1, 6, 12, 16).contiguous(memory_format=CL)
        if input_nonnegative:
            x = x.relu()
        with torch.no_grad():
            fast = block(x)
        slow = block(x.clone().requires_grad_())
        assert fast.min() >= 0 and slow.min() == 0
        assert torch.allclose(fast, slow.detach(), rtol=1e-6, atol=1e-6)


def test_convolution_with_residual_equals_conv_plus_residual():
    from cuvo.models.flow.conv import convolution

    conv = torch.nn.Conv2d(5, 7, 1, stride=2)
    x = _randn(1, 5, 8, 10, seed=20).contiguous(memory_format=CL)
    residual = _randn(1, 7, 4, 5, seed=21).contiguous(memory_format=CL)
    weight = conv.weight.detach().contiguous(memory_format=CL)
    with torch.no_grad():
        plain = F.conv2d(x, conv.weight, conv.bias, stride=2) + residual
        for activation, expected in (("none", plain), ("relu", F.relu(plain))):
            fused = convolution(x, weight, conv.bias, conv, activation, residual=residual)
            assert torch.allclose(fused, expected, rtol=1e-5, atol=1e-6)
            assert torch.equal(residual, _randn(1, 7, 4, 5, seed=21))  # the residual is not written to
    with_autograd = convolution(x, conv.weight, conv.bias, conv, "relu", residual=residual)
    assert torch.allclose(with_autograd.detach(), F.relu(plain), rtol=1e-5, atol=1e-6)


def test_correlation_reads_either_layout():
    f1, f2 = _randn(2, 16, 6, 7, seed=1), _randn(2, 16, 6, 7, seed=2)
    plain = all_pairs_correlation(f1, f2)
    reference = torch.einsum("bchw,bcyx->bhwyx", f1, f2).reshape(2 * 42, 1, 6, 7) / 4
    assert torch.allclose(plain, reference, rtol=1e-5, atol=1e-5)
    channels_last = all_pairs_correlation(f1.contiguous(memory_format=CL), f2.contiguous(memory_format=CL))
    assert torch.allclose(channels_last, plain, rtol=1e-6, atol=1e-6)


def test_lookup_grid_equals_the_per_level_normalisation():
    pyramid = CorrelationPyramid(_randn(1, 8, 16, 20, seed=3), _randn(1, 8, 16, 20, seed=4), levels=4, radius=2)
    coords = torch.rand(1, 2, 16, 20, generator=torch.Generator().manual_seed(5)) * torch.tensor([19.0, 15.0]).view(1, 2, 1, 1)
    out = pyramid.lookup(coords)
    window = 5
    centres = coords.permute(0, 2, 3, 1).reshape(-1, 1, 1, 2)
    offsets = pyramid.window_offsets(coords.device, coords.dtype).view(1, window, window, 2)
    expected = torch.cat([bilinear_sample(corr, centres / 2**level + offsets).view(1, 16, 20, window * window)
                          for level, corr in enumerate(pyramid.pyramid)], dim=-1).permute(0, 3, 1, 2)
    assert out.shape == (1, 4 * 25, 16, 20)
    assert torch.allclose(out, expected, rtol=1e-5, atol=1e-5)
    # float32 on the CPU builds the grid with a GEMM, float64 with the broadcast addcmul: the same samples
    pyramid64 = CorrelationPyramid(_randn(1, 8, 16, 20, seed=3).double(), _randn(1, 8, 16, 20, seed=4).double(),
                                   levels=4, radius=2)
    assert torch.allclose(pyramid64.lookup(coords.double()), out.double(), rtol=1e-5, atol=1e-5)
    # the 2-px-wide top level (16x20 / 8) is still sampled exactly: the windows are not all zero
    assert out[:, 75:].abs().max() > 0


@pytest.mark.parametrize("coords_layout", ["nchw", "channels_last"])
def test_lookup_hands_grid_sample_pixel_major_grids(monkeypatch, coords_layout):
    """With B = 1 and NCHW coords the flattened centres would be a pixel-innermost view; grids built from
    them inherit that layout and grid_sample reads them about 3x slower (docs/searaft.md, Speed)."""
    import cuvo.models.flow.corr as corr_module

    grids = []
    plain_grid_sample = F.grid_sample

    def recording_grid_sample(maps, grid, **kwargs):
        grids.append(grid)
        return plain_grid_sample(maps, grid, **kwargs)

    monkeypatch.setattr(corr_module.F, "grid_sample", recording_grid_sample)
    pyramid = CorrelationPyramid(_randn(1, 8, 16, 20, seed=3), _randn(1, 8, 16, 20, seed=4), levels=3, radius=2)
    coords = torch.rand(1, 2, 16, 20, generator=torch.Generator().manual_seed(5)) * 10
    if coords_layout == "channels_last":
        coords = coords.contiguous(memory_format=CL)
    pyramid.lookup(coords)
    assert len(grids) == 3
    assert all(grid.shape == (320, 5, 5, 2) and grid.is_contiguous() for grid in grids)


def test_convex_upsample_reads_either_layout_and_is_a_convex_combination():
    flow, info, mask = _randn(2, 2, 5, 6, seed=6), _randn(2, 4, 5, 6, seed=7), _randn(2, 576, 5, 6, seed=8)
    flow_up, info_up = convex_upsample(flow, info, mask)
    flow_cl, info_cl = convex_upsample(flow, info, mask.contiguous(memory_format=CL))
    assert torch.equal(flow_up, flow_cl) and torch.equal(info_up, info_cl)
    # a constant field upsamples to itself (weights sum to 1), the flow times 8
    const_up, _ = convex_upsample(torch.full((1, 2, 5, 6), 0.5), torch.zeros(1, 4, 5, 6), mask[:1])
    inner = const_up[..., 8:-8, 8:-8]
    assert torch.allclose(inner, torch.full_like(inner, 4.0), atol=1e-5)
    # sub-pixel (sy, sx) of cell (y, x) combines the 3x3 neighbours with softmax(mask[k*64 + sy*8 + sx])
    y, x, sy, sx = 2, 3, 5, 1
    weights = torch.softmax(mask[0, [k * 64 + sy * 8 + sx for k in range(9)], y, x], dim=0)
    neighbours = torch.stack([8 * flow[0, :, y + dy, x + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    assert torch.allclose(flow_up[0, :, 8 * y + sy, 8 * x + sx], weights @ neighbours, atol=1e-5)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_keep_freed_memory_applies_once():
    assert keep_freed_memory() is True
    assert keep_freed_memory() is True  # idempotent
    x = torch.empty(64 << 20, dtype=torch.uint8)  # a 64 MB block, now from the heap; still usable
    x.fill_(3)
    assert int(x[-1]) == 3


def test_update_block_inference_equals_autograd_path():
    from cuvo.models.flow.update import UpdateBlock

    torch.manual_seed(0)
    block = UpdateBlock(corr_channels=20, dim=16, num_blocks=2)
    for sub in block.refine:
        sub.gamma.data.fill_(0.5)  # a layer scale that lets the ConvNeXt branch count
    hidden, context = _randn(1, 16, 6, 7, seed=9), _randn(1, 16, 6, 7, seed=10)
    corr, flow = _randn(1, 20, 6, 7, seed=11), _randn(1, 2, 6, 7, seed=12)
    with torch.no_grad():
        fast = block(hidden, context, corr, flow)
        constant = block.constant_context(context)  # the context's share of both ConvNeXt blocks, once
        split = block(hidden, context, corr, flow, constant)
        again = block(fast, context, corr, flow, constant)  # reused by a later iteration
        motion = block.encoder(flow, corr)
    slow = block(hidden, context, corr, flow.requires_grad_())
    assert len(constant) == 2 and block.constant_context(context.requires_grad_()) is None
    assert torch.allclose(fast, slow.detach(), rtol=1e-5, atol=1e-6)
    assert torch.allclose(split, slow.detach(), rtol=1e-5, atol=1e-6)
    assert torch.allclose(again, block(slow.detach(), context.detach(), corr, flow.detach()).detach(), rtol=1e-5, atol=1e-5)
    # the motion features: the padded convolution's ReLU features, then the flow itself in the last two channels
    assert torch.equal(motion[:, -2:], flow.detach()) and motion[:, :-2].min() >= 0
    slow.sum().backward()
    assert flow.grad is not None


def test_convnext_forward_split_equals_forward_on_the_concatenation():
    torch.manual_seed(0)
    block = ConvNextBlock(24, 8, layer_scale_init=0.5).eval()
    with torch.no_grad():
        block.gamma.copy_(torch.linspace(-1.5, 2.0, 24))
    before, constant, after = _randn(1, 8, 9, 11, seed=22), _randn(1, 6, 9, 11, seed=23), _randn(1, 10, 9, 11, seed=24)
    with torch.no_grad():
        expected = block(torch.cat([before, constant, after], dim=1))
        precomputed = block.constant_channels(constant, start=8)
        split = block.forward_split(before, precomputed, after)
        assert split.shape == (1, 8, 9, 11) and split.is_contiguous(memory_format=CL)
        assert torch.allclose(split, expected, rtol=1e-5, atol=1e-6)
        with pytest.raises(ValueError, match="match"):
            block.forward_split(after, precomputed, before)  # the constant slice is not at channel 10
    with pytest.raises(ValueError, match="inference"):
        block.constant_channels(constant, start=8)  # autograd on: the plain path must run


@pytest.mark.parametrize("layout", ["nchw", "channels_last"])
@pytest.mark.parametrize("with_bias", [True, False])
def test_conv3x3_by_gemm_equals_conv2d(layout, with_bias):
    from cuvo.models.flow.gemm_conv import conv3x3_by_gemm

    x = _randn(2, 10, 5, 7, seed=13)
    if layout == "channels_last":
        x = x.contiguous(memory_format=CL)
    weight, bias = _randn(6, 10, 3, 3, seed=14), (_randn(6, seed=15) if with_bias else None)
    out = conv3x3_by_gemm(x, weight, bias)
    assert out.shape == (2, 6, 5, 7) and out.is_contiguous(memory_format=CL)
    assert torch.allclose(out, F.conv2d(x, weight, bias, padding=1), rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="not"):
        conv3x3_by_gemm(x, _randn(6, 10, 1, 1), bias)


def test_flow_head_inference_equals_autograd_path(monkeypatch):
    import cuvo.models.flow.update as update_module
    from cuvo.models.flow.update import FlowHead

    calls = []
    gemm_conv = update_module.conv3x3_by_gemm
    monkeypatch.setattr(update_module, "conv3x3_by_gemm", lambda *args: calls.append(1) or gemm_conv(*args))
    torch.manual_seed(0)
    head = FlowHead(16)
    hidden = _randn(1, 16, 6, 7, seed=16).contiguous(memory_format=CL)
    with torch.no_grad():
        fast = head(hidden)
    assert calls == [1]  # the GEMM path was taken
    slow = head(hidden.clone().requires_grad_())
    assert torch.allclose(fast, slow.detach(), rtol=1e-5, atol=1e-6)


def test_fused_conv2d_equals_conv_and_relu_and_follows_weight_updates():
    from cuvo.models.flow.conv import Conv2d

    torch.manual_seed(0)
    conv = Conv2d(5, 7, 3, padding=1)
    x = _randn(1, 5, 6, 9, seed=17).contiguous(memory_format=CL)
    with torch.no_grad():
        for activation, plain in (("none", lambda y: y), ("relu", F.relu)):
            fast = conv(x, activation)
            expected = plain(F.conv2d(x, conv.weight, conv.bias, padding=1))
            assert fast.is_contiguous(memory_format=CL)
            assert torch.allclose(fast, expected, rtol=1e-5, atol=1e-6)
        conv.weight.mul_(-2.0)  # an in-place update must not leave a stale channels-last copy behind
        assert torch.allclose(conv(x, "relu"), F.relu(F.conv2d(x, conv.weight, conv.bias, padding=1)),
                              rtol=1e-5, atol=1e-6)
        conv.load_state_dict({"weight": torch.ones_like(conv.weight), "bias": torch.zeros(7)})
        assert torch.allclose(conv(x), F.conv2d(x, torch.ones_like(conv.weight), None, padding=1), rtol=1e-5, atol=1e-5)
    slow = conv(x.clone().requires_grad_(), "relu")  # autograd: the module and F.relu
    assert torch.allclose(slow.detach(), F.relu(F.conv2d(x, conv.weight, conv.bias, padding=1)), atol=1e-6)
    with pytest.raises(ValueError, match="activation"):
        conv(x, "gelu")


def test_folded_convnext_weights_follow_parameter_updates():
    """The composed weight is cached between calls and rebuilt when any source parameter changes."""
    torch.manual_seed(0)
    block = ConvNextBlock(12, 4, layer_scale_init=0.5)
    x = _randn(1, 12, 5, 6, seed=18)
    with torch.no_grad():
        first = block(x)
        assert torch.equal(block(x), first)  # served from the cache
        block.gamma.mul_(-3.0)
        block.load_state_dict({**block.state_dict(), "final.bias": torch.full((4,), 0.25)})
        updated = block(x)
    expected = block(x.clone().requires_grad_()).detach()
    assert not torch.allclose(updated, first, atol=1e-3)
    assert torch.allclose(updated, expected, rtol=1e-5, atol=1e-6)
    assert not any("derived" in key for key in block.state_dict())


def test_encoder_fast_path_equals_the_plain_modules_and_keeps_gradients():
    """Eval-mode BatchNorm folded into cached weights with the ReLU fused (inference); with autograd the fold
    is recomputed, so fine-tuning with frozen statistics still trains the convolutions."""
    from cuvo.models.flow.extractor import ResNetEncoder

    torch.manual_seed(0)
    encoder = ResNetEncoder(input_dim=3, output_dim=12, initial_dim=8, block_dims=(8, 12, 16)).eval()
    for module in encoder.modules():  # running statistics that are not the identity
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.5, 0.5)
            module.running_var.uniform_(0.5, 2.0)
    image = _randn(1, 3, 32, 40, seed=19)

    def plain(x):  # the official composition, module by module
        x = F.relu(encoder.bn1(encoder.conv1(x)))
        for block in (*encoder.layer1, *encoder.layer2, *encoder.layer3):
            y = F.relu(block.bn1(block.conv1(x)))
            y = F.relu(block.bn2(block.conv2(y)))
            x = F.relu((x if block.downsample is None else block.downsample(x)) + y)
        return encoder.final_conv(x)

    with torch.no_grad():
        expected = plain(image)
        fast = encoder(image)
        again = encoder(image)  # the cached folded weights
        encoder.layer2[0].bn1.running_var.mul_(4.0)  # a statistics update must rebuild the fold
        updated, updated_expected = encoder(image), plain(image)
    assert torch.allclose(fast, expected, rtol=1e-5, atol=1e-5) and torch.equal(fast, again)
    assert torch.allclose(updated, updated_expected, rtol=1e-5, atol=1e-5)
    assert not torch.allclose(updated, fast, atol=1e-4)
    encoder(image).square().mean().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in (encoder.conv1.weight, encoder.layer3[1].conv2.weight))


def test_model_built_under_inference_mode_runs_the_fast_paths():
    """Parameters created under inference_mode keep no version counter: the derived weights are then built
    on every call instead of cached (the result is the same)."""
    from cuvo.models.flow import SEARAFT

    torch.manual_seed(0)
    reference = SEARAFT("S").eval()
    image1, image2 = torch.rand(1, 3, 64, 80) * 255, torch.rand(1, 3, 64, 80) * 255
    with torch.inference_mode():
        model = SEARAFT("S").eval()
        model.load_state_dict(reference.state_dict())
        assert next(model.parameters()).is_inference()
        out = model(image1, image2, iters=2, intermediate=False)
        expected = reference(image1, image2, iters=2, intermediate=False)
    assert torch.equal(out.flow, expected.flow)
