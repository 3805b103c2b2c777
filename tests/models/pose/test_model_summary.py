"""Parameter counts and FLOPs of every variant against hand counts and the paper's Table V."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from cuvo.models.summary import model_summary

# TartanVO's pose network at 112x160 in multiply-accumulates: 935,608,320 in convolutions + 401,600 in the heads
TARTANVO_MACS = 936_009_920


def test_baseline_flops_by_hand():
    conv = 4480 * (4 * 32 * 9 + 2 * 32 * 32 * 9)
    conv += 1120 * (32 * 64 * 9 + 64 * 64 * 9 + 32 * 64 + 2 * 2 * 64 * 64 * 9)
    conv += 280 * (64 * 128 * 9 + 128 * 128 * 9 + 64 * 128 + 3 * 2 * 128 * 128 * 9)
    conv += 70 * (128 * 128 * 9 * 2 + 128 * 128 + 5 * 2 * 128 * 128 * 9)
    conv += 20 * (128 * 256 * 9 + 256 * 256 * 9 + 128 * 256 + 6 * 2 * 256 * 256 * 9)
    conv += 6 * (256 * 256 * 9 * 2 + 256 * 256 + 2 * 2 * 256 * 256 * 9)
    fc = 2 * (1536 * 128 + 128 * 32 + 32 * 3)
    assert conv + fc == TARTANVO_MACS
    s = model_summary("baseline", include_flow=False)
    assert s["pose_macs"] == TARTANVO_MACS
    assert s["pose_flops"] == 2 * TARTANVO_MACS
    assert s["pose_params"] == 15_135_142


def test_every_variant_within_ten_percent_of_the_paper():
    rows = {v: model_summary(v) for v in ("baseline", "context", "uncertainty", "full")}
    full = rows["full"]
    assert full["pose_params"] == 19_923_545
    assert abs(full["pose_params"] - 19.92e6) <= 0.005e6  # the paper rounds to 0.01 M
    assert full["flow_params"] == 8_883_460
    assert abs(full["total_params"] - 28.72e6) / 28.72e6 < 0.10
    assert abs(full["pose_macs"] - 1.59e9) / 1.59e9 < 0.10  # the paper's "FLOPs" are MACs
    assert abs(full["flow_macs"] - 144.42e9) / 144.42e9 < 0.10
    assert sum(full["pose_parts"].values()) == full["pose_params"]
    assert full["pose_parts"]["decoder"] == 4_712_926
    # the extra modules only add
    assert rows["baseline"]["pose_macs"] < rows["context"]["pose_macs"] < rows["full"]["pose_macs"]
    assert rows["baseline"]["pose_macs"] < rows["uncertainty"]["pose_macs"] < rows["full"]["pose_macs"]
    assert len({r["flow_macs"] for r in rows.values()}) == 1


def test_param_counts_script_prints_all_variants():
    script = Path(__file__).resolve().parents[3] / "benchmarks" / "param_counts.py"
    result = subprocess.run([sys.executable, str(script), "--iters", "0"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    for variant in ("baseline", "context", "uncertainty", "full", "paper full"):
        assert variant in result.stdout
    assert "19.924M" in result.stdout and "15.135M" in result.stdout


def test_flow_flops_are_the_final_only_forward_cuvo_runs():
    """SEA-RAFT-S at 448x640, 4 iterations: 301.3 GFLOP with every iteration upsampled (the official outputs),
    and exactly one 3.96 GFLOP upsampling head per skipped iteration less as CUVO runs it."""
    import torch

    from cuvo.models.flop_count import flop_counter
    from cuvo.models.flow import SEARAFT

    s = model_summary("full")
    with torch.device("meta"):
        net = SEARAFT("S").eval()
        image = torch.zeros(1, 3, 448, 640)
    counts = {}
    for intermediate in (True, False):
        counter = flop_counter(display=False)
        with counter, torch.no_grad():
            net(image, image, iters=4, intermediate=intermediate)
        counts[intermediate] = counter.get_total_flops()
    head = 2 * 4480 * (128 * 256 * 9 + 256 * 576)  # upsample_weight: 3x3 conv 128->256, 1x1 conv 256->576
    assert counts[True] - counts[False] == 4 * head
    assert s["flow_flops"] == counts[False] and round(counts[True] / 1e9, 1) == 301.3
    # one feature-encoder pass (ResNet, S: 7x7 stem, three stages of two blocks, final 1x1), by hand
    full, half, quarter = 224 * 320, 112 * 160, 56 * 80
    encoder = 2 * (full * 147 * 64 + 4 * full * 576 * 64
                   + half * 576 * 128 + 3 * half * 1152 * 128 + half * 64 * 128
                   + quarter * 1152 * 256 + 3 * quarter * 2304 * 256 + quarter * 128 * 256 + quarter * 256 * 256)
    assert s["flow_feature_encoder_flops"] == encoder == 60_656_189_440
