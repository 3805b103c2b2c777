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
