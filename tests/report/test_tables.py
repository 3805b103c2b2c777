"""Multi-sequence tables: real KITTI estimates against kitti-odom-eval's published numbers; layout, averages,
missing sequences, the protocol in the caption/CSV; `cuvo report tables`."""

import csv
import io
import json
import shutil

import pytest

from cuvo.cli.main import main
from cuvo.errors import UserError
from cuvo.report.tables import (
    LAYOUTS,
    build_table,
    custom_layout,
    evaluate_methods,
    ground_truth_from_dir,
    subset_layout,
    to_csv,
    to_markdown,
)


@pytest.fixture(scope="module")
def data(shared_dir):
    root = shared_dir / "data"
    expected = json.loads((root / "kitti_odom_eval_examples" / "expected_metrics.json").read_text())
    return root / "kitti_odom_gt_poses", root / "kitti_odom_eval_examples" / "example_0", expected["example_0"]


def test_kitti_table_matches_kitti_odom_eval(data):
    gt_dir, example, expected = data
    layout = LAYOUTS["kitti"]
    assert layout.labels == [f"{i:02d}" for i in range(11)]
    ground_truth = ground_truth_from_dir(gt_dir, layout)
    assert sorted(ground_truth) == layout.labels
    results = evaluate_methods({"DF-VO": example}, ground_truth, subset_layout(layout, ["09", "10"]), protocol="sim3")
    table = build_table(results, subset_layout(layout, ["09", "10"]), "ate")
    for seq in ("09", "10"):
        assert table.rows["DF-VO"][seq] == pytest.approx(expected["7dof"][seq]["ATE"], rel=1e-6)
    assert table.average("DF-VO") == pytest.approx((expected["7dof"]["09"]["ATE"] + expected["7dof"]["10"]["ATE"]) / 2)
    t_rel = build_table(results, subset_layout(layout, ["09", "10"]), "t_rel")
    assert t_rel.rows["DF-VO"]["09"] == pytest.approx(expected["7dof"]["09"]["t_err"], rel=1e-6)


def test_missing_sequences_show_as_failed_and_the_average_needs_all(data, tmp_path):
    gt_dir, example, _ = data
    layout = LAYOUTS["kitti"]
    ground_truth = ground_truth_from_dir(gt_dir, layout)
    # a second method in `cuvo run` layout (DIR/<seq>/trajectory.txt) with only sequence 10
    other = tmp_path / "other"
    (other / "10").mkdir(parents=True)
    shutil.copy(example / "10.txt", other / "10" / "trajectory.txt")
    results = evaluate_methods({"A": example, "B": other}, ground_truth, subset_layout(layout, ["09", "10"]))
    table = build_table(results, subset_layout(layout, ["09", "10"]))
    assert table.rows["B"]["09"] is None and table.rows["B"]["10"] == pytest.approx(table.rows["A"]["10"])
    assert table.average("B") is None and table.average("B", complete_only=False) == pytest.approx(table.rows["B"]["10"])
    md = to_markdown(table)
    assert "Protocol: sim3" in md and "| B | × |" in md and "| - |" in md and "B / 09: no estimate" in md
    rows = list(csv.DictReader(io.StringIO(to_csv(table))))
    assert [r["method"] for r in rows] == ["A", "B"]
    assert rows[1]["09"] == "" and rows[1]["avg"] == "" and rows[1]["n"] == "1" and rows[1]["protocol"] == "sim3"


def test_table_layouts_of_the_paper():
    assert LAYOUTS["tartanair"].labels[:2] == ["ME000", "ME001"] and LAYOUTS["tartanair"].labels[-1] == "MH007"
    assert len(LAYOUTS["tartanair"].labels) == 16
    assert LAYOUTS["tum"].labels == ["360", "desk", "desk2", "floor", "plant", "room", "rpy", "teddy", "xyz"]
    assert "rgbd_dataset_freiburg1_desk" in dict(LAYOUTS["tum"].columns)["desk"]
    assert custom_layout(["a", "b"]).labels == ["a", "b"]
    with pytest.raises(UserError, match="not a column"):
        subset_layout(LAYOUTS["kitti"], ["11"])
    with pytest.raises(UserError, match="unknown metric"):
        build_table([], LAYOUTS["kitti"], "ape")


def test_report_tables_cli(data, tmp_path, capsys):
    gt_dir, example, expected = data
    out = tmp_path / "report"
    rc = main(["report", "tables", "--results", f"DF-VO={example}", "--gt-dir", str(gt_dir), "--layout", "kitti",
               "--protocol", "sim3", "--metric", "ate", "--metric", "t_rel", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "| DF-VO |" in text and f"{expected['7dof']['09']['ATE']:.2f}" in text
    assert {p.name for p in out.iterdir()} == {"kitti_ate.md", "kitti_ate.csv", "kitti_t_rel.md", "kitti_t_rel.csv",
                                              "results.json"}
    records = json.loads((out / "results.json").read_text())["results"]
    assert {r["column"] for r in records if r["error"] is None} == {"09", "10"}
    rc = main(["report", "tables", "--results", str(tmp_path), "--gt-dir", str(gt_dir), "--layout", "kitti"])
    assert rc == 1 and "no sequence could be evaluated" in capsys.readouterr().err
