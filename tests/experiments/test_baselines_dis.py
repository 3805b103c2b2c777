"""The baselines experiments' "<model> + DIS flow" row (`--flow-dis`): a row of its own beside the pure CUVO
row, holding `VORunner(flow="dis")`'s trajectory on the clip; the pure row is unchanged."""

import json

import numpy as np
import pytest

from cuvo.cli.main import main
from cuvo.experiments.baselines import render_clip, run_methods
from cuvo.vo.runner import VORunner
from cuvo.weights.checkpoint import load_cuvo

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def clip():
    return render_clip(5004, frames=4, size=(224, 320))


def test_dis_row_is_the_dis_runner_and_leaves_the_pure_row_alone(clip):
    model = load_cuvo("cuvo_synthetic")
    rows = run_methods(clip, {"CUVO": model}, refine=True, flow_dis=True)
    assert list(rows) == ["CUVO", "CUVO + refine", "CUVO + DIS flow", "classical (ORB + E)", "constant velocity"]
    frames = list(zip(clip.timestamps, clip.frames))
    pure = VORunner(model, clip.intrinsics, precision="fp32").run(frames).trajectory
    dis = VORunner(model, clip.intrinsics, precision="fp32", flow="dis", dis_preset="ultrafast").run(frames).trajectory
    np.testing.assert_allclose(rows["CUVO"][0].T_w_c, pure.T_w_c, atol=1e-9)
    np.testing.assert_allclose(rows["CUVO + DIS flow"][0].T_w_c, dis.T_w_c, atol=1e-9)
    assert np.abs(dis.T_w_c - pure.T_w_c).max() > 1e-3
    assert list(run_methods(clip, {"CUVO": model})) == ["CUVO", "classical (ORB + E)", "constant velocity"]


def test_synthetic_baselines_flow_dis_writes_the_row(tmp_path, capsys):
    out = tmp_path / "synth"
    rc = main(["experiment", "synthetic-baselines", "--seeds", "5004", "--frames", "4", "--size", "224x320",
               "--flow-dis", "--out", str(out)])
    assert rc == 0 and "| CUVO + DIS flow |" in capsys.readouterr().out
    results = json.loads((out / "results.json").read_text())
    assert list(results["mean"]) == ["CUVO", "CUVO + DIS flow", "classical (ORB + E)", "constant velocity"]
    assert "| CUVO + DIS flow |" in (out / "table.md").read_text()
    assert (out / "synthetic_driving_seed5004_cuvo_dis_flow.txt").is_file()
