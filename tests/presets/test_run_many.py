"""`cuvo run` over many inputs: repeated --input, a glob, a dataset split; the model loaded once; one folder per
sequence named after it (never `image_0`), read as they are by `cuvo report tables`; the summary table; the
README's multi-sequence example as written."""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path

import pytest

from cuvo.cli import run_many
from cuvo.cli.main import main
from cuvo.service.inputs import sequence_folder_name
from cuvo.data import folder, registry
from cuvo.errors import UserError
from cuvo.report.tables import evaluate_sequence

from . import trees

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def kitti(tmp_path_factory):
    return trees.kitti_tree(tmp_path_factory.mktemp("k") / "kitti", ("06", "07"))


def test_sequence_ranges():
    assert run_many.expand_sequences("00-10") == [f"{i:02d}" for i in range(11)]
    assert run_many.expand_sequences("ME000-ME002,MH007") == ["ME000", "ME001", "ME002", "MH007"]
    assert run_many.expand_sequences("06, 07,09") == ["06", "07", "09"]
    with pytest.raises(UserError, match="backwards"):
        run_many.expand_sequences("10-00")


def test_a_kitti_camera_folder_is_named_after_its_sequence(kitti):
    seq = folder.open_sequence(kitti / "sequences" / "06" / "image_0", camera="80,80,80,60")
    assert seq.name == "image_0"  # what the folder adapter calls it ...
    assert sequence_folder_name(seq, kitti / "sequences" / "06" / "image_0") == "06"  # ... and the output folder
    assert sequence_folder_name(registry.open_sequence("kitti", kitti, "07"), "kitti:07") == "07"


def _args(**kw):
    base = dict(input=None, dataset=None, sequences=None, preset=None, root=None, out=None)
    return argparse.Namespace(**(base | kw))


def test_plans_for_globs_splits_and_repeats(kitti, tmp_path):
    specs, parent, _ = run_many.plan(_args(input=[str(kitti / "sequences" / "*" / "image_0")], out=str(tmp_path)))
    assert [s for s, _ in specs] == [str(kitti / "sequences" / s / "image_0") for s in ("06", "07")]
    assert parent == tmp_path
    specs, parent, _ = run_many.plan(_args(dataset="kitti", root=str(kitti), sequences="06-07"))
    assert [s for s, _ in specs] == ["kitti:06", "kitti:07"] and parent == Path("cuvo-out")
    specs, _, _ = run_many.plan(_args(dataset="kitti", root=str(kitti)))  # every sequence of the root
    assert [s for s, _ in specs] == ["kitti:06", "kitti:07"]
    with pytest.raises(UserError, match="matches nothing"):
        run_many.plan(_args(input=[str(tmp_path / "nothing*")]))
    with pytest.raises(UserError, match="one of --input, --dataset, --preset"):
        run_many.plan(_args(input=["a", "b"], dataset="kitti"))


def test_inputs_with_the_same_name_are_refused_before_the_model_loads(kitti, tmp_path, capsys, monkeypatch):
    import cuvo.cli.model_args as model_args

    monkeypatch.setattr(model_args, "build_model", lambda args: pytest.fail("the model must not load"))
    frames = str(kitti / "sequences" / "06" / "image_0")
    assert main(["run", "--input", frames, "--input", frames, "--intrinsics", "80,80,80,60",
                 "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "both named '06'" in err[0]
    assert main(["run", "--dataset", "kitti", "--root", str(kitti), "--gt", frames]) == 1
    assert "--gt and --timestamps apply to one input" in capsys.readouterr().err


@pytest.mark.slow
def test_dataset_split_loads_the_model_once_and_report_reads_the_folders(kitti, tmp_path, capsys, monkeypatch):
    import cuvo.cli.model_args as model_args

    loads = []
    real = model_args.build_model
    monkeypatch.setattr(model_args, "build_model", lambda args: loads.append(1) or real(args))
    out = tmp_path / "runs"
    assert main(["run", "--dataset", "kitti", "--root", str(kitti), "--sequences", "06-07", "--out", str(out),
                 "--no-progress", "--no-plot"]) == 0
    assert len(loads) == 1
    printed = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["06", "07"]
    # the summary's ATE is the sim3 ATE of each written trajectory against the dataset's ground truth
    for seq in ("06", "07"):
        gt = registry.open_sequence("kitti", kitti, seq).ground_truth
        ate = evaluate_sequence(out / seq / "trajectory.txt", gt, method="m", column=seq).ate_rmse
        row = next(x for x in printed.splitlines() if x.startswith(f"| {seq} |"))
        assert float(row.split("|")[3]) == pytest.approx(ate, abs=1e-4)
    assert re.search(r"\| mean \(2\) \| \| \d+\.\d{4} \|", printed)
    # `cuvo report tables` reads the folders as they are
    assert main(["report", "tables", "--results", f"CUVO={out}", "--dataset", "kitti", "--root", str(kitti),
                 "--sequences", "06,07"]) == 0
    table = capsys.readouterr().out
    row = next(x for x in table.splitlines() if x.startswith("| CUVO |"))
    assert "×" not in row


def _readme_block() -> list[str]:
    text = (REPO / "README.md").read_text()
    block = text.split("<!-- multi-sequence-example -->")[1]
    code = block.split("```bash")[1].split("```")[0]
    return [line.strip() for line in code.strip().splitlines() if line.strip() and not line.startswith("#")]


@pytest.mark.slow
def test_readme_multi_sequence_example_as_written(tmp_path, capsys, monkeypatch):
    """The README's commands, verbatim, in a folder whose data/kitti is a tiny KITTI tree with 00-10."""
    trees.kitti_tree(tmp_path / "data" / "kitti", tuple(f"{i:02d}" for i in range(11)), frames=2)
    monkeypatch.chdir(tmp_path)
    commands = _readme_block()
    assert commands and all(c.startswith("cuvo ") for c in commands)
    for command in commands:
        assert main(shlex.split(command)[1:]) == 0, command
    out = capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "runs" / "kitti").iterdir()) == [f"{i:02d}" for i in range(11)]
    assert "| mean (11) |" in out and "| CUVO |" in out
