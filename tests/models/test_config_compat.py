"""Configs and checkpoints written by earlier code still load, to the same config.

The fixtures were written by the code of format 1 (`cuvo.weights.config_json.CHECKPOINT_FORMAT = "cuvo.model"`,
training config `schema_version: 1`): `cuvo_config_format1.json` is the `cuvo_config` metadata of a CUVO
checkpoint (every field stored, the pose switches too), `train_config_schema1_stage2.yaml` the `config.yaml`
of a stage-2 run (switches and `model.stage2_size` left out, as `dump_yaml` writes it).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from cuvo.errors import UserError
from cuvo.models.cuvo import CUVO, CUVOConfig
from cuvo.models.pose.config import PoseNetConfig
from cuvo.train.config import ConfigError, config_from_yaml_text, dump_yaml
from cuvo.weights.checkpoint import load_cuvo
from cuvo.weights.config_json import CHECKPOINT_FORMAT, config_from_dict

FIXTURES = Path(__file__).parent / "fixtures"

EXPECTED = CUVOConfig(variant="context", flow_iters=2, image_size=(224, 320),
                      pose=PoseNetConfig.for_variant("context", width_multiplier=0.25,
                                                     decoder_channels=(16, 16, 8, 8, 8)))


def test_checkpoint_config_of_format1_loads():
    stored = json.loads((FIXTURES / "cuvo_config_format1.json").read_text())
    assert config_from_dict(stored) == EXPECTED
    assert CUVOConfig.from_dict(stored) == EXPECTED
    assert EXPECTED.pose.stage_channels == (16, 32, 32, 64, 64) and EXPECTED.pose.variant == "context"


def test_checkpoint_file_of_format1_loads(tmp_path):
    torch.manual_seed(0)
    model = CUVO(EXPECTED)
    state = {k: v.contiguous() for k, v in model.state_dict().items()}
    aliases = {k for k in state if ".downsample.1." in k}  # stored once under bn3.*, refilled at load
    save_file({k: v for k, v in state.items() if k not in aliases}, str(tmp_path / "m.safetensors"),
              metadata={"format": CHECKPOINT_FORMAT, "network_size": "[224, 320]",
                        "cuvo_config": (FIXTURES / "cuvo_config_format1.json").read_text()})
    loaded = load_cuvo(tmp_path / "m.safetensors")
    assert loaded.config == EXPECTED
    assert loaded.weights_record.network_size == (224, 320)
    for name, value in loaded.state_dict().items():
        assert torch.equal(value, state[name]), name


def test_training_config_of_schema1_loads_and_saves_the_same():
    text = (FIXTURES / "train_config_schema1_stage2.yaml").read_text()
    cfg = config_from_yaml_text(text, where="fixture")
    cuvo = cfg.model.cuvo
    assert (cuvo.variant, cuvo.image_size, cuvo.pose.variant) == ("uncertainty", (224, 320), "uncertainty")
    assert (cuvo.pose.use_context, cuvo.pose.use_uncertainty) == (False, True)
    assert cuvo.pose.stage_channels == (16, 32, 32, 64, 64) and cuvo.pose.firstconv_channels == 8
    assert tuple(cfg.model.stage2_size) == (224, 320)
    assert dump_yaml(cfg) == text


def test_training_checkpoint_folder_loads_with_its_config(tmp_path):
    text = (FIXTURES / "train_config_schema1_stage2.yaml").read_text()
    cuvo = config_from_yaml_text(text).model.cuvo
    torch.manual_seed(1)
    model = CUVO(cuvo)
    step = tmp_path / "run" / "checkpoints" / "step-00000007"
    step.mkdir(parents=True)
    save_file({k: v.contiguous() for k, v in model.state_dict().items() if ".downsample.1." not in k},
              str(step / "model.safetensors"))
    (step / "config.yaml").write_text(text)
    loaded = load_cuvo(tmp_path / "run")
    assert loaded.config == cuvo
    assert loaded.weights_record.network_size == (224, 320)
    for name, value in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], value), name


def test_bundled_model_loads():
    model = load_cuvo("cuvo_synthetic")
    assert (model.config.variant, model.config.flow_variant, model.config.image_size) == ("full", "S", (112, 160))
    assert model.config.pose == PoseNetConfig.for_variant("full", **{
        k: getattr(model.config.pose, k) for k in ("firstconv_channels", "stage_channels", "decoder_channels",
                                                   "stage_blocks")})


def test_derived_values_are_computed_not_stored():
    text = (FIXTURES / "train_config_schema1_stage2.yaml").read_text()
    cfg = config_from_yaml_text(text)
    saved = cfg.to_dict()["model"]
    assert "stage2_size" not in saved and cfg.model.stage2_size == (224, 320)
    # older configs that stored model.stage2_size still load, and a disagreeing one is refused
    legacy = text.replace("  flow_weights: null\n", "  flow_weights: null\n  stage2_size: [224, 320]\n")
    assert legacy != text and config_from_yaml_text(legacy) == cfg
    with pytest.raises(ConfigError, match=r"model.stage2_size \[448, 640\] differs from model.cuvo.image_size"):
        config_from_yaml_text(legacy.replace("stage2_size: [224, 320]", "stage2_size: [448, 640]"), "old.yaml")
    # the +C/+U switches follow model.cuvo.variant: an override of the saved config just works
    changed = config_from_yaml_text(text.replace("variant: uncertainty", "variant: full"))
    assert (changed.model.cuvo.pose.use_context, changed.model.cuvo.pose.use_uncertainty) == (True, True)
    with pytest.raises(UserError, match="pose config is the 'baseline' variant but the model is 'full'"):
        CUVOConfig(variant="full", pose=PoseNetConfig.for_variant("baseline"))
