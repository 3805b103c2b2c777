"""`cuvo profile`: Table V layout as a table and JSON; clear errors."""

import json

import pytest

from cuvo.cli.main import main

pytestmark = pytest.mark.usefixtures("one_thread")




def _tiny_cuvo(*args, **kwargs):
    import torch

    from cuvo.models.cuvo import CUVO, CUVOConfig
    from cuvo.models.flow import SEARAFT, SEARAFTConfig
    from cuvo.models.pose.config import PoseNetConfig

    torch.manual_seed(0)
    flow = SEARAFT(SEARAFTConfig(name="tiny", blocks_per_stage=(1, 1, 1), initial_dim=16, block_dims=(16, 24, 32),
                                 dim=32, radius=2, iters=1))
    pose = PoseNetConfig.for_variant("full", context_channels=32, decoder_channels=(32, 32, 16, 16, 8))
    return CUVO(CUVOConfig(variant="full", pose=pose, flow_iters=1), flow_net=flow)


def test_profile_cli_table_and_json(tmp_path, capsys, monkeypatch):
    """The CLI plumbing on a small CUVO (the full-size network is profiled in the slow test below)."""
    import cuvo.weights.checkpoint

    monkeypatch.setattr(cuvo.weights.checkpoint, "load_cuvo", _tiny_cuvo)
    out = tmp_path / "profile.json"
    rc = main(["profile", "--size", "288x544", "--warmup", "0", "--repeats", "1", "--no-memory", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    for name in ("| Flow |", "| Flow (sequence) |", "| Pose |", "| Total |", "Params (M)", "FLOPs (G)", "FPS"):
        assert name in text
    data = json.loads(out.read_text())
    assert data["size"] == [288, 544] and data["device"] == "cpu" and data["variant"] == "full"
    rows = {r["name"]: r for r in data["rows"]}
    assert rows["Total"]["params"] == rows["Flow"]["params"] + rows["Pose"]["params"]
    assert rows["Total"]["latency_ms"] > 0 and rows["Total"]["gflops"] > rows["Pose"]["gflops"]


@pytest.mark.slow
def test_profile_cli_bf16_prints_the_table(tmp_path, capsys, monkeypatch):
    """`--precision bf16` on a small CUVO (native bf16 tensors: minutes on a CPU without bf16 matrix units)."""
    import cuvo.weights.checkpoint

    monkeypatch.setattr(cuvo.weights.checkpoint, "load_cuvo", _tiny_cuvo)
    out = tmp_path / "profile.json"
    rc = main(["profile", "--size", "288x544", "--warmup", "0", "--repeats", "1", "--no-memory", "--precision", "bf16",
               "--flow-iters", "1", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "bf16, median of 1 runs" in text
    for name in ("| Flow |", "| Flow (sequence) |", "| Pose |", "| Total |"):
        assert name in text
    assert json.loads(out.read_text())["precision"] == "bf16"


@pytest.mark.slow
def test_profile_cli_at_the_paper_size(tmp_path, capsys):
    out = tmp_path / "profile.json"
    assert main(["profile", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    rows = {r["name"]: r for r in data["rows"]}
    assert data["size"] == [448, 640] and data["flow_iters"] == 4 and rows["Flow"]["params"] == 8_883_460
    assert rows["Pose"]["peak_memory_bytes"] > 0 and rows["Total"]["peak_memory_bytes"] >= rows["Flow"]["peak_memory_bytes"]
    assert 100 < rows["Flow"]["gmacs"] < 200  # the paper's 144.42 G (multiply-adds)


@pytest.mark.parametrize("args, message", [
    (["--size", "300x600"], "multiples of 32"),
    (["--size", "224x320"], "pose input"),
    (["--device", "cuda"], "no CUDA device"),
    (["--batch", "0"], "--batch"),
])
def test_profile_errors(args, message, capsys):
    assert main(["profile", *args]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
