"""TartanVO pose network (VOFlowRes) against the official reference vectors, and its strict, safe loader."""

from __future__ import annotations

import math
import pickle

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.pose.tartanvo import TartanVOPoseNet
from cuvo.weights import load_tartanvo_posenet
from cuvo.weights.safe_load import WeightsError

TOL = 1e-5  # CPU float32, same op order as the official module


@pytest.fixture(scope="module")
def ref(shared_dir):
    return torch.load(shared_dir / "reference" / "tartanvo_posenet_ref.pt", weights_only=True)


def scaled_state_dict(ref) -> dict:
    """The reference's `variant` weights: weights × sqrt(6) (× 0.3 more in `.conv2.`), biases × 0.3."""
    v = ref["variant"]
    out = {}
    for key, value in ref["state_dict"].items():
        if key.endswith("weight"):
            out[key] = value * (v["weight_scale"] * (v["conv2_extra"] if ".conv2." in key else 1.0))
        else:
            assert key.endswith("bias")
            out[key] = value * v["bias_scale"]
    return out


def test_rule_constants_are_the_documented_ones(ref):
    assert ref["variant"]["weight_scale"] == pytest.approx(math.sqrt(6))
    assert ref["variant"]["conv2_extra"] == 0.3 and ref["variant"]["bias_scale"] == 0.3


def test_names_shapes_and_count_match_the_official_module(shared_dir):
    net = TartanVOPoseNet()
    lines = (shared_dir / "reference" / "tartanvo_posenet_keys.txt").read_text().split("\n")
    official = [ln.split() for ln in lines if ln.strip()]
    ours = [(k, "x".join(str(d) for d in v.shape)) for k, v in net.state_dict().items()]
    assert ours == [(k, s) for k, s in official]
    assert sum(p.numel() for p in net.parameters()) == 15_135_142


def test_default_weights_reproduce_output_and_stages(ref):
    net = load_tartanvo_posenet(ref["state_dict"])
    assert not net.training
    with torch.no_grad():
        out = net(ref["input"])
        stages = net.stage_outputs(ref["input"])
    assert out.shape == (2, 6)
    assert (out - ref["output"]).abs().max() <= TOL
    for name, expected in ref["activations"].items():
        assert stages[name].shape == expected.shape
        assert (stages[name] - expected).abs().max() <= TOL * max(1.0, expected.abs().max().item()), name


def test_scaled_weights_reproduce_the_discriminative_variant(ref):
    net = load_tartanvo_posenet(scaled_state_dict(ref))
    with torch.no_grad():
        out = net(ref["input"])
        stages = net.stage_outputs(ref["input"])
    expected = ref["variant"]["output"]
    assert (out - expected).abs().max() <= TOL
    # the check can fail: the two batch items differ by O(1), so e.g. swapping the flow channels breaks it
    assert (expected[0] - expected[1]).abs().max() > 0.3
    with torch.no_grad():
        swapped = net(ref["input"][:, [1, 0, 2, 3]])
    assert (swapped - expected).abs().max() > 1e-2
    for name, act in ref["variant"]["activations"].items():
        assert (stages[name] - act).abs().max() <= TOL * max(1.0, act.abs().max().item()), name


def test_official_1914_pickle_with_prefix_and_pwcnet_entries(ref, tmp_path):
    """`tartanvo_1914.pkl` holds the whole VONet, saved from DataParallel: `module.flowNet.*` (PWC-Net) and
    `module.flowPoseNet.*`."""
    sd = scaled_state_dict(ref)
    vonet = {"module.flowNet.conv1a.0.weight": torch.randn(16, 3, 3, 3),
             "module.flowNet.conv1a.0.bias": torch.zeros(16)}
    vonet.update({f"module.flowPoseNet.{k}": v for k, v in sd.items()})
    path = tmp_path / "tartanvo_1914.pkl"
    torch.save(vonet, path)
    net = load_tartanvo_posenet(path)
    with torch.no_grad():
        assert (net(ref["input"]) - ref["variant"]["output"]).abs().max() <= TOL
    # the non-DataParallel prefix and a str path work too
    torch.save({f"flowPoseNet.{k}": v for k, v in sd.items()}, tmp_path / "plain.pkl")
    net2 = load_tartanvo_posenet(str(tmp_path / "plain.pkl"))
    assert torch.equal(net2.voflow_rot[2].bias, sd["voflow_rot.2.bias"])


def test_loading_is_strict(ref):
    sd = dict(ref["state_dict"])
    del sd["layer3.2.conv2.bias"]
    with pytest.raises(WeightsError, match=r"1 missing keys: layer3\.2\.conv2\.bias"):
        load_tartanvo_posenet(sd)
    sd = dict(ref["state_dict"], **{"layer6.0.conv1.0.weight": torch.zeros(1)})
    with pytest.raises(WeightsError, match="unexpected keys: layer6"):
        load_tartanvo_posenet(sd)
    sd = dict(ref["state_dict"], **{"voflow_trans.2.weight": torch.zeros(6, 32)})
    with pytest.raises(WeightsError, match="shape mismatches: voflow_trans.2.weight"):
        load_tartanvo_posenet(sd)
    with pytest.raises(WeightsError, match="no TartanVO pose-network entries"):
        load_tartanvo_posenet({"flowNet.conv1a.0.weight": torch.zeros(1)})
    two = {f"a.{k}": v for k, v in ref["state_dict"].items()} | {f"b.{k}": v for k, v in ref["state_dict"].items()}
    with pytest.raises(WeightsError, match="several pose networks"):
        load_tartanvo_posenet(two)


class _Payload:
    def __reduce__(self):
        return (print, ("this pickle runs code",))


def test_code_carrying_pickle_is_refused(tmp_path):
    path = tmp_path / "evil.pkl"
    with open(path, "wb") as handle:
        pickle.dump({"firstconv.0.0.weight": _Payload()}, handle, protocol=2)
    with pytest.raises(WeightsError, match="refused"):
        load_tartanvo_posenet(path)
    with pytest.raises(WeightsError, match="not found"):
        load_tartanvo_posenet(tmp_path / "missing.pkl")


def test_input_checks():
    net = TartanVOPoseNet().eval()
    with pytest.raises(UserError, match=r"\(B,4,H,W\)"):
        net(torch.zeros(1, 3, 112, 160))
    with pytest.raises(UserError, match="65..128 pixels high and 129..192 wide"):
        net(torch.zeros(1, 4, 112, 224))
    with pytest.raises(UserError, match="65..128"):
        net(torch.zeros(1, 4, 56, 160))
    with torch.no_grad():  # other sizes that reach the 2x3 grid are accepted, like the official module
        assert net(torch.zeros(1, 4, 128, 192)).shape == (1, 6)
