"""`cuvo profile`: Table V layout as a table and JSON; clear errors."""

import json

import pytest

from cuvo.cli.main import main


def test_profile_cli_table_and_json(tmp_path, capsys):
    out = tmp_path / "profile.json"
    rc = main(["profile", "--size", "288x544", "--flow-iters", "0", "--warmup", "0", "--repeats", "1", "--no-memory",
               "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    for name in ("| Flow |", "| Flow (sequence) |", "| Pose |", "| Total |", "Params (M)", "FLOPs (G)", "FPS"):
        assert name in text
    data = json.loads(out.read_text())
    assert data["size"] == [288, 544] and data["device"] == "cpu" and data["variant"] == "full"
    rows = {r["name"]: r for r in data["rows"]}
    assert rows["Flow"]["params"] == 8_883_460
    assert rows["Total"]["params"] == rows["Flow"]["params"] + rows["Pose"]["params"]
    assert rows["Total"]["latency_ms"] > 0 and rows["Total"]["gflops"] > rows["Pose"]["gflops"]


@pytest.mark.slow
def test_profile_cli_at_the_paper_size(tmp_path, capsys):
    out = tmp_path / "profile.json"
    assert main(["profile", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    rows = {r["name"]: r for r in data["rows"]}
    assert data["size"] == [448, 640] and data["flow_iters"] == 4
    assert rows["Pose"]["peak_memory_bytes"] > 0 and rows["Total"]["peak_memory_bytes"] >= rows["Flow"]["peak_memory_bytes"]
    assert 100 < rows["Flow"]["gmacs"] < 200  # the paper's 144.42 G (multiply-adds)


@pytest.mark.parametrize("args, message", [
    (["--size", "300x600"], "multiple of 32"),
    (["--size", "224x320"], "pose input"),
    (["--device", "cuda"], "no CUDA device"),
    (["--batch", "0"], "--batch"),
])
def test_profile_errors(args, message, capsys):
    assert main(["profile", *args]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
