"""Measured dispatch of SEA-RAFT's inference paths (cuvo.models.flow.accelerate.tune), with fake timings: these
machines cannot time bf16 everywhere, and a test must not depend on the clock."""

from __future__ import annotations

import json

import pytest
import torch

from cuvo.models.flow import SEARAFT, SEARAFTConfig
from cuvo.models.flow.accelerate import tune as T

SIZE = (64, 96)


@pytest.fixture(scope="module")
def small_searaft():
    torch.manual_seed(0)
    model = SEARAFT(SEARAFTConfig(name="tiny", blocks_per_stage=(1, 1, 1), initial_dim=16, block_dims=(16, 24, 32),
                                  dim=32, radius=2, iters=2)).eval()
    with torch.no_grad():
        for block in model.update_block.refine:
            block.gamma.fill_(0.1)
    return model


def _timer(seconds: dict[str, float]):
    calls = []

    def timer(path, step):
        step()  # the step runs (a broken path fails here), its time is the fake one
        calls.append(path.name)
        return seconds[path.name]

    return timer, calls


def test_fastest_admissible_path_is_chosen_and_cached(small_searaft, tmp_path, one_thread):
    cache = tmp_path / "tune.json"
    fake = {"engine bf16, context fp32": 0.9, "engine bf16, context bf16": 0.7,
            "engine bf16, context bf16 but its stem": 0.75, "plain bf16 autocast": 0.8, "engine fp32": 1.4,
            "plain fp32": 1.5}
    timer, calls = _timer(fake)
    choice = T.tune(small_searaft, "bf16", SIZE, 2, timer, cache=cache)
    assert sorted(calls) == sorted(fake)  # every candidate timed once
    by_name = {m.path.name: m for m in choice.measurements}
    assert by_name["plain fp32"].epe_mean == 0.0 and by_name["plain fp32"].admissible
    assert by_name["engine fp32"].epe_mean < 1e-3  # the engine equals the plain modules up to rounding
    admissible = [m for m in choice.measurements if m.admissible]
    assert choice.path == min(admissible, key=lambda m: m.seconds).path
    assert not choice.cached and "<- chosen" in T.format_report(choice)
    # read back without timing anything
    again_timer, again_calls = _timer(fake)
    again = T.tune(small_searaft, "bf16", SIZE, 2, again_timer, cache=cache)
    assert again.cached and again.path == choice.path and again_calls == []
    assert choice.key in json.loads(cache.read_text())
    # --retune measures again; a slower bf16 everywhere (a CPU without bf16 units) picks an fp32 path
    slow_bf16 = dict(fake, **{"engine bf16, context fp32": 90.0, "engine bf16, context bf16": 70.0,
                              "engine bf16, context bf16 but its stem": 75.0, "plain bf16 autocast": 80.0})
    timer3, _ = _timer(slow_bf16)
    third = T.tune(small_searaft, "bf16", SIZE, 2, timer3, retune=True, cache=cache)
    assert third.path.name == "engine fp32" and third.path.precision == "fp32"


def test_a_path_over_the_budget_is_never_chosen():
    def m(name, seconds, mean, p99):
        path = T.EnginePath(name, "bf16", True)
        return T.Measurement(path, seconds, mean, p99, mean <= T.BUDGET_MEAN_PX and p99 <= T.BUDGET_P99_PX)


    ms = [m("fast but wrong", 0.1, 0.2, 0.9), m("p99 too far", 0.2, 0.01, 0.3), m("good", 0.5, 0.01, 0.1),
          m("reference", 1.0, 0.0, 0.0)]
    assert T.choose(ms).path.name == "good"
    with pytest.raises(ValueError):
        T.choose(ms[:2])


def test_cache_location_and_key(monkeypatch, tmp_path, small_searaft):
    monkeypatch.setenv("CUVO_CACHE_DIR", str(tmp_path / "c"))
    assert T.cache_path() == tmp_path / "c" / T.CACHE_FILE
    monkeypatch.delenv("CUVO_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert T.cache_path() == tmp_path / "x" / "cuvo" / T.CACHE_FILE
    key = T.tuning_key(small_searaft, "bf16", SIZE, 2)
    assert "64x96" in key and torch.__version__ in key and key.endswith("bf16")
    assert T.tuning_key(small_searaft, "bf16", (128, 96), 2) != key


def test_chosen_path_runs_in_cuvo(tiny_cuvo, tmp_path, one_thread):
    model = tiny_cuvo("full", flow_iters=1)
    timer, _ = _timer({"engine fp32": 2.0, "plain fp32": 1.0})
    choice = T.tune(model.flow_net, "fp32", (288, 544), 1, timer, cache=tmp_path / "t.json")
    assert choice.path.name == "plain fp32"
    model.use_engine_path("fp32", choice.path)
    assert model._flow_engine("fp32") is model.flow_net  # the plain model itself


def test_admissibility_scales_the_probe_to_real_frames(small_searaft, monkeypatch, one_thread):
    # a SEA-RAFT other than S (here "tiny") has no real-pair measurement: the probe, scaled, decides
    measured = T.measure(small_searaft, "bf16", SIZE, 2, lambda path, step: 1.0)
    for m in measured:
        if m.path.precision == "bf16":
            assert m.basis.startswith("probe") and m.admissible == (
                T.PROBE_FACTOR * m.epe_mean <= T.BUDGET_MEAN_PX and T.PROBE_FACTOR * m.epe_p99 <= T.BUDGET_P99_PX)
        else:
            assert m.admissible and m.basis == "fp32"  # the fp32 paths equal the reference up to rounding
    monkeypatch.setattr(T, "PROBE_FACTOR", 1e9)  # no bf16 path survives
    strict = T.measure(small_searaft, "bf16", SIZE, 2, lambda path, step: 1.0)
    assert {m.path.name for m in strict if m.admissible} == {"engine fp32", "plain fp32"}


def test_real_pair_table_is_the_committed_measurement():
    """REAL_PAIR_EPE holds docs/benchmarks/bf16_accuracy.json's flow changes (benchmarks/bf16_accuracy.py) to
    the 4 decimals it keeps, and judges with the budget: at 448x640 the context encoder in bf16 is refused
    unless its stem stays float32."""
    from pathlib import Path

    record = json.loads((Path(__file__).resolve().parents[3] / "docs" / "benchmarks" / "bf16_accuracy.json").read_text())
    for (h, w), paths in T.REAL_PAIR_EPE.items():
        measured = record["flow"][f"{h}x{w}"]
        assert set(paths) == set(measured)
        for name, (mean, p99) in paths.items():
            assert (mean, p99) == (round(measured[name]["mean_px"], 4), round(measured[name]["p99_px"], 4)), name
    verdict = {name: T._admissible(T.EnginePath(name, "bf16", True), (448, 640), 0.0, 0.0, "S")[0]
               for name in T.REAL_PAIR_EPE[(448, 640)]}
    assert verdict == {"engine bf16, context fp32": True, "engine bf16, context bf16": False,
                       "engine bf16, context bf16 but its stem": True, "plain bf16 autocast": False}
    assert T.real_pair_epe(T.EnginePath("engine bf16, context bf16", "bf16", True), (200, 300))[0] == (112, 160)
    # other weights than SEA-RAFT-S, or a path never measured: the probe decides
    assert T._admissible(T.EnginePath("engine bf16, context bf16", "bf16", True), (448, 640), 0.1, 0.2, "M")[1] \
        .startswith("probe")
