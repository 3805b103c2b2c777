"""The committed baseline tables (docs/experiments/) are of the bundled model that ships: their recorded
weights hash is the registered one, so re-running the recorded command reproduces them."""

import json
from pathlib import Path

import pytest

from cuvo.weights.bundled import DEFAULT_BUNDLED, REGISTRY

DOCS = Path(__file__).resolve().parents[2] / "docs" / "experiments"


@pytest.mark.parametrize("folder", ["kitti_baselines", "synthetic_baselines", "error_sources", "flow_epe"])
def test_committed_tables_record_the_bundled_weights(folder):
    record = json.loads((DOCS / folder / "results.json").read_text())
    weights = record["weights"]
    entries = weights.values() if isinstance(weights, dict) and "sha256" not in weights else [weights]
    assert [w["sha256"] for w in entries] == [REGISTRY[DEFAULT_BUNDLED].sha256] * len(entries)
    assert record["argv"][:2] == ["experiment", folder.replace("_", "-")]


def _ate(results: dict, method: str) -> float:
    return results[method]["tartanvo+gt-scale"]["ate_rmse"]


def test_the_bundled_model_beats_the_baselines_in_the_committed_tables():
    """The bundled model's targets, read from the committed tables of its own weights (the test above ties
    them to the shipped file): pure CUVO below the classical VO in ATE (tartanvo + gt-scale) on the real KITTI
    clip and on the mean of the held-out renders, and below constant velocity on every held-out world."""
    kitti = json.loads((DOCS / "kitti_baselines" / "results.json").read_text())
    assert kitti["clip"].endswith("kitti_odom_06_clip")
    assert _ate(kitti["results"], "CUVO") < _ate(kitti["results"], "classical (ORB + E)")
    synthetic = json.loads((DOCS / "synthetic_baselines" / "results.json").read_text())
    assert _ate(synthetic["mean"], "CUVO") < _ate(synthetic["mean"], "classical (ORB + E)")
    assert len(synthetic["sequences"]) == 5
    for name, world in synthetic["sequences"].items():
        assert _ate(world["results"], "CUVO") < _ate(world["results"], "constant velocity"), name
