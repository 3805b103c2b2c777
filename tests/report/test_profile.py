"""Table V profile: peak memory, formatting, the rows (a small model; the full-size run is the CLI's)."""

import json

import pytest
import torch

from cuvo.report.profile import (
    ComponentProfile,
    ProfileReport,
    format_table,
    peak_extra_memory,
    profile_model,
)

pytestmark = pytest.mark.usefixtures("one_thread")




def test_peak_extra_memory_sees_a_large_temporary():
    conv = torch.nn.Conv2d(3, 64, 3, padding=1)
    x = torch.rand(1, 3, 200, 300)

    def forward():
        with torch.inference_mode():
            conv(x)

    peak = peak_extra_memory(forward, torch.device("cpu"))
    assert peak >= 64 * 200 * 300 * 4  # the output map
    assert peak < 64 * 200 * 300 * 4 * 4


def _report():
    rows = [ComponentProfile("Flow", 8_883_460, 2 * 144e9, 100.0, [100.0], 460_000_000),
            ComponentProfile("Pose", 19_232_217, 2 * 1.6e9, 5.0, [5.0], 260_000_000),
            ComponentProfile("Total", 28_115_677, 2 * 145.6e9, 105.0, [105.0], 720_000_000)]
    return ProfileReport("cuda", "GPU", "full", "S", (448, 640), 1, 4, True, 1, 10, 50, rows, peak_gflops=2000.0)


def test_format_table_has_table_v_columns():
    text = format_table(_report())
    assert "| CUVO (full) | Params (M) | GPU (GB) | FLOPs (G) | GMAC | Latency (ms) | FPS | % of peak |" in text
    assert "| Flow | 8.88 | 0.46 | 288.00 | 144.00 | 100.0 | 10.00 | 144.0 |" in text
    assert "Paper (Table V" in text
    data = json.loads(_report().to_json())
    total = data["rows"][2]
    assert total["fps"] == pytest.approx(1000 / 105) and total["gmacs"] == pytest.approx(145.6)
    assert data["rows"][0]["fraction_of_peak"] == pytest.approx(2.88 / 2.0)


def test_profile_model_on_a_small_model(monkeypatch):
    from cuvo.models.cuvo import CUVO, CUVOConfig
    from cuvo.models.flow import SEARAFT, SEARAFTConfig
    from cuvo.models.pose.config import PoseNetConfig

    torch.manual_seed(0)
    flow = SEARAFT(SEARAFTConfig(name="tiny", blocks_per_stage=(1, 1, 1), initial_dim=16, block_dims=(16, 24, 32),
                                 dim=32, radius=2, iters=1))
    pose = PoseNetConfig.for_variant("full", context_channels=32, decoder_channels=(32, 32, 16, 16, 8))
    model = CUVO(CUVOConfig(variant="full", pose=pose, flow_iters=1), flow_net=flow)

    import cuvo.models.summary

    # model_summary builds the standard S network on the meta device; give it the tiny one's numbers instead
    monkeypatch.setattr(cuvo.models.summary, "model_summary",
                        lambda *a, **k: {"flow_flops": 10**9, "pose_flops": 10**8, "total_flops": 11 * 10**8,
                                         "flow_feature_encoder_flops": 3 * 10**8})
    report = profile_model(model, size=(288, 544), warmup=0, repeats=1, measure_memory=False)
    names = [r.name for r in report.rows]
    assert names == ["Flow", "Flow (sequence)", "Pose", "Total"]
    total = report.row("Total")
    assert total.params == sum(p.numel() for p in model.parameters())
    assert total.latency_ms > 0 and total.peak_memory_bytes is None and total.fps > 0
    # one feature-encoder pass fewer, by the official count (not the fast paths' executed one)
    assert report.row("Flow (sequence)").flops == 10**9 - 3 * 10**8
