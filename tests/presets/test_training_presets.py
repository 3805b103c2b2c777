"""Training presets: the paper's settings, ours beside them, Table VIII / IX generated from one table of rows,
the settings table of docs/training.md, preset names for --config, and presets shipped in the wheel."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cuvo.experiments import stage1_augmentation, stage2_augmentation, table_presets
from cuvo.train.config import PRESETS_DIR, ConfigError, list_presets, load_config, preset_names, resolve_preset

REPO = Path(__file__).resolve().parents[2]
PAPER_STAGE1 = {"augment.reversal_mode": "paper", "augment.resolution": "full", "optim.weight_decay": 0.0,
                "optim.grad_clip": None}
OURS = {"augment.reversal_mode": "exact", "augment.resolution": "pose", "optim.weight_decay": 0.01,
        "optim.grad_clip": 10.0}
PAPER_TRAINED = [n for n in preset_names() if re.match(r"(stage[12]|table[6-9]/)", n)]


def _get(cfg, dotted: str):
    value = cfg
    for part in dotted.split("."):
        value = getattr(value, part)
    return value


def test_the_package_holds_the_presets_and_the_repository_links_to_them():
    assert PRESETS_DIR == REPO / "src" / "cuvo" / "configs"
    assert (REPO / "configs").resolve() == PRESETS_DIR
    assert len(PAPER_TRAINED) == 2 + 4 + 2 + 21 + 15


@pytest.mark.parametrize("name", PAPER_TRAINED)
def test_paper_presets_follow_the_paper_and_ours_keep_the_exact_reversal(name):
    paper, ours = load_config(name), load_config(f"exact/{name}")
    for key, value in PAPER_STAGE1.items():
        assert _get(paper, key) == value, (name, key)
    for key, value in OURS.items():
        assert _get(ours, key) == value, (name, key)
    # everything else is the same setting
    differ = {k for k in ("trainer.batch_size", "trainer.epochs", "optim.lr", "optim.milestones", "optim.betas",
                          "augment.strategy", "augment.loss_mode", "data.train.pairs", "stage", "model.cuvo.variant")
              if _get(paper, k) != _get(ours, k)}
    assert not differ, differ
    assert ours.name == paper.name + "_exact" and ours.description.startswith("ours: ")
    if paper.init.checkpoint == "runs/stage1":
        assert ours.init.checkpoint == "runs/stage1_exact"


def test_table9_presets_are_stage2_rows_times_sizes_for_100_epochs():
    rows = stage2_augmentation.TABLE9_ROWS
    assert rows == ("none", "reversal", "hmirror", "rotation", "full")
    for row in rows:
        for suffix, pairs in (("27k", 27000), ("90k", 90000), ("270k", 270000)):
            cfg = load_config(f"table9/{row}_{suffix}")
            assert (cfg.stage, cfg.data.train.pairs, cfg.trainer.epochs, cfg.model.cuvo.variant) == (2, pairs, 100, "full")
            assert (cfg.optim.lr, cfg.trainer.batch_size, cfg.optim.milestones) == (1e-5, 32, [30, 50])
            expect = dict(t.split("=") for t in stage2_augmentation.ROWS[row])
            assert cfg.augment.strategy == expect["augment.strategy"]
            assert cfg.augment.loss_mode == expect.get("augment.loss_mode", "analogous")
    assert load_config("table9/full_27k").augment.strategy == "full"
    assert load_config("table9/full_27k").augment.loss_mode == "analogous"


def test_table8_presets_are_the_rows_of_the_stage1_experiment():
    for row in stage1_augmentation.TABLE8_ROWS:
        cfg = load_config(f"table8/{row}_90k")
        expect = dict(t.split("=") for t in stage1_augmentation.ROWS[row])
        assert (cfg.stage, cfg.data.train.pairs, cfg.trainer.epochs) == (1, 90000, 200)
        assert cfg.augment.strategy == expect["augment.strategy"]


def test_generated_presets_are_in_sync_with_the_rows(tmp_path):
    assert table_presets.differences(PRESETS_DIR) == []
    # the check notices an edited row: copy the presets, change one file, check again
    copy = tmp_path / "configs"
    shutil.copytree(PRESETS_DIR, copy)
    target = copy / "table9" / "hmirror_27k.yaml"
    target.write_text(target.read_text().replace("pairs: 27000", "pairs: 2700"))
    (copy / "table9" / "old_27k.yaml").write_text(table_presets.GENERATED_MARK + "\nname: old\n")
    assert sorted(table_presets.differences(copy)) == ["table9/hmirror_27k.yaml: differs from its rows",
                                                       "table9/old_27k.yaml: stale (no row makes it)"]
    table_presets.write(copy)
    assert table_presets.differences(copy) == [] and not (copy / "table9" / "old_27k.yaml").exists()


def _settings_table() -> list[list[str]]:
    text = (REPO / "docs" / "training.md").read_text()
    block = text.split("<!-- settings-table -->")[1]
    rows = [line for line in block.strip().splitlines() if line.startswith("|")]
    assert rows[0].replace(" ", "") == "|setting|paper|paperpreset|ourpreset|why|"
    return [[c.strip() for c in r.strip("|").split("|")] for r in rows[2:]]


def _literal(cell: str):
    import yaml

    return yaml.safe_load(cell.strip().strip("`"))


def test_the_settings_table_of_docs_training_matches_the_files():
    rows = _settings_table()
    keys = set()
    for setting, _paper, paper_value, ours_value, why in rows:
        m = re.fullmatch(r"`([a-z_.]+)` \(stage ([12])\)", setting)
        assert m, setting
        key, stage = m.group(1), m.group(2)
        keys.add(key)
        paper, ours = load_config(f"stage{stage}"), load_config(f"exact/stage{stage}")
        got_paper, got_ours = _get(paper, key), _get(ours, key)
        if isinstance(got_paper, tuple):
            got_paper, got_ours = list(got_paper), list(got_ours)
        assert _literal(paper_value) == got_paper, (setting, paper_value, got_paper)
        assert _literal(ours_value) == got_ours, (setting, ours_value, got_ours)
        assert why
    assert set(OURS) <= keys  # every setting where ours differs is in the table


def test_preset_names_resolve_and_unknown_names_suggest():
    assert resolve_preset("stage1") == PRESETS_DIR / "stage1.yaml"
    assert resolve_preset("configs/exact/table9/full_27k.yaml").resolve() == PRESETS_DIR / "exact/table9/full_27k.yaml"
    assert resolve_preset("exact/table9/full_27k.yaml") == PRESETS_DIR / "exact/table9/full_27k.yaml"
    with pytest.raises(ConfigError, match="did you mean stage1"):
        resolve_preset("stage11")


def test_list_presets_pairs_paper_and_ours(capsys):
    from cuvo.cli.main import main

    pairs = {p: o for p, o, _ in list_presets() if p and o}
    assert pairs["stage1"] == "exact/stage1" and pairs["table9/full_270k"] == "exact/table9/full_270k"
    assert len(pairs) == len(PAPER_TRAINED)
    assert main(["train", "--list-presets"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("table9/full_270k "))
    assert line.split()[:2] == ["table9/full_270k", "exact/table9/full_270k"]
    assert "smoke/stage1" in out


@pytest.mark.slow
def test_wheel_outside_the_repository_lists_and_opens_presets(tmp_path):
    """`pip install .` (no -e) -> run from elsewhere: --list-presets and --config NAME work (~20 s)."""
    src = tmp_path / "src_tree"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    shutil.copytree(REPO / "src", src / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(src)], check=True, cwd=tmp_path)
    away = tmp_path / "elsewhere"
    away.mkdir()
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-m", "cuvo", "train", "--list-presets"], cwd=away, env=env,
                         capture_output=True, text=True, check=True).stdout
    assert str(target / "cuvo" / "configs") in out and "exact/table9/full_27k" in out
    printed = subprocess.run([sys.executable, "-m", "cuvo", "train", "--config", "exact/table9/full_27k",
                              "--print-config"], cwd=away, env=env, capture_output=True, text=True, check=True).stdout
    assert "pairs: 27000" in printed and "reversal_mode: exact" in printed


def test_readme_reproducing_the_paper_names_real_presets():
    from cuvo.report.presets import PRESETS

    text = (REPO / "README.md").read_text()
    section = text.split("## Reproducing the paper")[1].split("\n## ")[0]
    configs = re.findall(r"--config (\S+)", section)
    assert {"stage1", "stage2", "exact/stage1"} <= set(configs)
    for name in configs:
        assert resolve_preset(name).is_file(), name
    tables = set(re.findall(r"cuvo run --preset (table\d)", section))
    assert tables == set(PRESETS)
    assert "cuvo report tables --preset table1" in section
