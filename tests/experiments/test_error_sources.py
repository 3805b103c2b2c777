"""The error-source experiment and the flow-EPE table: DIS, exact flow at the network size, the pure CUVO row."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from cuvo.cli.main import main
from cuvo.data.flow_io import flo_valid_mask, read_flo
from cuvo.synthetic.world import render_pair
from cuvo.experiments import error_sources as es
from cuvo.experiments.flow_epe import evaluate_scene
from cuvo.vo.dis import dis_flow


def _texture(shape, seed=0):
    noise = np.random.default_rng(seed).uniform(0, 255, shape).astype(np.float32)
    return np.clip(cv2.GaussianBlur(noise, (0, 0), 2.0) * 3 - 255, 0, 255).astype(np.uint8)


def test_dis_recovers_an_integer_translation():
    big = _texture((140, 180))
    frame0, frame1 = big[10:130, 10:170], big[9:129, 7:167]  # content moves by (+3, +1) px from 0 to 1
    flow = dis_flow(frame0, frame1, "medium")
    interior = flow[16:-16, 16:-16].reshape(-1, 2)
    assert flow.shape == (120, 160, 2) and flow.dtype == np.float32
    np.testing.assert_allclose(np.median(interior, axis=0), [3.0, 1.0], atol=0.05)


def test_dis_refuses_frames_of_two_sizes():
    with pytest.raises(Exception, match="one size"):
        dis_flow(np.zeros((20, 30), np.uint8), np.zeros((20, 31), np.uint8))


def test_exact_flow_at_the_network_size_is_the_render_size_flow_scaled():
    # The network-size exact flow (rendered with the prepared frames' intrinsics) must be the render-size exact
    # flow sampled at the same points: pixel x' of the network grid is (x' + 0.5) * s - 0.5 of the render grid.
    size, scale = (28, 40), 4
    clip, prepared = es.render_prepared(5004, size, frames=3, render_size=(112, 160), moving_objects=0)
    world_pair = render_pair(es.build_world(es.SynthConfig(frames=3, seed=5004, style="driving", width=160, height=112,
                                                           moving_objects=0).validate()),
                             clip.gt.T_w_c[0], clip.gt.T_w_c[1], t0=0.0, t1=1.0)
    big = world_pair.flow.numpy()  # (2,112,160)
    ys, xs = np.mgrid[0:size[0], 0:size[1]]
    map_x = ((xs + 0.5) * scale - 0.5).astype(np.float32)
    map_y = ((ys + 0.5) * scale - 0.5).astype(np.float32)
    sampled = np.stack([cv2.remap(big[c], map_x, map_y, cv2.INTER_LINEAR) for c in range(2)]) / scale
    small = prepared.exact_flows[0].numpy()
    valid = prepared.exact_valid[0].numpy()
    assert valid.mean() > 0.5
    assert np.median(np.abs(sampled - small)[:, valid]) < 1e-3
    assert np.abs(small[:, valid]).max() > 0.3  # the camera moved: a zero flow would not pass the check above


@pytest.fixture(scope="module")
def error_sources_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("es") / "out"
    assert main(["experiment", "error-sources", "--seeds", "5004", "--frames", "5", "--out", str(out)]) == 0
    return json.loads((out / "results.json").read_text()), out


def test_error_sources_table_rows(error_sources_run):
    results, out = error_sources_run
    sources = results["results"]["synthetic_driving_seed5004"]["sources"]
    assert list(sources) == ["exact", "dis", "model"]
    assert sources["exact"]["flow_epe_px"] == 0.0
    assert sources["dis"]["flow_epe_px"] > 0 and sources["model"]["flow_epe_px"] > 0
    assert "pose network on exact flow" in (out / "table.md").read_text()
    assert set(results["results"]["synthetic_driving_seed5004"]["baselines"]) == {"classical (ORB + E)",
                                                                                 "constant velocity"}


def test_model_row_is_what_cuvo_run_gives(error_sources_run):
    # the pure-CUVO row must be the runner's own result on the same frames (pairwise, unit steps)
    from cuvo.experiments.baselines import evaluate_methods, run_methods
    from cuvo.weights.checkpoint import load_cuvo

    results, _ = error_sources_run
    clip, _ = es.render_prepared(5004, (112, 160), frames=5)
    table = evaluate_methods({k: v for k, v in run_methods(clip, {"cuvo": load_cuvo("cuvo_synthetic")}).items()
                              if k == "cuvo"}, clip.gt)
    row = results["results"]["synthetic_driving_seed5004"]["sources"]["model"]
    # the experiment runs the pairs one by one, the runner reuses each frame's encoding: float32 rounding of
    # the two orders moves the full variant's patch selection by ~1e-7 m here (the ATE itself is ~5e-4 m)
    for key in ("tartanvo+gt-scale", "sim3"):
        assert row[key]["ate_rmse"] == pytest.approx(table["cuvo"][key]["ate_rmse"], rel=1e-6, abs=1e-6)


def test_flow_epe_of_zero_flow_is_the_mean_flow_length(shared_dir):
    from cuvo.weights.checkpoint import load_cuvo

    folder = shared_dir / "data" / "middlebury_flow_other" / "RubberWhale"
    rows = evaluate_scene(load_cuvo("cuvo_synthetic").eval(), folder)
    gt = read_flo(folder / "flow10.flo")
    valid = flo_valid_mask(gt)
    assert rows["zero"]["epe"] == pytest.approx(float(np.linalg.norm(gt[:, valid].astype(np.float64), axis=0).mean()), rel=1e-9)
    assert rows["zero"]["n_valid"] == int(valid.sum())
    assert rows["dis medium"]["epe"] < rows["dis ultrafast"]["epe"] < rows["zero"]["epe"]
    assert all(np.isfinite(r["epe"]) for r in rows.values())
