"""Bundled-weights registry (sha256 check) and CUVO checkpoints (safetensors + config metadata)."""

import hashlib

import pytest
import torch

from cuvo.weights import bundled
from cuvo.weights.bundled import BundledWeights
from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint
from cuvo.weights.safe_load import WeightsError

pytestmark = pytest.mark.usefixtures("one_thread")




@pytest.fixture(scope="module")
def random_model():
    return load_cuvo("random", seed=1)


@pytest.fixture(scope="module")
def checkpoint(random_model, tmp_path_factory):
    return save_cuvo_checkpoint(random_model, tmp_path_factory.mktemp("ckpt") / "cuvo.safetensors")


def _same_weights(a, b):
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_random_is_seeded(random_model):
    assert _same_weights(random_model, load_cuvo("random", seed=1))
    assert not _same_weights(random_model, load_cuvo("random", seed=2))
    assert not random_model.training


def test_checkpoint_round_trip_keeps_weights_and_config(random_model, checkpoint):
    from cuvo.models.cuvo import CUVOConfig

    loaded = load_cuvo(checkpoint)
    assert _same_weights(random_model, loaded)
    assert loaded.config == random_model.config
    assert loaded.weights_record.sha256 == hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    baseline = load_cuvo("random", config=CUVOConfig(variant="baseline"))
    path = save_cuvo_checkpoint(baseline, checkpoint.with_name("baseline.safetensors"))
    assert load_cuvo(path).config.variant == "baseline"


def test_expected_sha256_and_sidecar(checkpoint):
    good = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    load_cuvo(checkpoint, expected_sha256=good.upper())
    with pytest.raises(WeightsError, match="sha256 mismatch"):
        load_cuvo(checkpoint, expected_sha256="0" * 64)
    sidecar = checkpoint.with_name(checkpoint.name + ".sha256")
    sidecar.write_text("f" * 64 + "  cuvo.safetensors\n")
    try:
        with pytest.raises(WeightsError, match="sha256 mismatch"):
            load_cuvo(checkpoint)
    finally:
        sidecar.unlink()


def test_bundled_registry_checks_presence_and_hash(tmp_path, monkeypatch, checkpoint):
    monkeypatch.setenv("CUVO_BUNDLED_DIR", str(tmp_path))
    entry = BundledWeights("cuvo_synthetic", "cuvo_synthetic.safetensors", sha256="ab" * 32)
    monkeypatch.setitem(bundled.REGISTRY, "cuvo_synthetic", entry)
    assert not bundled.is_bundled_available()
    with pytest.raises(WeightsError, match="not installed"):
        load_cuvo("cuvo_synthetic")
    (tmp_path / "cuvo_synthetic.safetensors").write_bytes(checkpoint.read_bytes())
    with pytest.raises(WeightsError, match="sha256 mismatch"):
        load_cuvo("cuvo_synthetic")
    good = hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    monkeypatch.setitem(bundled.REGISTRY, "cuvo_synthetic", BundledWeights("cuvo_synthetic", entry.filename, good))
    assert bundled.is_bundled_available()
    assert load_cuvo("cuvo_synthetic").weights_record.sha256 == good
    assert bundled.model_card_path() == tmp_path / "README.md"  # beside the weights file
    monkeypatch.setitem(bundled.REGISTRY, "cuvo_synthetic", BundledWeights("cuvo_synthetic", entry.filename, None))
    with pytest.raises(WeightsError, match="no sha256 registered"):
        load_cuvo("cuvo_synthetic")


def test_pose_only_checkpoint_needs_flow_weights(random_model, tmp_path):
    from safetensors.torch import save_file

    path = save_cuvo_checkpoint(random_model, tmp_path / "pose.safetensors", include_flow=False)
    with pytest.raises(WeightsError, match="--flow-weights"):
        load_cuvo(path)
    official = tmp_path / "searaft.pth"  # an official-style flat state dict (with the downsample aliases)
    torch.save(random_model.flow_net.state_dict(), official)
    loaded = load_cuvo(path, flow_weights=official)
    assert _same_weights(random_model, loaded)
    assert loaded.weights_record.flow_weights.source == str(official)
    bad = tmp_path / "bad.safetensors"
    save_file({"something.weight": torch.zeros(2)}, str(bad))
    with pytest.raises(WeightsError, match="not a CUVO checkpoint"):
        load_cuvo(bad)


def test_missing_file_and_unknown_name():
    with pytest.raises(WeightsError, match="not found"):
        load_cuvo("/nonexistent/cuvo.safetensors")
    with pytest.raises(WeightsError, match="bundled weights: cuvo_synthetic"):
        load_cuvo("cuvo_tartanair")
