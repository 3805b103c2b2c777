"""Evaluation presets (Tables I-IV): `cuvo run --preset tableN --root TREE` then `cuvo report tables --preset
tableN` on tiny synthetic trees in each dataset's own layout; the paper's numbers and the protocols in the
output; `cuvo run` over many inputs and its folder names."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from cuvo.cli.main import main
from cuvo.data import registry
from cuvo.report.presets import PRESETS, get_preset, paper_rows
from cuvo.report.tables import LAYOUTS, evaluate_sequence

from . import trees

FAST = ["--no-progress", "--no-plot"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    trees.kitti_tree(root / "kitti", ("06", "07"))
    trees.tartanair_test_tree(root / "tartanair_test", ("ME000",))
    trees.tum_tree(root / "tum", ("desk",))
    trees.eth3d_tree(root / "eth3d", ("sofa_1",))
    return root


def _row(text: str, method: str) -> list[str]:
    line = next(x for x in text.splitlines() if x.startswith(f"| {method} |"))
    return [c.strip() for c in line.strip("|").split("|")][1:]


def test_every_preset_has_the_papers_numbers_in_its_layout():
    for preset in PRESETS.values():
        for metric in preset.metrics:
            rows = paper_rows(preset, metric)  # raises when a row does not fit the columns
            assert {"TartanVO", "CUVO", "CUVO-Full"} <= set(rows)
    assert get_preset("table1").printed_columns() == [f"{i:02d}" for i in range(11)] + ["Avg"]
    assert get_preset("IV").printed_columns()[-2:] == ["TUM-RGBD Avg", "ETH3D-SLAM Avg"]
    assert paper_rows(get_preset("table1"), "ate")["CUVO-Full"]["Avg"] == 23.74
    assert paper_rows(get_preset("table3"), "r_rel")["TartanVO"]["09"] == 3.11
    assert paper_rows(get_preset("table4"), "ate")["CUVO-Full"]["ETH3D-SLAM Avg"] == 0.215


def test_paper_numbers_are_the_papers_text(shared_dir):
    """Every number of the paper's rows of Tables I-IV occurs in that table's text in the paper."""
    text = (shared_dir / "paper" / "cuvo-paper.txt").read_text()
    spans = {"table1": ("TABLE I\n", "TABLE II\n"), "table2": ("TABLE II\n", "TABLE III\n"),
             "table3": ("TABLE III\n", "t_{rel} (%)"), "table4": ("TABLE IV\n", "eralization")}
    for name, (start, stop) in spans.items():
        block = text[text.index(start):text.index(stop, text.index(start))]
        numbers = {float(x) for x in re.findall(r"(?<![\w.])\d+\.\d+", block)}
        preset = get_preset(name)
        for metric in preset.metrics:
            for method, values in preset.paper[metric].items():
                assert method in block, (name, method)
                missing = [v for v in values if v is not None and v not in numbers]
                assert not missing, (name, method, missing)


def test_euroc_and_eth3d_layouts():
    assert LAYOUTS["euroc"].labels[0] == "MH_01_easy" and len(LAYOUTS["euroc"].labels) == 11
    assert "sofa_1" in LAYOUTS["eth3d"].labels and all(s.endswith("_1") for s in LAYOUTS["eth3d"].labels)


def _run_and_report(name, data, tmp_path, capsys):
    out = tmp_path / name
    assert main(["run", "--preset", name, "--root", str(data), "--out", str(out), *FAST]) == 0
    run_out = capsys.readouterr().out
    assert main(["report", "tables", "--preset", name, "--root", str(data), "--results", f"ours={out}",
                 "--out", str(tmp_path / "report")]) == 0
    return out, run_out, capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize("name,dataset,sequences", [
    ("table1", "kitti", ["06", "07"]),
    ("table2", "tartanair_test", ["ME000"]),
    ("table4", "tum", ["rgbd_dataset_freiburg1_desk", "sofa_1"]),
])
def test_preset_runs_and_reports_in_the_papers_layout(name, dataset, sequences, data, tmp_path, capsys):
    out, run_out, report = _run_and_report(name, data, tmp_path, capsys)
    assert sorted(p.name for p in out.iterdir()) == sorted(sequences)  # one folder per sequence, by its name
    for seq in sequences:
        assert json.loads((out / seq / "run.json").read_text())["complete"]
    # both protocols, named in the captions, each with the paper's rows and ours
    captions = [x for x in report.splitlines() if x.startswith("**Table")]
    assert len(captions) == 2 and "Protocol: sim3" in captions[0] and "Protocol: tartanvo" in captions[1]
    assert "ground-truth step length" in captions[1]
    assert report.count("| TartanVO [paper] |") == 2 and report.count("| ours |") == 2
    # our number for the first sequence is the ATE of its trajectory under that protocol
    seq_dir = out / sequences[0]
    from cuvo.data import registry

    sub = data / {"kitti": "kitti", "tartanair_test": "tartanair_test", "tum": "tum"}[dataset]
    gt = registry.open_sequence(dataset, sub, sequences[0]).ground_truth
    sim3 = evaluate_sequence(seq_dir / "trajectory.txt", gt, method="ours", column="x", protocol="sim3").ate_rmse
    column = get_preset(name).printed_columns().index(
        {"kitti": "06", "tartanair_test": "ME000", "tum": "desk"}[dataset])
    cells = _row(report.split("**Table")[1], "ours")
    assert float(cells[column]) == pytest.approx(sim3, abs=1e-3)
    assert np.isfinite(sim3) and sim3 < 1.0
    assert (tmp_path / "report" / f"{name}_ate_sim3_none.md").is_file()


@pytest.mark.slow
def test_table3_reports_drift_with_a_reason_when_the_sequence_is_short(data, tmp_path, capsys):
    out, _, report = _run_and_report("table3", data, tmp_path, capsys)
    assert sorted(p.name for p in out.iterdir()) == ["06", "07"]
    assert "t_rel [%]" in report and "r_rel [deg/100m]" in report
    assert report.count("| TartanVO [paper] |") == 4  # 2 metrics x 2 protocols
    assert "t_rel not available" in report  # a 3-frame clip is shorter than KITTI's 100 m segments


def test_a_clip_in_the_column_of_a_whole_sequence_is_marked_partial(shared_dir, tmp_path, capsys):
    """The real 51-frame KITTI 06 clip (TUM file, frame-index times) against the 1101 poses of sequence 06."""
    from cuvo.trajectory.io import read_kitti, write_tum

    clip = read_kitti(shared_dir / "data" / "kitti_odom_06_clip" / "poses.txt")
    (tmp_path / "clip" / "06").mkdir(parents=True)
    write_tum(tmp_path / "clip" / "06" / "trajectory.txt", clip)
    gt_dir = shared_dir / "data" / "kitti_odom_gt_poses"
    assert main(["report", "tables", "--results", f"clip={tmp_path / 'clip'}", "--gt-dir", str(gt_dir),
                 "--layout", "kitti", "--sequences", "06"]) == 0
    out = capsys.readouterr().out
    row = next(x for x in out.splitlines() if x.startswith("| clip |"))
    assert row.split("|")[2].strip().endswith("†")
    assert "clip / 06: 51 of 1101 ground-truth poses" in out
    # a whole-sequence estimate gets no mark
    (tmp_path / "full" / "06").mkdir(parents=True)
    write_tum(tmp_path / "full" / "06" / "trajectory.txt", read_kitti(gt_dir / "06.txt"))
    assert main(["report", "tables", "--results", f"full={tmp_path / 'full'}", "--gt-dir", str(gt_dir),
                 "--layout", "kitti", "--sequences", "06"]) == 0
    out = capsys.readouterr().out
    assert "†" not in out and "| full | 0.000 |" in out


@pytest.mark.parametrize("dataset", ["euroc", "eth3d"])
def test_report_reads_euroc_and_eth3d_trees_in_their_layouts(dataset, tmp_path, capsys):
    """A Sim(3)-moved copy of the ground truth has ATE 0 under sim3 in the column of its sequence."""
    from cuvo.trajectory.io import write_tum
    from cuvo.trajectory.trajectory import Trajectory

    root = tmp_path / dataset
    name = {"euroc": "MH_01_easy", "eth3d": "sofa_1"}[dataset]
    (trees.euroc_tree if dataset == "euroc" else trees.eth3d_tree)(root, (name,))
    gt = registry.open_sequence(dataset, root, name).ground_truth
    S = np.eye(4)
    S[:3, :3] = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) * 2.5
    S[:3, 3] = [1.0, -2.0, 0.5]
    moved = np.einsum("ij,njk->nik", S, np.asarray(gt.T_w_c))
    moved[:, :3, :3] /= 2.5  # rotations stay rotations: the positions carry the scale
    (tmp_path / "est" / name).mkdir(parents=True)
    write_tum(tmp_path / "est" / name / "trajectory.txt", Trajectory(np.asarray(gt.timestamps), moved))
    assert main(["report", "tables", "--results", f"est={tmp_path / 'est'}", "--dataset", dataset,
                 "--root", str(root)]) == 0
    out = capsys.readouterr().out
    header = [c.strip() for c in next(x for x in out.splitlines() if x.startswith("| Method |")).split("|")]
    assert header[2:-2] == LAYOUTS[dataset].labels  # the layout's columns, then Avg
    cells = [c.strip() for c in next(x for x in out.splitlines() if x.startswith("| est |")).split("|")]
    assert float(cells[header.index(name)]) == pytest.approx(0.0, abs=1e-3)
    assert sum(c == "×" for c in cells) == len(LAYOUTS[dataset].labels) - 1  # no estimate for the others
