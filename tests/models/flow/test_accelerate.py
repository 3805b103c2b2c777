"""The inference engine (`cuvo.models.flow.accelerate`) computes what the plain modules compute: each piece
against its plain module (fp32 up to float rounding; bf16-emulated within bf16's rounding), the switch, the
fallback to the plain model under autograd / training, and the plain modules' independence of the engine.
(The official reference vectors are checked through the engine in test_searaft_reference.py.)"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

import cuvo.models.flow as flow_package
from cuvo.models.flow import SEARAFT
from cuvo.models.flow.accelerate import AcceleratedSEARAFT, Precision, accelerate, resolve_precision
from cuvo.models.flow.accelerate import kernels
from cuvo.models.flow.accelerate.encoder import encode, residual_block
from cuvo.models.flow.accelerate.gemm_conv import conv3x3_by_gemm
from cuvo.models.flow.accelerate.kernels import conv, linear_gelu
from cuvo.models.flow.accelerate.refinement import (block_split, constant_channels, constant_context, flow_head,
                                                    motion_features, update, upsample_logits)
from cuvo.models.flow.convnext import ConvNextBlock
from cuvo.models.flow.extractor import ResidualBlock, ResNetEncoder
from cuvo.models.flow.update import FlowHead, MotionEncoder, UpdateBlock
from cuvo.models.flow.upsample import UpsampleWeightHead

CL = torch.channels_last
FP32 = Precision("fp32")
BF16 = Precision("bf16", emulate=True)

pytestmark = pytest.mark.usefixtures("one_thread")


def _randn(*shape, seed=0):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed))


def _close(ours, expected, rtol):
    scale = float(expected.abs().max())
    error = float((ours.float() - expected).abs().max())
    assert error <= rtol * max(scale, 1e-6), f"max error {error:.3g} vs scale {scale:.3g}"


def _randomised(module: torch.nn.Module, seed: int = 0) -> torch.nn.Module:
    """Random BatchNorm statistics and layer scales (the official init makes them trivial), eval mode."""
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for sub in module.modules():
            if isinstance(sub, torch.nn.BatchNorm2d):
                sub.running_mean.normal_(0, 0.1, generator=generator)
                sub.running_var.uniform_(0.5, 2.0, generator=generator)
                sub.weight.uniform_(0.5, 1.5, generator=generator)
                sub.bias.normal_(0, 0.1, generator=generator)
            if isinstance(sub, ConvNextBlock):
                sub.gamma.uniform_(0.5, 1.5, generator=generator)
    return module.eval()


# -- the plain modules know nothing of the engine --------------------------------------------------------

PLAIN_MODULES = ("searaft", "extractor", "update", "convnext", "upsample", "corr", "pairs")
FAST_PATH_WORDS = ("accelerate", "mkldnn", "onednn", "winograd", "derived", "fused", "channels_last",
                   "is_grad_enabled", "inference_mode", "gemm")


@pytest.mark.parametrize("name", PLAIN_MODULES)
def test_plain_modules_have_no_fast_path_code(name):
    path = Path(flow_package.__file__).parent / f"{name}.py"
    tree = ast.parse(path.read_text())
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not any(module and "accelerate" in module for module in imported)
    for node in ast.walk(tree):  # the code without docstrings (which may name the engine) and comments
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            node.body = body[1:] or [ast.Pass()]
    code = ast.unparse(tree).lower()
    assert not [word for word in FAST_PATH_WORDS if word in code]


# -- each piece against its plain module ------------------------------------------------------------------

def test_linear_gelu_equals_the_two_modules():
    linear = torch.nn.Linear(64, 96)
    x = _randn(2, 5, 7, 64, seed=1)
    with torch.no_grad():
        _close(linear_gelu(x, linear.weight, linear.bias, FP32), F.gelu(linear(x)), 1e-5)


@pytest.mark.parametrize("with_downsample", [False, True])
def test_residual_block_equals_the_plain_block(with_downsample):
    block = _randomised(ResidualBlock(32, 64 if with_downsample else 32, stride=2 if with_downsample else 1))
    x = F.relu(_randn(2, 32, 16, 20, seed=2))  # every block's input is a ReLU output
    with torch.no_grad():
        expected = block(x)
        _close(residual_block(block, x.contiguous(memory_format=CL), FP32), expected, 1e-5)
        _close(residual_block(block, BF16.cast(x).contiguous(memory_format=CL), BF16), expected, 3e-2)


def test_encoder_equals_the_plain_encoder_and_follows_statistics_updates():
    encoder = _randomised(ResNetEncoder(3, 64, blocks_per_stage=(1, 1, 1), initial_dim=16, block_dims=(16, 32, 64)))
    image = _randn(1, 3, 64, 80, seed=3)
    with torch.no_grad():
        expected = encoder(image)
        fast, again = encode(encoder, image, FP32), encode(encoder, image, FP32)
        encoder.layer2[0].bn1.running_var.mul_(4.0)  # a statistics update must rebuild the fold
        updated, updated_expected = encode(encoder, image, FP32), encoder(image)
    _close(fast, expected, 1e-5)
    assert torch.equal(fast, again) and fast.is_contiguous(memory_format=CL)
    _close(updated, updated_expected, 1e-5)
    assert not torch.allclose(updated, fast, atol=1e-4)


def test_convolution_with_residual_equals_conv_plus_residual():
    module, norm = torch.nn.Conv2d(16, 32, 1, stride=2), _randomised(torch.nn.BatchNorm2d(32))
    x = _randn(1, 16, 12, 14, seed=4).contiguous(memory_format=CL)
    residual = _randn(1, 32, 6, 7, seed=5).contiguous(memory_format=CL)
    with torch.no_grad():
        _close(conv(module, x, FP32, "relu", fold=norm, residual=residual), F.relu(norm(module(x)) + residual), 1e-5)
        _close(conv(module, x.contiguous(), FP32, "relu", fold=norm, residual=residual),  # NCHW: F.conv2d
               F.relu(norm(module(x)) + residual), 1e-5)


def test_convnext_split_equals_the_block_on_the_concatenation():
    block = _randomised(ConvNextBlock(3 * 32, 32))
    hidden, context, motion = (_randn(2, 32, 9, 11, seed=s) for s in (6, 7, 8))
    with torch.no_grad():
        expected = block(torch.cat([hidden, context, motion], dim=1))
        for precision, rtol in ((FP32, 1e-5), (BF16, 3e-2)):
            constant = constant_channels(block, precision.cast(context), 32, precision)
            ours = block_split(block, precision.cast(hidden), constant, precision.cast(motion), precision)
            _close(ours, expected, rtol)
        with pytest.raises(ValueError, match="do not match"):
            block_split(block, hidden, constant, motion[:, :16], FP32)


def test_motion_encoder_update_block_and_heads_equal_the_plain_modules():
    torch.manual_seed(0)
    update_block = _randomised(UpdateBlock(corr_channels=36, dim=32))
    head, upsampler = FlowHead(32).eval(), UpsampleWeightHead(32).eval()
    hidden, context = _randn(1, 32, 10, 12, seed=9), _randn(1, 32, 10, 12, seed=10)
    corr, flow = _randn(1, 36, 10, 12, seed=11), 3 * _randn(1, 2, 10, 12, seed=12)
    with torch.no_grad():
        _close(motion_features(update_block.encoder, flow, corr, FP32), update_block.encoder(flow, corr), 1e-5)
        expected = update_block(hidden, context, corr, flow)
        for precision, rtol in ((FP32, 1e-5), (BF16, 3e-2)):
            constant = constant_context(update_block, precision.cast(context), precision)
            _close(update(update_block, precision.cast(hidden), constant, corr, flow, precision), expected, rtol)
        for precision, rtol in ((FP32, 1e-5), (BF16, 3e-2)):
            _close(flow_head(head, hidden, precision), head(hidden), rtol)
            _close(upsample_logits(upsampler, hidden, precision), upsampler(hidden), rtol)


@pytest.mark.parametrize("layout", ["nchw", "channels_last"])
def test_conv3x3_by_gemm_equals_conv2d(layout):
    x, weight, bias = _randn(2, 24, 9, 13, seed=13), _randn(6, 24, 3, 3, seed=14), _randn(6, seed=15)
    if layout == "channels_last":
        x = x.contiguous(memory_format=CL)
    _close(conv3x3_by_gemm(x, weight, bias), F.conv2d(x, weight, bias, padding=1), 1e-5)


# -- the engine as a whole -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def model_and_images():
    torch.manual_seed(0)
    return SEARAFT("S").eval(), torch.rand(1, 3, 64, 96) * 255, torch.rand(1, 3, 64, 96) * 255


def test_switch_returns_the_plain_model(monkeypatch, model_and_images):
    model, _, _ = model_and_images
    assert isinstance(accelerate(model), AcceleratedSEARAFT)
    assert accelerate(model, enabled=False) is model
    monkeypatch.setenv("CUVO_ACCELERATE", "0")
    assert accelerate(model) is model
    assert isinstance(accelerate(model, "bf16"), AcceleratedSEARAFT)  # bf16 is still a precision, not a fast path
    assert accelerate(model, enabled=True).fused


def test_autograd_and_training_run_the_plain_model(monkeypatch, model_and_images):
    model, image1, image2 = model_and_images
    engine = accelerate(model)
    calls = []
    monkeypatch.setattr("cuvo.models.flow.accelerate.engine.encode", lambda *a: calls.append(1))
    out = engine(image1, image2, iters=1, intermediate=False)  # autograd on: the plain model
    assert out.flow.requires_grad and not calls
    with torch.no_grad():
        model.train()
        try:
            engine(image1, image2, iters=1, intermediate=False)
        finally:
            model.eval()
    assert not calls


def test_model_built_under_inference_mode_runs_the_engine(model_and_images):
    """Parameters created under inference_mode keep no version counter: the prepared weights are then built
    on every call instead of cached (the result is the same)."""
    reference, image1, image2 = model_and_images
    with torch.inference_mode():
        model = SEARAFT("S").eval()
        model.load_state_dict(reference.state_dict())
        assert next(model.parameters()).is_inference()
        out = accelerate(model)(image1, image2, iters=2, intermediate=False)
        expected = accelerate(reference)(image1, image2, iters=2, intermediate=False)
    assert torch.equal(out.flow, expected.flow)


def test_prepared_weights_are_not_in_the_state_dict(model_and_images):
    model, image1, image2 = model_and_images
    keys = list(model.state_dict())
    with torch.no_grad():
        accelerate(model)(image1, image2, iters=1, intermediate=False)
    assert list(model.state_dict()) == keys


def test_resolve_precision_picks_bf16_only_with_native_units():
    assert resolve_precision("auto", "cpu", flags=frozenset({"avx2", "fma"})) == "fp32"
    assert resolve_precision("auto", "cpu", flags=frozenset({"avx512f", "amx_bf16", "amx_tile"})) == "bf16"
    assert resolve_precision("auto", "cpu", flags=frozenset({"avx512_bf16"})) == "bf16"
    assert resolve_precision("bf16", "cpu", flags=frozenset()) == "bf16"
    from cuvo.errors import UserError
    with pytest.raises(UserError, match="precision must be one of fp32, bf16, auto, got 'fp16'"):
        resolve_precision("fp16", "cpu")


def test_native_bf16_kernels_change_the_flow_as_much_as_the_emulation(model_and_images):
    """The bfloat16-tensor path (what AMX / CUDA run) against the float32 emulation of its roundings, on a
    small pair (bf16 kernels are slow on a CPU without bf16 units): both are float32 at the outputs and
    move the flow from fp32 by about the same amount (the accuracy tests run the emulation; the two round
    in different places, so they agree in size, not value)."""
    model, image1, image2 = model_and_images
    with torch.no_grad():
        native = accelerate(model, "bf16")(image1, image2, iters=2, intermediate=False)
        emulated = accelerate(model, "bf16", emulate=True)(image1, image2, iters=2, intermediate=False)
        fp32 = accelerate(model)(image1, image2, iters=2, intermediate=False)
    assert native.flow.dtype == torch.float32 and native.hidden.dtype == torch.float32
    native_change = float((native.flow - fp32.flow).abs().mean())
    emulated_change = float((emulated.flow - fp32.flow).abs().mean())
    assert emulated_change > 0 and native_change > 0  # both round
    assert 0.5 <= native_change / emulated_change <= 2.0, (native_change, emulated_change)
