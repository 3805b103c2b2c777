"""Hugging Face layout (`cuvo.weights.pretrained`): save -> load round trip with the same numbers, config.json
first, sha256 checked, model card front matter, byte-for-byte conversion, the hub path (mocked: no network)."""

from __future__ import annotations

import hashlib
import json
import sys
import types

import pytest
import torch

import cuvo
from cuvo.errors import UserError
from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint
from cuvo.weights.config_json import is_pretrained_folder, read_config
from cuvo.weights.pretrained import convert_checkpoint, read_card, resolve_pretrained, save_pretrained
from cuvo.weights.safe_load import WeightsError


@pytest.fixture(scope="module")
def baseline():
    from cuvo.models.cuvo import CUVOConfig
    from cuvo.models.pose.config import PoseNetConfig

    config = CUVOConfig(variant="baseline", image_size=(112, 160),
                        pose=PoseNetConfig.for_variant("baseline", width_multiplier=0.25))
    return load_cuvo("random", config=config, seed=3)


def _same(a, b) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_save_pretrained_round_trip(baseline, tmp_path):
    folder = save_pretrained(baseline, tmp_path / "my_model", card_text="# my model\n\nTrained on nothing.\n")
    assert is_pretrained_folder(folder)
    assert sorted(p.name for p in folder.iterdir()) == ["README.md", "config.json", "model.safetensors"]
    record = json.loads((folder / "config.json").read_text())
    assert record["model_type"] == "cuvo" and record["network_size"] == [112, 160]
    assert record["weights_sha256"] == hashlib.sha256((folder / "model.safetensors").read_bytes()).hexdigest()
    matter, body = read_card(folder / "README.md")
    assert matter["library_name"] == "cuvo" and matter["model_name"] == "my_model" and matter["cuvo_variant"] == "baseline"
    assert body.startswith("# my model")
    for loaded in (load_cuvo(folder), cuvo.VO.from_pretrained(folder).model, cuvo.VO(str(folder)).model):
        assert _same(baseline, loaded) and loaded.config == baseline.config
        assert loaded.weights_record.network_size == (112, 160)
    with pytest.raises(UserError, match="already holds"):
        save_pretrained(baseline, folder)


def test_config_json_is_read_first_and_the_hash_is_checked(baseline, tmp_path):
    folder = tmp_path / "m"
    folder.mkdir()
    # weights without configuration metadata: only config.json says what the model is
    from safetensors.torch import load_file, save_file

    plain = save_cuvo_checkpoint(baseline, tmp_path / "plain.safetensors")
    save_file(load_file(str(plain)), str(folder / "model.safetensors"))
    sha = hashlib.sha256((folder / "model.safetensors").read_bytes()).hexdigest()
    from cuvo.weights.config_json import config_record

    (folder / "config.json").write_text(json.dumps(config_record(baseline.config, (112, 160), sha)))
    assert load_cuvo(folder).config == baseline.config  # the keys alone would give width 1.0, not 0.25
    (folder / "config.json").write_text(json.dumps(config_record(baseline.config, (112, 160), "0" * 64)))
    with pytest.raises(WeightsError, match="sha256 mismatch"):
        load_cuvo(folder)
    (folder / "config.json").write_text('{"model_type": "cuvo"')
    with pytest.raises(WeightsError, match="config.json: not valid JSON"):
        read_config(folder)
    (folder / "config.json").write_text('{"model_type": "bert"}')
    with pytest.raises(WeightsError, match="model_type must be 'cuvo'"):
        read_config(folder)


def test_convert_checkpoint_keeps_the_bytes(baseline, tmp_path):
    checkpoint = save_cuvo_checkpoint(baseline, tmp_path / "best.safetensors")
    folder = convert_checkpoint(checkpoint, tmp_path / "hf", card_text="text")
    assert (folder / "model.safetensors").read_bytes() == checkpoint.read_bytes()
    assert read_config(folder)[2] == hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    assert _same(load_cuvo(folder), baseline)


def test_build_bundled_writes_the_layout_from_any_checkpoint(baseline, tmp_path, capsys):
    from cuvo.weights.build_bundled import main

    checkpoint = save_cuvo_checkpoint(baseline, tmp_path / "stage2.safetensors")
    card = tmp_path / "card.md"
    card.write_text("# Model card: new model\n")
    assert main(["--checkpoint", str(checkpoint), "--card", str(card), "--out", str(tmp_path / "bundled" / "x")]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["sha256"] == hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    assert read_card(tmp_path / "bundled" / "x" / "README.md")[1].startswith("# Model card: new model")


def test_card_without_front_matter_is_refused(tmp_path):
    card = tmp_path / "README.md"
    card.write_text("# just text\n")
    with pytest.raises(WeightsError, match="no YAML front matter"):
        read_card(card)


def test_hub_path_only_when_asked_and_installed(baseline, tmp_path, monkeypatch):
    folder = save_pretrained(baseline, tmp_path / "snapshot")
    assert resolve_pretrained("user/cuvo-model") == "user/cuvo-model"  # no hub unless asked
    monkeypatch.setitem(sys.modules, "huggingface_hub", None)  # not installed
    with pytest.raises(UserError, match="needs the huggingface_hub package"):
        cuvo.VO.from_pretrained("user/cuvo-model", hub=True)
    calls = []

    def snapshot_download(repo_id, revision=None, allow_patterns=None, cache_dir=None):
        calls.append((repo_id, revision, tuple(allow_patterns)))
        return str(folder)

    monkeypatch.setitem(sys.modules, "huggingface_hub", types.SimpleNamespace(snapshot_download=snapshot_download))
    vo = cuvo.VO.from_pretrained("user/cuvo-model", hub=True, revision="v1")
    assert calls == [("user/cuvo-model", "v1", ("model.safetensors", "config.json", "README.md"))]
    assert _same(vo.model, baseline)

    def failing(**kwargs):
        raise OSError("network is unreachable")

    monkeypatch.setitem(sys.modules, "huggingface_hub", types.SimpleNamespace(snapshot_download=failing))
    with pytest.raises(UserError, match="Hugging Face Hub user/x: OSError: network is unreachable"):
        cuvo.VO.from_pretrained("user/x", hub=True)
