"""The pair API of `CUVO`: `pair(encode(a), encode(b), K)` is `forward(a, b, K)` bit for bit, batches of pairs
from `FrameFeatures.cat` and slices equal the pairs one by one, and bad pairs are refused."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.flow import FrameFeatures
from cuvo.models.flow.accelerate import accelerate

pytestmark = pytest.mark.usefixtures("one_thread")

SIZE = (288, 544)  # the smallest 4:7-ish input the full pose network takes (pose input 72x136)


def moving_frames(count: int, seed: int = 0) -> list[torch.Tensor]:
    """`count` (1,3,H,W) crops of a smooth random canvas in [0,255], moving (+2, +3) px per frame."""
    H, W = SIZE
    gen = torch.Generator().manual_seed(seed)
    coarse = torch.rand(1, 3, H // 16 + 4, W // 16 + 4, generator=gen)
    canvas = torch.nn.functional.interpolate(coarse, size=(H + 4 * count, W + 4 * count), mode="bilinear",
                                             align_corners=False) * 255
    return [canvas[:, :, 2 * i:2 * i + H, 3 * i:3 * i + W].contiguous() for i in range(count)]


def intrinsics(batch: int = 1) -> torch.Tensor:
    H, W = SIZE
    return torch.tensor([[0.5 * W, 0.5 * W, 0.5 * W - 0.5, 0.5 * H - 0.5]]).repeat(batch, 1)


def tensors_of(output) -> dict[str, torch.Tensor]:
    """Every tensor of a `CUVOOutput` (lists flattened), by field name."""
    out = {}
    for f in dataclasses.fields(output):
        value = getattr(output, f.name)
        if isinstance(value, torch.Tensor):
            out[f.name] = value
        elif isinstance(value, list):
            out.update({f"{f.name}[{i}]": v for i, v in enumerate(value)})
    return out


def assert_outputs_equal(ours, theirs) -> None:
    a, b = tensors_of(ours), tensors_of(theirs)
    assert a.keys() == b.keys()
    for name in a:
        assert torch.equal(a[name], b[name]), name


@pytest.mark.parametrize("variant,flow_iters,all_flows", [("full", 2, False), ("full", 2, True), ("baseline", 0, False)])
def test_pair_of_encodings_is_forward_exactly(variant, flow_iters, all_flows, tiny_cuvo):
    model = tiny_cuvo(variant, flow_iters)
    a, b = moving_frames(2)
    K = intrinsics()
    with torch.no_grad():
        forward = model(a, b, K, all_flows=all_flows)
        pair = model.pair(model.encode(a), model.encode(b), K, all_flows=all_flows)
        # forward before the pair API: the engine on the image pair, then the pose half
        before = model.pose_from_flow(accelerate(model.flow_net)(a, b, iters=flow_iters, intermediate=all_flows), K)
    assert_outputs_equal(pair, forward)
    assert_outputs_equal(forward, before)
    assert len(forward.flows) == (flow_iters + 1 if all_flows else 1)
    # a real flow (the canvas moves 3 px right, 2 px down), so equality means something
    assert float(forward.flow.abs().max()) > 0.5 and torch.isfinite(forward.pose).all()


def test_pair_of_encodings_is_forward_exactly_with_gradients(tiny_cuvo):
    model = tiny_cuvo("full", 2).train()
    a, b = moving_frames(2)
    K = intrinsics()
    forward = model(a, b, K)
    pair = model.pair(model.encode(a), model.encode(b), K)
    assert torch.equal(forward.pose, pair.pose)
    pair.pose.sum().backward()
    assert all(p.grad is not None for p in model.pose_net.parameters() if p.requires_grad)
    assert all(p.grad is None for p in model.flow_net.parameters())


def test_batched_pairs_from_cat_and_slices_equal_single_pairs(tiny_cuvo):
    model = tiny_cuvo("full", 2)
    frames = moving_frames(4)
    with torch.no_grad():
        encoded = model.encode(torch.cat(frames))  # the runner's sequence mode: a batch of frames encoded at once
        assert encoded.batch == 4 and encoded.size == SIZE and encoded.features.shape == (4, 64, 36, 68)
        first = FrameFeatures.cat([encoded[0:1], encoded[1:3]])
        batched = model.pair(first, encoded[1:4], intrinsics(3))
        singles = [model(frames[i], frames[i + 1], intrinsics()) for i in range(3)]
    for b, single in enumerate(singles):
        # equal up to the float rounding of batched convolutions
        torch.testing.assert_close(batched.pose[b:b + 1], single.pose, atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(batched.flow[b:b + 1], single.flow, atol=1e-3, rtol=1e-4)


def test_bad_pairs_are_refused(tiny_cuvo):
    model = tiny_cuvo("full", 2)
    a, b = moving_frames(2)
    with torch.no_grad():
        frame = model.encode(a)
        no_features = model.encode(b, flow_iters=0)
        with pytest.raises(UserError, match=r"image must be \(B,3,H,W\)"):
            model.encode(a[0])
        with pytest.raises(UserError, match="multiple of 4"):
            model.encode(a[..., :-2])
        with pytest.raises(UserError, match=r"intrinsics must be \(1,4\)"):
            model.pair(frame, frame, intrinsics(2))
        with pytest.raises(UserError, match="encoded for 0 iterations"):
            model.pair(frame, no_features, intrinsics())
        with pytest.raises(UserError, match="pair's frames differ"):
            model.pair(frame, FrameFeatures.cat([frame, frame]), intrinsics())
        with pytest.raises(TypeError, match="FrameFeatures"):
            model.pair(a, b, intrinsics())
        assert model.pair(no_features, no_features, intrinsics(), flow_iters=0).flow.shape == (1, 2, *SIZE)


# -- who uses the model ------------------------------------------------------------------------------

REPO = Path(__file__).resolve().parents[2]
SEARAFT_STAGES = {"prepare_image", "encode_features", "estimate", "padder_for"}
"""SEA-RAFT's stage methods: the model's users build no pipeline of these."""
REMOVED = {"StreamingFlow", "sequence_flows"}
"""The sequence helpers the pair API replaced."""


def pair_api_users() -> list[Path]:
    """The files that run a CUVO model through its pair API only: the runner, the profiler, the benchmarks."""
    return [REPO / "src" / "cuvo" / "vo" / "runner.py", REPO / "src" / "cuvo" / "report" / "profile.py",
            *sorted((REPO / "benchmarks").glob("*.py"))]


def internals_used(source: str, allowed: frozenset[str] = frozenset()) -> list[str]:
    """Where `source` reaches past the pair API: a SEA-RAFT stage method, the inference engine on the model,
    `pose_from_flow` (unless `allowed`), or anything of `.flow_net` but the module as a whole (parameter
    counts)."""
    tree = ast.parse(source)
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and (node.attr in SEARAFT_STAGES or
                                                (node.attr == "pose_from_flow" and node.attr not in allowed)):
            found.append(f"{node.lineno}: {node.attr}")
        if isinstance(node, ast.Name) and node.id in REMOVED:
            found.append(f"{node.lineno}: {node.id}")
        if isinstance(node, ast.alias) and (node.asname or node.name).rsplit(".", 1)[-1] in REMOVED:
            found.append(f"import {node.name}")
        if isinstance(node, ast.Attribute) and node.attr == "flow_net":
            parent = parents.get(node)
            if isinstance(parent, ast.Attribute) or (isinstance(parent, ast.Call) and parent.func is node):
                found.append(f"{node.lineno}: .flow_net.")
            if isinstance(parent, ast.Call) and isinstance(parent.func, ast.Name) and parent.func.id == "accelerate":
                found.append(f"{node.lineno}: accelerate(.flow_net)")
    return found


def test_runner_profiler_and_benchmarks_reach_the_model_only_through_the_pair_api():
    files = pair_api_users()
    assert len(files) > 10 and all(path.is_file() for path in files)
    for path in files:
        # the profiler times the pose half alone (its "Pose" row): `pose_from_flow`, the second half of `pair`
        allowed = frozenset({"pose_from_flow"}) if path.name == "profile.py" else frozenset()
        assert internals_used(path.read_text(encoding="utf-8"), allowed) == [], path.relative_to(REPO)


def test_the_internals_check_sees_the_old_pipelines():
    """The check above on the code the pair API replaced (the runner's, the profiler's, `StreamingFlow`'s)."""
    runner = ("self.flow = accelerate(self.model.flow_net, self.precision)\n"
              "out = self.flow.estimate(a, b, fa, fb, self.padder, 4)\n"
              "return self.model.pose_from_flow(out, K)\n")
    assert [site.split(": ")[1] for site in internals_used(runner)] == ["accelerate(.flow_net)", "estimate",
                                                                      "pose_from_flow"]
    assert internals_used("p = model.flow_net.prepare_image(x, model.flow_net.padder_for(s))\n") != []
    assert internals_used("from cuvo.models.flow import SEARAFT, StreamingFlow\n") == ["import StreamingFlow"]
    assert internals_used("n = count(model.flow_net)\nout = model.pair(model.encode(a), model.encode(b), K)\n") == []
