"""SEA-RAFT against the official reference vectors (`shared/reference/searaft_S_ref.pt`, official code @ f41d0a7).

Tolerance (README of the vectors): max|ours - ref| <= 1e-4 * max(1, max|ref|) in float32 on CPU. The outputs
are checked with the plain modules and through the inference engine (`accelerate`), the intermediates
(forward hooks on the submodules) with the plain modules.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.flow import SEARAFT, mol_uncertainty
from cuvo.models.flow.accelerate import accelerate
from cuvo.models.flow.config import config_from_official_args
from cuvo.models.flow.corr import CorrelationPyramid, bilinear_sample


def assert_close_to_ref(ours: torch.Tensor, ref: torch.Tensor, what: str) -> None:
    assert ours.shape == ref.shape, f"{what}: shape {tuple(ours.shape)} vs {tuple(ref.shape)}"
    tolerance = 1e-4 * max(1.0, float(ref.abs().max()))
    error = float((ours - ref).abs().max())
    assert error <= tolerance, f"{what}: max abs error {error:.3g} > {tolerance:.3g}"


def read_key_list(shared_dir: Path, name: str) -> list[tuple[str, tuple[int, ...]]]:
    entries = []
    for line in (shared_dir / "reference" / name).read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        key, shape = line.split()
        dims = shape.strip("()")
        entries.append((key, tuple(int(d) for d in dims.split(",")) if dims else ()))
    return entries


pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def ref(shared_dir):
    return torch.load(shared_dir / "reference" / "searaft_S_ref.pt", weights_only=True)


def model_from(ref, perturbed: bool) -> SEARAFT:
    state_dict = dict(ref["state_dict"])
    if perturbed:
        state_dict.update(ref["perturbed"]["overrides"])
    model = SEARAFT(config_from_official_args(ref["config"]))
    model.load_state_dict(state_dict, strict=True)
    return model.eval()


ENGINE = pytest.mark.parametrize("accelerated", [False, True], ids=["plain", "engine"])


def network(model: SEARAFT, accelerated: bool):
    """The plain model, or the inference engine on it."""
    return accelerate(model, enabled=True) if accelerated else model


def record_intermediates(model: SEARAFT) -> tuple[dict, list]:
    """Forward hooks at the points where the reference captured the official submodules."""
    seen: dict[str, list] = {k: [] for k in ("cnet", "init_conv", "fnet", "enc_flow", "enc_corr", "enc_out",
                                             "update", "flow_head", "upsample_weight")}

    def keep(name, take_input=False):
        def hook(module, inputs, output):
            if take_input:
                seen["enc_flow"].append(inputs[0].clone())
                seen["enc_corr"].append(inputs[1].clone())
            seen[name].append(output.clone())
        return hook

    handles = [
        model.cnet.register_forward_hook(keep("cnet")),
        model.init_conv.register_forward_hook(keep("init_conv")),
        model.fnet.register_forward_hook(keep("fnet")),
        model.update_block.encoder.register_forward_hook(keep("enc_out", take_input=True)),
        model.update_block.register_forward_hook(keep("update")),
        model.flow_head.register_forward_hook(keep("flow_head")),
        model.upsample_weight.register_forward_hook(keep("upsample_weight")),
    ]
    return seen, handles


def test_s_state_dict_matches_official_key_list(ref, shared_dir):
    model = SEARAFT("S")
    expected = read_key_list(shared_dir, "searaft_S_keys.txt")
    assert [(k, tuple(v.shape)) for k, v in model.state_dict().items()] == expected
    assert sum(p.numel() for p in model.parameters()) == 8_883_460 == ref["num_params"]
    assert len(expected) == 276


def test_m_builds_from_config_with_official_names_and_size(shared_dir):
    model = SEARAFT("M")
    expected = read_key_list(shared_dir, "searaft_M_keys.txt")
    assert [(k, tuple(v.shape)) for k, v in model.state_dict().items()] == expected
    assert sum(p.numel() for p in model.parameters()) == 19_663_876
    assert len(expected) == 472


def test_alias_names_are_one_tensor(ref):
    model = SEARAFT("S")
    state = model.state_dict()
    for canonical, alias in ref["shared_key_groups"]:
        assert state[canonical].data_ptr() == state[alias].data_ptr()
    assert len(ref["shared_key_groups"]) == 20


@pytest.mark.parametrize("perturbed", [False, True], ids=["seeded", "perturbed"])
def test_outputs_and_intermediates_match_official(ref, perturbed):
    model = model_from(ref, perturbed)
    expected = ref["perturbed"]["outputs"] if perturbed else ref["outputs"]
    seen, handles = record_intermediates(model)
    with torch.no_grad():
        out = model(ref["image1"], ref["image2"], iters=ref["iters"])
    for handle in handles:
        handle.remove()

    assert len(out.flows) == len(out.infos) == ref["iters"] + 1 == 5
    assert_close_to_ref(out.flow, expected["final"], "final")
    for i, (ours, theirs) in enumerate(zip(out.flows, expected["flow"], strict=True)):
        assert_close_to_ref(ours, theirs, f"flow[{i}]")
    for i, (ours, theirs) in enumerate(zip(out.infos, expected["info"], strict=True)):
        assert_close_to_ref(ours, theirs, f"info[{i}]")
    assert_close_to_ref(out.hidden, expected["net_final"], "hidden (net_final)")
    assert_close_to_ref(out.context, expected["context"], "context")
    assert_close_to_ref(seen["init_conv"][0][:, :128], expected["net_init"], "net_init")
    assert_close_to_ref(mol_uncertainty(out.infos[-1], "heatmap"), expected["heatmap_official_get_heatmap"], "heatmap")

    inter = expected["intermediates"]
    assert_close_to_ref(seen["cnet"][0], inter["cnet_out"], "cnet_out")
    assert_close_to_ref(seen["init_conv"][0], inter["init_conv_out"], "init_conv_out")
    assert_close_to_ref(seen["fnet"][0], inter["fmap1"], "fmap1")
    assert_close_to_ref(seen["fnet"][1], inter["fmap2"], "fmap2")
    corr_iterations = [0, 3] if perturbed else [0, 1, 2, 3]
    assert len(inter["encoder_in_corr"]) == len(corr_iterations)
    for slot, i in enumerate(corr_iterations):
        assert_close_to_ref(seen["enc_corr"][i], inter["encoder_in_corr"][slot], f"encoder_in_corr[{i}]")
    for i in range(4):
        assert_close_to_ref(seen["enc_flow"][i], inter["encoder_in_flow"][i], f"encoder_in_flow[{i}]")
        assert_close_to_ref(seen["enc_out"][i], inter["encoder_out"][i], f"encoder_out[{i}]")
        assert_close_to_ref(seen["update"][i], inter["update_block_out"][i], f"update_block_out[{i}]")
    for i in range(5):
        assert_close_to_ref(seen["flow_head"][i], inter["flow_head_out"][i], f"flow_head_out[{i}]")
    assert_close_to_ref(seen["upsample_weight"][-1], inter["upsample_weight_out"][0], "upsample_weight_out")


@pytest.mark.parametrize("perturbed", [False, True], ids=["seeded", "perturbed"])
def test_engine_outputs_match_official(ref, perturbed):
    engine = network(model_from(ref, perturbed), accelerated=True)
    expected = ref["perturbed"]["outputs"] if perturbed else ref["outputs"]
    with torch.no_grad():
        out = engine(ref["image1"], ref["image2"], iters=ref["iters"])
    assert len(out.flows) == len(out.infos) == ref["iters"] + 1 == 5
    assert_close_to_ref(out.flow, expected["final"], "final")
    for i, (ours, theirs) in enumerate(zip(out.flows, expected["flow"], strict=True)):
        assert_close_to_ref(ours, theirs, f"flow[{i}]")
    for i, (ours, theirs) in enumerate(zip(out.infos, expected["info"], strict=True)):
        assert_close_to_ref(ours, theirs, f"info[{i}]")
    assert_close_to_ref(out.hidden, expected["net_final"], "hidden (net_final)")
    assert_close_to_ref(out.context, expected["context"], "context")
    assert_close_to_ref(mol_uncertainty(out.infos[-1], "heatmap"), expected["heatmap_official_get_heatmap"], "heatmap")


@ENGINE
@pytest.mark.parametrize("perturbed", [False, True], ids=["seeded", "perturbed"])
def test_padded_case_matches_official(ref, perturbed, accelerated):
    model = network(model_from(ref, perturbed), accelerated)
    case = ref["padded_case"]
    expected = ref["perturbed"]["padded_case"] if perturbed else case
    assert tuple(case["image1"].shape) == (1, 3, 123, 154)
    with torch.no_grad():
        out = model(case["image1"], case["image2"], iters=case["iters"])
    assert out.pads == (3, 3, 2, 3)
    assert out.hidden.shape == (1, 128, 16, 20)  # features stay on the padded grid
    assert_close_to_ref(out.flow, expected["final"], "final")
    for i, (ours, theirs) in enumerate(zip(out.flows, expected["flow"], strict=True)):
        assert_close_to_ref(ours, theirs, f"flow[{i}]")
    for i, (ours, theirs) in enumerate(zip(out.infos, expected["info"], strict=True)):
        assert_close_to_ref(ours, theirs, f"info[{i}]")
    assert_close_to_ref(out.hidden, expected["net_final"], "net_final")
    assert_close_to_ref(out.context, expected["context"], "context")
    assert_close_to_ref(mol_uncertainty(out.infos[-1], "heatmap"), expected["heatmap_official_get_heatmap"], "heatmap")


@pytest.mark.parametrize("iters", [0, 1, 4])
def test_final_only_upsampling_equals_the_full_outputs(ref, iters):
    """`intermediate=False` (what CUVO and the runner use) upsamples only the last iteration: the final flow,
    info, hidden and context are bit-identical to the full call's and match the official final flow, and
    the upsampling head runs once instead of iters + 1 times."""
    model = model_from(ref, perturbed=True)
    calls = []
    handle = model.upsample_weight.register_forward_hook(lambda *_: calls.append(1))
    with torch.no_grad():
        full = model(ref["image1"], ref["image2"], iters=iters)
        calls.clear()
        final = model(ref["image1"], ref["image2"], iters=iters, intermediate=False)
    handle.remove()
    assert len(calls) == 1 and len(final.flows) == len(final.infos) == 1
    assert torch.equal(final.flow, full.flow) and torch.equal(final.flows[0], full.flows[-1])
    assert torch.equal(final.infos[0], full.infos[-1])
    assert torch.equal(final.hidden, full.hidden) and torch.equal(final.context, full.context)
    assert_close_to_ref(final.flow, ref["perturbed"]["outputs"]["flow"][iters], f"final flow after {iters} iterations")


@ENGINE
def test_default_iters_is_four_and_zero_iters_gives_initial_flow(ref, accelerated):
    model = network(model_from(ref, perturbed=True), accelerated)
    with torch.no_grad():
        default = model(ref["image1"], ref["image2"])
        initial = model(ref["image1"], ref["image2"], iters=0)
    assert len(default.flows) == 5
    assert len(initial.flows) == 1
    assert_close_to_ref(initial.flow, ref["perturbed"]["outputs"]["flow"][0], "initial flow")
    assert_close_to_ref(initial.hidden, ref["perturbed"]["outputs"]["net_init"], "hidden with iters=0")


@ENGINE
def test_uint8_input_equals_float_input(ref, accelerated):
    model = network(model_from(ref, perturbed=True), accelerated)
    with torch.no_grad():
        as_float = model(ref["image1"], ref["image2"], iters=1)
        as_uint8 = model(ref["image1"].to(torch.uint8), ref["image2"].to(torch.uint8), iters=1)
    assert torch.equal(as_float.flow, as_uint8.flow)


def test_bad_inputs_raise_user_errors():
    model = SEARAFT("S").eval()
    image = torch.zeros(1, 3, 128, 128)
    with pytest.raises(UserError, match=r"image1 must be a \(B,3,H,W\)"):
        model(torch.zeros(3, 128, 128), image)
    with pytest.raises(UserError, match="differ in shape"):
        model(image, torch.zeros(1, 3, 128, 136))
    with pytest.raises(UserError, match="iters must be an integer"):
        model(image, image, iters=-1)


def test_too_small_input_gives_clear_error():
    model = SEARAFT("S").eval()
    with pytest.raises(UserError, match=r"input 50x200 \(padded 56x200\) is too small.*at least 64x64"):
        model(torch.zeros(1, 3, 50, 200), torch.zeros(1, 3, 50, 200))


def test_size_one_pyramid_level_is_bilinear_with_zero_padding():
    """Padded 64..120 px gives a 1-pixel coarsest level, where the official code divides by zero; ours
    samples it as bilinear interpolation with zeros outside."""
    maps = torch.tensor([[[[2.0, 4.0]]]])  # (1, 1, 1, 2): height 1
    coords = torch.tensor([[[[0.0, 0.0], [0.5, 0.25], [1.0, -0.5], [0.25, 1.0], [-0.5, 0.0]]]])
    sampled = bilinear_sample(maps, coords)[0, 0, 0]
    expected = torch.tensor([2.0, 0.75 * 3.0, 0.5 * 4.0, 0.0, 0.5 * 2.0])
    assert torch.allclose(sampled, expected, atol=1e-6)

    torch.manual_seed(0)
    features1, features2 = torch.randn(1, 8, 9, 12), torch.randn(1, 8, 9, 12)
    pyramid = CorrelationPyramid(features1, features2, levels=4, radius=1)
    assert pyramid.pyramid[3].shape[-2:] == (1, 1)
    assert torch.isfinite(pyramid.lookup(torch.rand(1, 2, 9, 12) * 8)).all()

    model = SEARAFT("S").eval()
    with torch.no_grad():
        out = model(torch.rand(1, 3, 64, 96) * 255, torch.rand(1, 3, 64, 96) * 255, iters=2)
    assert out.flow.shape == (1, 2, 64, 96) and torch.isfinite(out.flow).all()


def test_bf16_autocast_keeps_flow_and_info_in_float32(ref):
    model = model_from(ref, perturbed=True)
    with torch.no_grad():
        full = model(ref["image1"], ref["image2"], iters=2)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            half = model(ref["image1"], ref["image2"], iters=2)
    assert all(f.dtype == torch.float32 for f in half.flows + half.infos)
    scale = float(full.flow.abs().max())
    assert scale > 1.0
    assert float((half.flow - full.flow).abs().max()) < 0.05 * scale
