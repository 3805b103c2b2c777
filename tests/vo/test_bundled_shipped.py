"""The bundled model that ships in the package: present, registered, hash-checked, of the documented
architecture, with a model card that names the file's sha256."""

from __future__ import annotations

import hashlib
import shutil

import pytest

from cuvo.weights.bundled import REGISTRY, bundled_path, is_bundled_available, model_card_path
from cuvo.weights.checkpoint import load_cuvo
from cuvo.weights.safe_load import WeightsError


def test_the_bundled_file_is_installed_and_matches_its_registered_hash():
    entry = REGISTRY["cuvo_synthetic"]
    path = bundled_path("cuvo_synthetic")
    assert is_bundled_available("cuvo_synthetic") and entry.sha256 is not None
    assert hashlib.sha256(path.read_bytes()).hexdigest() == entry.sha256
    assert path.stat().st_size <= 40e6  # the limit


def test_the_bundled_model_loads_as_documented():
    model = load_cuvo("cuvo_synthetic")
    assert model.config.image_size == (112, 160) and model.config.variant == "full"
    assert model.config.pose.use_context and model.config.pose.use_uncertainty
    assert model.config.flow_variant == "S"
    assert next(model.parameters()).dtype.is_floating_point and str(next(model.parameters()).dtype) == "torch.float32"
    assert model.weights_record.sha256 == REGISTRY["cuvo_synthetic"].sha256


def test_the_model_card_names_the_file_and_its_hash():
    card = model_card_path("cuvo_synthetic").read_text()
    assert REGISTRY["cuvo_synthetic"].sha256 in card
    for fact in ("configs/bundled/stage1_real.yaml", "stage2_real.yaml", "stage2_real_more.yaml",
                 "configs/bundled/stage1_full.yaml", "configs/bundled/stage1_turns.yaml",
                 "configs/bundled/stage2_full.yaml", "flow_pretrain", "real-validation",
                 "kitti_odom_06_clip", "tum_fr1_rpy_clip", "ATE", "Limits"):
        assert fact in card


def test_the_bundled_model_is_a_hugging_face_layout_folder():
    from cuvo.weights.config_json import is_pretrained_folder, read_config
    from cuvo.weights.pretrained import read_card

    folder = bundled_path("cuvo_synthetic").parent
    assert is_pretrained_folder(folder) and bundled_path("cuvo_synthetic").name == "model.safetensors"
    config, size, sha = read_config(folder)
    assert sha == REGISTRY["cuvo_synthetic"].sha256 and size == (112, 160)
    assert config == load_cuvo("cuvo_synthetic").config
    matter, body = read_card(model_card_path("cuvo_synthetic"))
    assert model_card_path("cuvo_synthetic") == folder / "README.md"
    assert matter["library_name"] == "cuvo" and matter["license"] == "mit" and "visual-odometry" in matter["tags"]
    assert matter["weights_sha256"] == REGISTRY["cuvo_synthetic"].sha256
    assert body.lstrip().startswith("# Model card")


def test_a_corrupted_copy_of_the_bundled_file_is_refused(tmp_path, monkeypatch):
    copy = tmp_path / REGISTRY["cuvo_synthetic"].filename
    copy.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(bundled_path("cuvo_synthetic"), copy)
    data = bytearray(copy.read_bytes())
    data[-1] ^= 0xFF
    copy.write_bytes(bytes(data))
    monkeypatch.setenv("CUVO_BUNDLED_DIR", str(tmp_path))
    with pytest.raises(WeightsError, match="sha256 mismatch"):
        load_cuvo("cuvo_synthetic")
