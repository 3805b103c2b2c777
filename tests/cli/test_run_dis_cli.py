"""`cuvo run --flow dis` on a rendered KITTI-layout sequence: the trajectory is `VORunner(flow="dis")`'s,
run.json records the flow source, uncertainty.txt holds NaN, and options that do not apply give one line."""

import json

import numpy as np
import pytest

from cuvo.cli.main import main
from cuvo.synthetic import SynthConfig
from cuvo.synthetic.writer import generate_sequence

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """A 5-frame rendered driving sequence as KITTI sequence 00 (exact poses in poses/00.txt)."""
    root = tmp_path_factory.mktemp("kitti")
    config = SynthConfig(frames=5, seed=5004, style="driving", width=160, height=112, fx=80.0, fy=80.0, cx=80.0,
                         cy=56.0, moving_objects=0)
    generate_sequence(root, config, layout="kitti")
    return root


def _run(root, out, *extra):
    return main(["run", "--input", "kitti:00", "--root", str(root), "--out", str(out), "--precision", "fp32",
                 "--no-progress", "--no-plot", *extra])


def test_run_flow_dis_writes_the_dis_runner_trajectory(root, tmp_path, capsys):
    from cuvo.data import registry
    from cuvo.trajectory.io import read_tum
    from cuvo.vo.runner import VORunner
    from cuvo.weights.checkpoint import load_cuvo

    out = tmp_path / "dis"
    rc = _run(root, out, "--flow", "dis", "--dis-preset", "fast")
    assert rc == 0 and "5 poses" in capsys.readouterr().out
    meta = json.loads((out / "run.json").read_text())
    assert meta["complete"] and meta["flow"] == "dis" and meta["dis_preset"] == "fast"
    assert meta["flow_iters"] is None
    sequence = registry.open_sequence("kitti", root, "00")
    expected = VORunner(load_cuvo("cuvo_synthetic"), sequence.intrinsics, precision="fp32", flow="dis",
                        dis_preset="fast").run(sequence.frames())
    written = read_tum(out / "trajectory.txt")
    np.testing.assert_allclose(written.positions, expected.trajectory.positions, atol=1e-6)
    rows = [line.split() for line in (out / "uncertainty.txt").read_text().splitlines() if not line.startswith("#")]
    assert len(rows) == 4 and all(value == "nan" for row in rows for value in row[1:])
    # the model's own flow: another trajectory, and run.json says so
    model_out = tmp_path / "model"
    assert _run(root, model_out) == 0
    meta = json.loads((model_out / "run.json").read_text())
    assert meta["flow"] == "model" and meta["dis_preset"] is None and meta["flow_iters"] == 4
    assert np.abs(read_tum(model_out / "trajectory.txt").positions - written.positions).max() > 1e-3


@pytest.mark.parametrize("extra, message", [
    (["--flow", "dis", "--flow-weights", "sea.pth"], "--flow-weights applies to --flow model"),
    (["--flow", "dis", "--flow-iters", "2"], "--flow-iters applies to --flow model"),
    (["--dis-preset", "fast"], "--dis-preset applies to --flow dis"),
])
def test_options_that_do_not_apply_to_the_flow_source_give_one_line(root, tmp_path, capsys, extra, message):
    rc = _run(root, tmp_path / "out", *extra)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and err[0].startswith("cuvo run: error: ") and message in err[0], err
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_unknown_flow_source_is_a_usage_error(root, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        _run(root, tmp_path / "out", "--flow", "raft")
    assert exc.value.code == 2 and "invalid choice: 'raft'" in capsys.readouterr().err
