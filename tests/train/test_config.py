"""Training configs: schema, YAML round trip, overrides, errors that name the key and the file, presets."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from cuvo.train.config import (
    SCHEMA_VERSION,
    ConfigError,
    TrainConfig,
    config_from_yaml_text,
    dump_yaml,
    explain,
    load_config,
    save_config,
    undocumented_fields,
    view_weights,
)

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
PRESETS = sorted(CONFIGS.rglob("*.yaml"))


def test_every_field_has_a_docstring():
    assert undocumented_fields() == []


def test_defaults_round_trip_plain_yaml(tmp_path):
    cfg = TrainConfig()
    path = tmp_path / "c.yaml"
    save_config(cfg, path)
    text = path.read_text()
    assert "!!python" not in text  # no Python objects
    data = yaml.safe_load(text)
    assert data["schema_version"] == SCHEMA_VERSION and "extends" not in data
    assert load_config(path) == cfg


def test_overrides_apply_with_yaml_values():
    cfg = load_config(None, ["trainer.batch_size=32", "optim.lr=3e-4", "optim.milestones=[2, 4]",
                             "augment.strategy=full", "data.train.size=[112,160]", "trainer.max_steps=null",
                             "model.cuvo.variant=context"])
    assert cfg.trainer.batch_size == 32 and cfg.optim.lr == pytest.approx(3e-4)
    assert cfg.optim.milestones == [2, 4] and cfg.data.train.size == (112, 160)
    assert cfg.trainer.max_steps is None
    assert cfg.model.cuvo.variant == "context" and cfg.model.cuvo.pose.use_context
    assert not cfg.model.cuvo.pose.use_uncertainty
    assert view_weights(cfg.augment) == (1.0, 1.0, 1.0, 1.0)
    cfg = load_config(None, ["augment.strategy=full", "augment.weights={original: 2, rotation: 0.5, vmirror: 3}"])
    assert view_weights(cfg.augment) == (2.0, 1.0, 1.0, 0.5)


def test_variant_override_of_a_saved_config():
    saved = dump_yaml(load_config(None, ["stage=2"]))
    cfg = config_from_yaml_text(saved)
    assert cfg.model.cuvo.variant == "full"
    from cuvo.train.config import config_from_dict

    cfg2 = config_from_dict(yaml.safe_load(saved), "saved", ["model.cuvo.variant=baseline"])
    assert cfg2.model.cuvo.pose.variant == "baseline"


@pytest.mark.parametrize("override, message", [
    ("trainer.bach_size=3", "unknown key 'trainer.bach_size'.*did you mean 'trainer.batch_size'"),
    ("trainer.batch_size=abc", "trainer.batch_size: expected an integer, got 'abc'"),
    ("trainer.batch_size=2.5", "trainer.batch_size: expected an integer"),
    ("augment.strategy=fulll", "augment.strategy: expected one of .*did you mean 'full'"),
    ("trainer.tensorboard=3", "trainer.tensorboard: expected true or false"),
    ("data.train.size=[1,2,3]", r"data.train.size: expected list of 2"),
    ("trainer.batch_size", "not key=value"),
    ("optim.lr.x=1", "'optim.lr' is a value, not a section"),
    ("augment.weights={mirror: 2}", "augment.weights: unknown view 'mirror'"),
    ("augment.weights=[1, 2]", "augment.weights: expected mapping of number"),
])
def test_override_errors_name_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        load_config(None, [override])


def test_file_errors_name_the_file_and_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("trainer:\n  epochs: 3\n  learning_rate: 0.1\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: unknown key 'trainer.learning_rate'"):
        load_config(bad)
    bad.write_text("optim:\n  betas: [0.9]\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: optim.betas: expected list of 2"):
        load_config(bad)
    bad.write_text("schema_version: 7\n")
    with pytest.raises(ConfigError, match="schema 1"):
        load_config(bad)
    bad.write_text("a: [1,\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.yaml")
    bad.write_text("model:\n  cuvo:\n    variant: huge\n")
    with pytest.raises(ConfigError, match="model.cuvo.variant: expected one of 'baseline', 'context', 'uncertainty', 'full', got 'huge'"):
        load_config(bad)


def test_extends_merges_key_by_key_and_detects_loops(tmp_path):
    (tmp_path / "base.yaml").write_text("trainer: {epochs: 5, batch_size: 8}\noptim: {lr: 0.01}\n")
    (tmp_path / "child.yaml").write_text("extends: base.yaml\ntrainer: {batch_size: 4}\n")
    cfg = load_config(tmp_path / "child.yaml")
    assert (cfg.trainer.epochs, cfg.trainer.batch_size, cfg.optim.lr) == (5, 4, 0.01)
    (tmp_path / "a.yaml").write_text("extends: b.yaml\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\n")
    with pytest.raises(ConfigError, match="loop"):
        load_config(tmp_path / "a.yaml")


def test_explain_documents_fields():
    text = explain()
    assert "# Global batch size" in text and "batch_size: 200" in text


@pytest.mark.parametrize("path", PRESETS, ids=[str(p.relative_to(CONFIGS)) for p in PRESETS])
def test_presets_load_and_round_trip(path):
    cfg = load_config(path)
    assert config_from_yaml_text(dump_yaml(cfg)) == cfg
    assert cfg.description


def test_paper_hyperparameters():
    s1, s2 = load_config(CONFIGS / "stage1.yaml"), load_config(CONFIGS / "stage2.yaml")
    assert (s1.trainer.epochs, s1.trainer.batch_size, s1.optim.lr) == (200, 200, 1e-4)
    assert (s1.optim.milestones, s1.optim.gamma, s1.optim.betas) == ([60, 100], 0.2, (0.9, 0.999))
    assert (s2.trainer.epochs, s2.trainer.batch_size, s2.optim.lr) == (100, 32, 1e-5)
    assert s2.optim.milestones == [30, 50] and s2.optim.gamma == 0.2
    assert s1.model.network_size == (448, 640) and s1.data.train.size == (448, 640)
    assert s2.model.cuvo.variant == "full" and s2.init.checkpoint


def test_experiment_presets_cover_the_tables():
    rows = ["none", "reversal", "hmirror", "vmirror", "rotation", "analogy", "analogy_loss"]
    for row in rows:
        for size, pairs in (("27k", 27000), ("90k", 90000), ("270k", 270000)):
            cfg = load_config(CONFIGS / "table8" / f"{row}_{size}.yaml")
            assert cfg.stage == 1 and cfg.data.train.pairs == pairs
    assert load_config(CONFIGS / "table8/analogy_loss_27k.yaml").augment.loss_mode == "analogous"
    assert load_config(CONFIGS / "table8/analogy_27k.yaml").augment.loss_mode == "separate"
    for variant in ("baseline", "context", "uncertainty", "full"):
        assert load_config(CONFIGS / "table6" / f"{variant}.yaml").model.cuvo.variant == variant
    assert load_config(CONFIGS / "table7/single_stage.yaml").init.checkpoint is None
    assert load_config(CONFIGS / "table7/two_stage.yaml").init.checkpoint


def test_a_bare_off_reads_as_the_choice_off():
    # YAML 1.1 turns a bare `off` into False: a Literal field with an "off" choice (and no "on") takes it back
    from cuvo.train.config import load_config

    cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / "smoke" / "stage1.yaml",
                      ["trainer.amp=off", "trainer.progress=off"])
    assert cfg.trainer.amp == "off" and cfg.trainer.progress == "off"
