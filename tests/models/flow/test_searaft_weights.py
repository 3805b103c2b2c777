"""Loading SEA-RAFT weights from every supported source kind, strictly and without running pickled code."""

from __future__ import annotations

import pickle
from collections import OrderedDict
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from cuvo.models.flow import SEARAFT
from cuvo.weights import load_searaft
from cuvo.weights.safe_load import WeightsError
from cuvo.weights.searaft import alias_pairs, fill_aliases, save_searaft_checkpoint

MARKER_NAME = "pickled-code-ran.txt"


def write_marker(path):
    """Called only if a pickle's code were executed."""
    Path(path).write_text("the pickle ran code")
    return {}


class CodeCarrier:
    """Unpickling this calls `write_marker`: a stand-in for a malicious checkpoint."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (write_marker, (str(self.marker),))


pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def ref(shared_dir):
    return torch.load(shared_dir / "reference" / "searaft_S_ref.pt", weights_only=True)


@pytest.fixture(scope="module")
def official_state_dict(ref):
    """The perturbed official state dict (all 276 names, both aliases) as a `.pth` would hold it."""
    state_dict = OrderedDict(ref["state_dict"])
    state_dict.update(ref["perturbed"]["overrides"])
    return state_dict


def final_flow(model, ref):
    with torch.no_grad():
        return model(ref["image1"], ref["image2"], iters=2).flow


@pytest.fixture(scope="module")
def expected_flow(ref):
    return ref["perturbed"]["outputs"]["flow"][2]


def assert_matches_reference(model, ref, expected_flow):
    assert not model.training
    flow = final_flow(model, ref)
    tolerance = 1e-4 * max(1.0, float(expected_flow.abs().max()))
    assert float((flow - expected_flow).abs().max()) <= tolerance


def test_official_pth_with_both_alias_names(tmp_path, official_state_dict, ref, expected_flow):
    path = tmp_path / "Tartan-C-T-TSKH-spring540x960-S.pth"
    torch.save(official_state_dict, path)
    model = load_searaft(path, variant="S")
    assert_matches_reference(model, ref, expected_flow)


def test_hf_safetensors_without_downsample_aliases(tmp_path, official_state_dict, ref, expected_flow):
    hf = {k: v.clone().contiguous() for k, v in official_state_dict.items() if ".downsample.1." not in k}
    assert len(hf) == 256
    path = tmp_path / "model.safetensors"
    save_file(hf, str(path))
    model = load_searaft(str(path), variant="S")
    assert_matches_reference(model, ref, expected_flow)
    state = model.state_dict()
    for canonical, alias in alias_pairs(model):
        assert torch.equal(state[canonical], state[alias])


def test_module_prefixed_state_dict_file_and_mapping(tmp_path, official_state_dict, ref, expected_flow):
    prefixed = OrderedDict((f"module.{k}", v) for k, v in official_state_dict.items())
    path = tmp_path / "ddp.pth"
    torch.save({"model": prefixed}, path)
    assert_matches_reference(load_searaft(path), ref, expected_flow)
    assert_matches_reference(load_searaft(prefixed), ref, expected_flow)


def test_mapping_with_official_names(official_state_dict, ref, expected_flow):
    assert_matches_reference(load_searaft(dict(official_state_dict), variant="S"), ref, expected_flow)


def test_our_checkpoint_roundtrip_and_variant_from_metadata(tmp_path, official_state_dict, ref, expected_flow):
    model = SEARAFT("S")
    model.load_state_dict(official_state_dict)
    path = save_searaft_checkpoint(model, tmp_path / "flow.pt")
    assert not (tmp_path / "flow.pt.tmp").exists()
    assert_matches_reference(load_searaft(path), ref, expected_flow)
    assert_matches_reference(load_searaft(path, variant=None), ref, expected_flow)
    with pytest.raises(WeightsError, match=r"checkpoint holds SEA-RAFT-S, but variant='M' was requested"):
        load_searaft(path, variant="M")


def test_strict_loading_lists_missing_and_unexpected_keys(official_state_dict):
    broken = dict(official_state_dict)
    del broken["flow_head.2.bias"]
    broken["flow_head.3.weight"] = torch.zeros(1)
    with pytest.raises(WeightsError) as info:
        load_searaft(broken, variant="S")
    message = str(info.value)
    assert "weights do not fit the SEA-RAFT-S" in message
    assert "1 missing keys: flow_head.2.bias" in message
    assert "1 unexpected keys: flow_head.3.weight" in message
    assert "\n" not in message


def test_shape_mismatch_is_reported(official_state_dict):
    broken = dict(official_state_dict)
    broken["init_conv.bias"] = torch.zeros(255)
    with pytest.raises(WeightsError, match=r"1 shape mismatches: init_conv.bias: file \(255,\) vs model \(256,\)"):
        load_searaft(broken)


def test_wrong_variant_names_the_likely_one(official_state_dict):
    with pytest.raises(WeightsError, match=r"missing keys: .*the weights look like variant 'S'"):
        load_searaft(dict(official_state_dict), variant="M")


def test_differing_alias_tensors_are_refused(official_state_dict):
    broken = dict(official_state_dict)
    broken["fnet.layer2.0.downsample.1.weight"] = broken["fnet.layer2.0.bn3.weight"] + 1
    with pytest.raises(WeightsError, match="fnet.layer2.0.bn3.weight and fnet.layer2.0.downsample.1.weight"):
        load_searaft(broken)


def test_pickle_that_carries_code_is_refused(tmp_path, official_state_dict):
    marker = tmp_path / MARKER_NAME
    path = tmp_path / "evil.pth"
    with open(path, "wb") as handle:
        torch.save({"state_dict": dict(official_state_dict), "extra": CodeCarrier(marker)}, handle)
    with pytest.raises(WeightsError, match="refused to load"):
        load_searaft(path)
    assert not marker.exists()
    torch.load(path, weights_only=False)  # the unsafe path, to show the test file is a real threat
    assert marker.exists()


def test_plain_pickle_with_code_is_refused(tmp_path):
    marker = tmp_path / MARKER_NAME
    path = tmp_path / "legacy.pkl"
    path.write_bytes(pickle.dumps({"weights": CodeCarrier(marker)}, protocol=2))
    with pytest.raises(WeightsError):
        load_searaft(path)
    assert not marker.exists()


def test_missing_file_and_bad_source_type(tmp_path):
    with pytest.raises(WeightsError, match="weights file not found"):
        load_searaft(tmp_path / "nope.pth")
    with pytest.raises(Exception, match="source must be a path or a mapping"):
        load_searaft(12)


def test_fill_aliases_completes_either_name():
    model = SEARAFT("S")
    state = {k: v for k, v in model.state_dict().items() if ".bn3." not in k}
    filled = fill_aliases(state, model)
    assert set(filled) == set(model.state_dict())
