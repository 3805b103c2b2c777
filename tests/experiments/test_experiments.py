"""The experiment machinery: grid naming and resumption, the mean ± std tables, and both commands end to end
at a tiny scale (a 2-step stage-1 grid; 5 real KITTI frames)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cuvo.cli.main import main
from cuvo.experiments.grid import GridRun, RecordMismatch, run_grid
from cuvo.experiments.stage1_augmentation import ROWS, build_runs
from cuvo.experiments.summary import aggregate, markdown_table, relative_change

pytestmark = pytest.mark.usefixtures("one_thread")


def test_build_runs_names_every_cell_and_rejects_unknown_rows():
    runs = build_runs([500, 4000], ["none", "analogy_loss"], [0, 1], steps=7)
    assert len(runs) == 8 and len({r.name for r in runs}) == 8
    run = next(r for r in runs if r.name == "analogy_loss_4000_s1")
    assert run.labels == {"row": "analogy_loss", "pairs": 4000, "seed": 1}
    assert set(ROWS["analogy_loss"]) <= set(run.overrides)
    assert {"data.train.pairs=4000", "seed=1", "trainer.max_steps=7"} <= set(run.overrides)
    assert "augment.reversal_mode=paper" in next(r for r in build_runs([1], ["reversal_paper"], [0])).overrides
    with pytest.raises(ValueError, match="unknown row 'mixup'"):
        build_runs([1], ["mixup"], [0])


def _record(row, pairs, seed, loss):
    return {"labels": {"row": row, "pairs": pairs, "seed": seed}, "val": {"loss": loss}}


def test_aggregate_mean_std_and_table():
    records = [_record("none", 500, 0, 1.0), _record("none", 500, 1, 3.0), _record("hmirror", 500, 0, 1.5),
               _record("hmirror", 500, 1, 1.5), _record("none", 4000, 0, float("nan"))]
    stats = aggregate(records, "loss")
    assert stats[("none", 500)]["mean"] == 2.0 and stats[("none", 500)]["std"] == pytest.approx(np.sqrt(2.0))
    assert stats[("hmirror", 500)]["std"] == 0.0 and ("none", 4000) not in stats  # NaN left out
    assert relative_change(stats, "hmirror") == {500: pytest.approx(-0.25)}
    table = markdown_table(stats, ["none", "hmirror"], [500, 4000], {"hmirror": "H-mirror"}, digits=2)
    assert "| H-mirror | 1.50 ± 0.00 (2), -25 % | not run |" in table
    assert "| none | 2.00 ± 1.41 (2) | not run |" in table
    # a cell with runs whose records lack the metric (the NaN run at 4000 pairs) is told apart from one not run
    ran = {("none", 500), ("hmirror", 500), ("none", 4000)}
    table = markdown_table(stats, ["none", "hmirror"], [500, 4000], digits=2, ran=ran)
    assert "| none | 2.00 ± 1.41 (2) | not measured |" in table
    assert "| hmirror | 1.50 ± 0.00 (2), -25 % | not run |" in table


def _recording_train(calls: list):
    """A stand-in for `train`: notes the run's name, writes a finished summary with val loss 0.5 (and fails,
    as `mkdir` does, if the run folder exists)."""
    def fake_train(config, overrides, run_dir):
        calls.append(run_dir.name)
        run_dir.mkdir(parents=True)
        (run_dir / "summary.json").write_text(json.dumps({"stopped": "max_steps", "step": 3, "val": {"loss": 0.5}}))
    return fake_train


def test_run_grid_trains_once_and_reads_finished_runs_back(tmp_path):
    calls = []
    fake_train = _recording_train(calls)
    runs = [GridRun("a", "cfg.yaml", ("x=1",), {"row": "none"}), GridRun("b", "cfg.yaml", (), {"row": "hmirror"})]
    first = run_grid(runs, tmp_path, train=fake_train, log=lambda m: None)
    second = run_grid(runs, tmp_path, train=fake_train, log=lambda m: None)
    assert calls == ["a", "b"]
    assert [r["val"]["loss"] for r in second] == [0.5, 0.5] and first[0]["seconds"] is not None
    assert second[0]["seconds"] is None and second[0]["overrides"] == ["x=1"]
    # an interrupted run (no finished summary) is trained again
    (tmp_path / "b" / "summary.json").write_text(json.dumps({"stopped": "signal"}))
    with pytest.raises(FileExistsError):  # fake_train's mkdir: proves that b is re-run, a is not
        run_grid(runs, tmp_path, train=fake_train, log=lambda m: None)
    assert calls == ["a", "b", "b"]
    # report only: the unfinished run is left out, nothing is trained
    (tmp_path / "b" / "summary.json").write_text(json.dumps({"stopped": "signal"}))
    only = run_grid(runs, tmp_path, train=fake_train, log=lambda m: None, train_missing=False)
    assert [r["name"] for r in only] == ["a"] and calls == ["a", "b", "b"]


def test_run_grid_takes_recorded_runs_instead_of_training_them_and_rejects_other_settings(tmp_path):
    trained = []
    fake_train = _recording_train(trained)
    runs = [GridRun(name, "cfg.yaml", ("x=1", f"seed={seed}"), {"seed": seed}) for seed, name in enumerate("abc")]
    fake_train("cfg.yaml", [], tmp_path / "a")  # a finished here
    recorded = [{"name": "b", "labels": {"seed": 1}, "overrides": ["seed=1", "x=1"], "val": {"loss": 2.0}},
                {"name": "a", "labels": {"seed": 0}, "overrides": ["x=1", "seed=0"], "val": {"loss": 9.0}},
                {"name": "b", "labels": {"seed": 1}, "overrides": ["x=1", "seed=1"], "val": {"loss": 7.0}},
                {"name": "z", "labels": {"seed": 5}, "overrides": [], "val": {"loss": 5.0}}]
    said = []
    records = run_grid(runs, tmp_path, train=fake_train, log=said.append, recorded=recorded)
    # the finished folder wins over a record, then the first record; c (recorded nowhere) is trained; z is
    # not this grid's and is left out
    assert [(r["name"], r["val"]["loss"]) for r in records] == [("a", 0.5), ("b", 2.0), ("c", 0.5)]
    assert trained == ["a", "c"] and "[2/3] b: recorded in a merged results file, taken from it" in said
    other = [{"name": "b", "labels": {"seed": 1}, "overrides": ["x=2", "seed=1"], "val": {"loss": 3.0}}]
    with pytest.raises(RecordMismatch, match="recorded run b was made with .*'x=2 seed=1'.*'x=1 seed=1'"):
        run_grid(runs, tmp_path, train=fake_train, log=said.append, recorded=other)


def test_stage1_augmentation_command_tiny_grid(tmp_path, capsys):
    out = tmp_path / "grid"
    rc = main(["experiment", "stage1-augmentation", "--sizes", "32", "--rows", "none,hmirror", "--seeds", "0",
               "--steps", "2", "--out", str(out), "--set", "data.val.pairs=16", "--set", "validation.ate=false",
               "--set", "trainer.batch_size=4"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "held-out test loss" in text and "Horizontal mirroring" in text
    results = json.loads((out / "results.json").read_text())
    assert [r["name"] for r in results["records"]] == ["none_32_s0", "hmirror_32_s0"]
    assert all(r["step"] == 2 and np.isfinite(r["val"]["loss"]) for r in results["records"])
    assert (out / "loss.png").stat().st_size > 10_000 and "±" in (out / "table.md").read_text()

    # the same cells recorded elsewhere: tabulated with --merge, nothing trained, the numbers unchanged
    merged_out = tmp_path / "merged"
    args = ["experiment", "stage1-augmentation", "--sizes", "32", "--rows", "none,hmirror", "--seeds", "0",
            "--steps", "2", "--out", str(merged_out), "--set", "data.val.pairs=16", "--set", "validation.ate=false",
            "--set", "trainer.batch_size=4", "--report-only"]
    assert main([*args, "--merge", str(out / "results.json")]) == 0
    assert "hmirror_32_s0: recorded in a merged results file, taken from it" in capsys.readouterr().out
    merged = json.loads((merged_out / "results.json").read_text())
    assert merged["records"] == results["records"]
    assert not (merged_out / "none_32_s0").exists()
    # another setting (here: other steps) is refused, in one line
    assert main([*args, "--steps", "3", "--merge", str(out / "results.json")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "recorded run none_32_s0 was made with" in err[0]
    assert main([*args, "--merge", str(tmp_path / "missing.json")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.json: cannot read it as JSON" in err[0]


def test_stage1_augmentation_command_bad_row(tmp_path, capsys):
    rc = main(["experiment", "stage1-augmentation", "--rows", "none,mixup", "--out", str(tmp_path / "g")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "unknown row 'mixup'" in err[0]


def test_kitti_baselines_command_on_real_frames(tmp_path, capsys, shared_dir):
    from cuvo.weights.build_bundled import bundled_config
    from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint

    weights = save_cuvo_checkpoint(load_cuvo("random", config=bundled_config()), tmp_path / "w.safetensors")
    out = tmp_path / "kitti"
    rc = main(["experiment", "kitti-baselines", "--clip", str(shared_dir / "data" / "kitti_odom_06_clip"),
               "--weights", f"random={weights}", "--max-frames", "5", "--out", str(out)])
    assert rc == 0
    results = json.loads((out / "results.json").read_text())["results"]
    assert list(results) == ["random", "classical (ORB + E)", "constant velocity"]
    # KITTI 06 starts on a straight road (4.8 m in 5 frames): with ground-truth step lengths both baselines
    # stay within 0.2 m (measured: classical 0.05 m, constant velocity < 0.001 m)
    for name in ("classical (ORB + E)", "constant velocity"):
        assert results[name]["tartanvo+gt-scale"]["ate_rmse"] < 0.2
    assert all(np.isfinite(results["random"][k]["ate_rmse"]) for k in ("tartanvo+gt-scale", "sim3"))
    assert (out / "trajectories.png").stat().st_size > 10_000 and (out / "classical_orb_e.txt").is_file()
    assert "| classical (ORB + E) |" in capsys.readouterr().out


def test_synthetic_baselines_command_and_mean_table(tmp_path, capsys):
    """Held-out renders: exact ground truth, so the classical VO with ground-truth step lengths is accurate."""
    from cuvo.experiments.baselines import mean_table
    from cuvo.weights.build_bundled import bundled_config
    from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint

    weights = save_cuvo_checkpoint(load_cuvo("random", config=bundled_config()), tmp_path / "w.safetensors")
    out = tmp_path / "synth"
    rc = main(["experiment", "synthetic-baselines", "--weights", f"net={weights}", "--seeds", "5000,5001",
               "--frames", "5", "--size", "224x320", "--out", str(out)])
    assert rc == 0 and "mean over 2 sequences" in capsys.readouterr().out
    results = json.loads((out / "results.json").read_text())
    tables = [v["results"] for v in results["sequences"].values()]
    assert len(tables) == 2 and results["mean"] == json.loads(json.dumps(mean_table(tables)))
    first, second = (t["classical (ORB + E)"]["sim3"]["ate_rmse"] for t in tables)
    assert results["mean"]["classical (ORB + E)"]["sim3"]["ate_rmse"] == pytest.approx((first + second) / 2)
    assert (out / "synthetic_driving_seed5000_trajectories.png").is_file()


def _tiny_stage2_setup(tmp_path, monkeypatch) -> tuple[Path, list[str]]:
    """A 2-step stage-1 run and a bundled-architecture flow network standing in for the bundled weights
    (`model.flow_weights` takes a bundled name); returns the stage-1 run and the tiny stage-2 overrides."""
    from cuvo.weights import bundled
    from cuvo.weights.build_bundled import bundled_config
    from cuvo.weights.bundled import BundledWeights
    from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint

    folder = tmp_path / "bundled"
    folder.mkdir()
    weights = save_cuvo_checkpoint(load_cuvo("random", config=bundled_config()), folder / "w.safetensors")
    import hashlib

    monkeypatch.setenv("CUVO_BUNDLED_DIR", str(folder))
    monkeypatch.setitem(bundled.REGISTRY, "cuvo_synthetic", BundledWeights(
        "cuvo_synthetic", "w.safetensors", hashlib.sha256(weights.read_bytes()).hexdigest()))
    stage1 = tmp_path / "s1"
    assert main(["experiment", "stage1-augmentation", "--sizes", "16", "--rows", "none", "--seeds", "0", "--steps",
                 "2", "--out", str(stage1), "--set", "data.val.pairs=8", "--set", "validation.ate=false",
                 "--set", "trainer.batch_size=4"]) == 0
    small = ["--set", "data.train.pairs=4", "--set", "data.train.sequence_length=3", "--set", "data.val.pairs=2",
             "--set", "data.val.sequence_length=3", "--set", "validation.ate=false", "--set", "trainer.batch_size=2",
             "--set", "model.cuvo.flow_iters=1"]
    return stage1 / "none_16_s0", small


def test_training_stages_command_tiny_grid(tmp_path, capsys, monkeypatch):
    """Table VII analogue: the two-stage row starts from the stage-1 run, the single-stage rows do not, and the
    long single-stage row trains LONG_FACTOR times the steps."""
    from cuvo.experiments.training_stages import LONG_FACTOR, build_runs

    init, small = _tiny_stage2_setup(tmp_path, monkeypatch)
    runs = {r.name: r.overrides for r in build_runs(["single_stage", "single_stage_long", "two_stage"], [0], init)}
    assert f"init.checkpoint={init}" in runs["two_stage_s0"]
    assert not any(o.startswith("init.") for o in runs["single_stage_s0"] + runs["single_stage_long_s0"])
    assert "trainer.max_steps=300" in runs["single_stage_long_s0"] and "optim.milestones=[210,270]" in runs["single_stage_long_s0"]
    out = tmp_path / "stages"
    rc = main(["experiment", "training-stages", "--init", str(init), "--steps", "2", "--out", str(out), *small])
    assert rc == 0
    capsys.readouterr()
    records = {r["name"]: r for r in json.loads((out / "results.json").read_text())["records"]}
    assert {n: r["step"] for n, r in records.items()} == {"single_stage_s0": 2, "single_stage_long_s0": 2 * LONG_FACTOR,
                                                          "two_stage_s0": 2}
    assert all(np.isfinite(r["val"]["loss"]) for r in records.values())
    assert "| Two-stage (ours) |" in (out / "table.md").read_text()


def test_stage2_modules_command_tiny_grid(tmp_path, capsys, monkeypatch):
    """Two variants for 2 steps from a 2-step stage-1 run."""
    init, small = _tiny_stage2_setup(tmp_path, monkeypatch)
    out = tmp_path / "s2"
    rc = main(["experiment", "stage2-modules", "--init", str(init), "--rows", "baseline,full",
               "--steps", "2", "--out", str(out), *small])
    assert rc == 0
    capsys.readouterr()
    records = json.loads((out / "results.json").read_text())["records"]
    assert [r["name"] for r in records] == ["baseline_s0", "full_s0"]
    assert all(r["step"] == 2 and np.isfinite(r["val"]["loss"]) for r in records)
    assert "| +C +U (full) |" in (out / "table.md").read_text()


def test_stage2_augmentation_command_tiny_grid(tmp_path, capsys, monkeypatch):
    """Table IX analogue: strategies x sizes in stage 2, each from the stage-1 run; the size override wins over
    the config and the table has one column per size."""
    from cuvo.experiments.stage2_augmentation import build_runs

    init, small = _tiny_stage2_setup(tmp_path, monkeypatch)
    runs = {r.name: r.overrides for r in build_runs([4, 6], ["none", "full"], [0], init)}
    assert sorted(runs) == ["full_4_s0", "full_6_s0", "none_4_s0", "none_6_s0"]
    assert "augment.loss_mode=analogous" in runs["full_6_s0"] and "data.train.pairs=6" in runs["full_6_s0"]
    assert all(f"init.checkpoint={init}" in o for o in runs.values())
    small = [a for pair in zip(small[::2], small[1::2]) if not pair[1].startswith("data.train.pairs=") for a in pair]
    out = tmp_path / "s2aug"
    rc = main(["experiment", "stage2-augmentation", "--init", str(init), "--rows", "none,hmirror", "--sizes", "4,6",
               "--steps", "2", "--out", str(out), *small])
    assert rc == 0
    capsys.readouterr()
    records = json.loads((out / "results.json").read_text())["records"]
    assert [r["name"] for r in records] == ["none_4_s0", "hmirror_4_s0", "none_6_s0", "hmirror_6_s0"]
    assert all(r["step"] == 2 and np.isfinite(r["val"]["loss"]) for r in records)
    table = (out / "table.md").read_text()
    assert "| strategy | 4 pairs | 6 pairs |" in table and "| Horizontal mirroring |" in table
    assert (out / "loss.png").is_file()

    # re-validation from the final checkpoints reproduces the training's own final validation, adds the
    # flipped-translation shares, and is cached
    rc = main(["experiment", "stage2-augmentation", "--init", str(init), "--rows", "none,hmirror", "--sizes", "4,6",
               "--steps", "2", "--out", str(out), "--report-only", "--revalidate", *small])
    assert rc == 0
    capsys.readouterr()
    again = {r["name"]: r["val"] for r in json.loads((out / "results.json").read_text())["records"]}
    for r in records:
        assert again[r["name"]]["loss"] == pytest.approx(r["val"]["loss"], rel=1e-6)
        assert 0.0 <= again[r["name"]]["trans_flipped_fraction"] <= 1.0
        assert (out / r["name"] / "revalidated.json").is_file()
    assert "held-out pairs with the translation pointing backwards" in (out / "table.md").read_text()
