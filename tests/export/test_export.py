"""`cuvo export`: ONNX files under onnxruntime and TorchScript files agree with eager PyTorch on inputs other
than the ones they were traced with (float32 rounding), for the pose network (default suite) and the full
model (slow: exporting SEA-RAFT takes minutes on 2 cores)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from cuvo.errors import UserError
from cuvo.export.graphs import example_images, example_intrinsics, graph_specs
from cuvo.export.writers import export_graphs, run_onnx, run_torchscript

pytestmark = pytest.mark.usefixtures("one_thread")

SIZE = (224, 320)  # d = 2: context attention and the uncertainty selection at their non-paper strides


def small_cuvo(variant="full"):
    from cuvo.models.cuvo import CUVO, CUVOConfig
    from cuvo.models.flow import SEARAFT, SEARAFTConfig
    from cuvo.models.pose.config import PoseNetConfig

    with torch.random.fork_rng():
        torch.manual_seed(0)
        flow = SEARAFT(SEARAFTConfig(name="tiny", blocks_per_stage=(1, 1, 1), initial_dim=16, block_dims=(16, 24, 32),
                                     dim=32, radius=2, iters=2))
        pose = PoseNetConfig.for_variant(variant, width_multiplier=0.25, context_channels=32,
                                         decoder_channels=(32, 32, 16, 16, 8))
        return CUVO(CUVOConfig(variant=variant, pose=pose, flow_iters=1, image_size=SIZE), flow_net=flow).eval()


@pytest.fixture(scope="module")
def model():
    return small_cuvo()


def _other_inputs(spec, seed=5):
    """Inputs of the same shapes that differ from the traced ones (a graph must not have kept those)."""
    generator = torch.Generator().manual_seed(seed)
    if spec.name == "cuvo":
        image0, image1 = example_images(SIZE, seed=seed)
        k = example_intrinsics(SIZE) * torch.tensor([[1.3, 1.2, 1.0, 1.0]]) + torch.tensor([[0.0, 0.0, 4.0, -3.0]])
        return (image0, torch.roll(image1, 3, dims=-2), k)
    return tuple(t + 0.1 * torch.randn(t.shape, generator=generator) * (t.std() + 1e-3) for t in spec.inputs)


def _check(spec, fmt, path):
    inputs = _other_inputs(spec)
    with torch.no_grad():
        expected = spec.module(*inputs)
    expected = expected if isinstance(expected, tuple) else (expected,)
    got = run_onnx(path, inputs, spec.input_names) if fmt == "onnx" else run_torchscript(path, inputs)
    assert len(got) == len(expected)
    report = {}
    for name, g, e in zip(spec.output_names, got, expected):
        e = e.numpy()
        assert g.shape == e.shape, name
        report[name] = (float(np.abs(g - e).max()), float(np.abs(e).max()))
    for name, g, e in zip(spec.output_names, got, expected):
        # float32 graphs: differences are rounding of reordered sums, ~1e-6 of the values' scale
        np.testing.assert_allclose(g, e.numpy(), rtol=1e-4, atol=1e-5 * max(1.0, float(np.abs(e.numpy()).max())),
                                   err_msg=f"{name}; max |diff|, max |value| per output: {report}")
    return got


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_pose_network_graph_matches_eager(model, tmp_path, fmt):
    if fmt == "onnx":
        pytest.importorskip("onnxruntime", reason="the [export] extra")
        pytest.importorskip("onnxscript", reason="the [export] extra")
    [spec] = graph_specs(model, ("pose",))
    assert spec.input_names == ["flow_input", "intrinsics_layer", "context", "uncertainty"]
    record = export_graphs([spec], fmt, tmp_path)
    entry = record["graphs"]["pose_net"]
    assert entry["inputs"]["flow_input"] == [1, 2, 112, 160] and entry["inputs"]["context"] == [1, 32, 28, 40]
    assert entry["check_against_eager"]["pose"]["max_abs"] < 1e-5
    assert json.loads((tmp_path / "export.json").read_text())["graphs"]["pose_net"]["file"] == entry["file"]
    got = _check(spec, fmt, tmp_path / entry["file"])
    assert np.abs(got[0]).max() > 1e-3  # a real pose, not zeros


def test_existing_files_are_kept_and_bad_options_refused(model, tmp_path):
    [spec] = graph_specs(model, ("pose",))
    export_graphs([spec], "torchscript", tmp_path, check=False)
    with pytest.raises(UserError, match="pose_net.pt exists"):
        export_graphs([spec], "torchscript", tmp_path)
    with pytest.raises(UserError, match="export format must be one of onnx, torchscript"):
        export_graphs([spec], "tflite", tmp_path / "x")
    with pytest.raises(UserError, match="pose input must be"):
        graph_specs(model, ("pose",), size=(100, 100))


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_full_model_graph_matches_eager(tmp_path, fmt):
    """The +C variant: the +U selection takes a minimum over each patch, so rounding-level differences can
    pick another pixel (measured: pose off by 9e-5 under onnxruntime for the full variant, flow and U within
    1e-6); the pose-network test above covers +U on its own inputs."""
    if fmt == "onnx":
        pytest.importorskip("onnxruntime", reason="the [export] extra")
    specs = graph_specs(small_cuvo("context"), ("full",))
    record = export_graphs(specs, fmt, tmp_path)
    entry = record["graphs"]["cuvo"]
    assert entry["inputs"] == {"image0": [1, 3, 224, 320], "image1": [1, 3, 224, 320], "intrinsics": [1, 4]}
    pose, flow, uncertainty = _check(specs[0], fmt, tmp_path / entry["file"])
    assert flow.shape == (1, 2, 224, 320) and uncertainty.shape == (1, 1, 224, 320)


@pytest.mark.slow
def test_cuvo_export_cli_with_the_bundled_model(tmp_path, capsys):
    pytest.importorskip("onnxruntime", reason="the [export] extra")
    from cuvo.cli.main import main

    assert main(["export", "--format", "onnx", "--out", str(tmp_path)]) == 0
    record = json.loads((tmp_path / "export.json").read_text())
    assert record["network_size"] == [112, 160] and set(record["graphs"]) == {"pose_net", "cuvo"}
    for graph in record["graphs"].values():
        for diff in graph["check_against_eager"].values():
            assert diff["max_abs"] <= 1e-5 * max(1.0, diff["max_ref"])
    assert "cuvo: " in capsys.readouterr().out


def test_export_takes_no_run_time_options(capsys):
    """Graphs are written on the CPU in float32: --device, --precision and --refine would be silent no-ops."""
    from cuvo.cli.main import build_parser

    parser = build_parser()
    args = parser.parse_args(["export", "--format", "onnx", "--out", "x", "--threads", "1"])
    assert args.threads == 1 and not hasattr(args, "device")
    for flag in (["--device", "cuda"], ["--precision", "bf16"], ["--refine"]):
        with pytest.raises(SystemExit):
            parser.parse_args(["export", "--format", "onnx", "--out", "x", *flag])
        assert "unrecognized arguments" in capsys.readouterr().err
    assert parser.parse_args(["run", "--input", "x", "--device", "cuda", "--refine"]).refine
