"""`VORunner(refine=True)` on a rendered sequence with exact ground truth: fed the renderer's exact flow, the
refinement recovers every relative rotation and translation direction whatever the pose network said, and
without `refine` the runner's motions are the network's, unchanged."""

import dataclasses
import math

import numpy as np
import torch

from cuvo.synthetic import SynthConfig, render_sequence
from cuvo.weights.checkpoint import load_cuvo
from cuvo.vo.runner import VORunner

H, W = 112, 160


def _sequence():
    config = SynthConfig(frames=5, seed=5004, style="driving", width=W, height=H, fx=80.0, fy=80.0, cx=80.0,
                         cy=56.0, moving_objects=0)
    return render_sequence(config)


def _with_exact_flow(model, flows):
    """The model, its `pair` output's flow replaced by the renderer's exact flow of each pair in turn."""
    calls = {"pair": 0}
    original = model.pair

    def pair(first, second, intrinsics, *args, **kwargs):
        out = original(first, second, intrinsics, *args, **kwargs)
        start = calls["pair"]
        calls["pair"] += len(out.flow)
        exact = torch.from_numpy(flows[start:start + len(out.flow)]).permute(0, 3, 1, 2).to(out.flow)
        return dataclasses.replace(out, flow=exact)

    model.pair = pair
    return model


def _angles(T, T_true):
    dR = T[:3, :3].T @ T_true[:3, :3]
    rot = math.degrees(math.acos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
    a, b = T[:3, 3], T_true[:3, 3]
    direction = math.degrees(math.acos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1)))
    return rot, direction


def test_refine_on_exact_flow_recovers_the_true_motions():
    seq = _sequence()
    frames = list(zip(seq.timestamps, seq.images))
    gt = [np.linalg.inv(seq.T_w_c[i]) @ seq.T_w_c[i + 1] for i in range(len(seq) - 1)]  # T_c0_c1
    pure = VORunner(_with_exact_flow(load_cuvo("cuvo_synthetic"), seq.flows), intrinsics=seq.intrinsics,
                    view=(H, W), precision="fp32").run(frames)
    refined = VORunner(_with_exact_flow(load_cuvo("cuvo_synthetic"), seq.flows), intrinsics=seq.intrinsics,
                       view=(H, W), precision="fp32", refine=True).run(frames)
    pure_errors = [_angles(p.T_c0_c1, T) for p, T in zip(pure.pairs, gt)]
    refined_errors = [_angles(p.T_c0_c1, T) for p, T in zip(refined.pairs, gt)]
    # the network alone is off by tenths of a degree to degrees; the fit on exact flow is not
    assert max(d for _, d in pure_errors) > 0.2
    for rot, direction in refined_errors:
        assert rot < 0.01 and direction < 0.1, refined_errors
