"""The committed baseline tables (docs/experiments/) are of the bundled model that ships: their recorded
weights hash is the registered one, so re-running the recorded command reproduces them."""

import json
from pathlib import Path

import pytest

from cuvo.weights.bundled import DEFAULT_BUNDLED, REGISTRY

DOCS = Path(__file__).resolve().parents[2] / "docs" / "experiments"


FOLDERS = ["real_validation", "kitti_baselines", "synthetic_baselines", "error_sources", "flow_epe"]


@pytest.mark.parametrize("folder", FOLDERS)
def test_committed_tables_record_the_bundled_weights(folder):
    record = json.loads((DOCS / folder / "results.json").read_text())
    weights = record["weights"]
    if folder == "real_validation":  # the shipped model first; the others are the rows it was chosen against
        weights = {"CUVO": weights["CUVO"]}
    entries = weights.values() if isinstance(weights, dict) and "sha256" not in weights else [weights]
    assert [w["sha256"] for w in entries] == [REGISTRY[DEFAULT_BUNDLED].sha256] * len(entries)
    assert record["argv"][:2] == ["experiment", folder.replace("_", "-")]


def _ate(results: dict, method: str) -> float:
    return results[method]["tartanvo+gt-scale"]["ate_rmse"]


def test_the_bundled_model_was_chosen_on_validation_and_meets_its_targets():
    """Read from the committed validation run of the shipped weights (tied to the file above): the model is the
    best of the models in that run by the selection rule (targets met, then the score S), and on the real
    validation clips it meets the targets the model card claims: on KITTI 06 an ATE (tartanvo + gt-scale) at
    most the classical VO's, and on both clips a per-frame RPE rotation at most twice the classical VO's.
    TUM fr1/rpy's ATE target is not met (0.009 against 0.008 m), as the model card says."""
    from cuvo.experiments.real_validation import VALIDATION_CLIPS

    record = json.loads((DOCS / "real_validation" / "results.json").read_text())
    assert record["clips"] == list(VALIDATION_CLIPS) and list(record["weights"])[0] == "CUVO"
    selection = record["selection"]
    best = min(selection, key=lambda name: (-selection[name]["targets_met"], selection[name]["score"]))
    assert best == "CUVO" and len(selection) >= 2
    targets = record["targets"]
    assert targets["kitti_odom_06_clip"]["ate_met"]
    assert all(t["rot_met"] for t in targets.values())
    assert not targets["tum_fr1_rpy_clip"]["ate_met"]  # the card's stated miss; a better model changes this line


def test_the_committed_baseline_tables_hold_what_the_model_card_says():
    """The test tables (not used to choose): on the real KITTI clip pure CUVO is below the classical VO; on the
    held-out renders it is below constant velocity on every world (and, as the card says, above the classical
    VO on their mean)."""
    kitti = json.loads((DOCS / "kitti_baselines" / "results.json").read_text())
    assert kitti["clip"].endswith("kitti_odom_06_clip")
    assert _ate(kitti["results"], "CUVO") < _ate(kitti["results"], "classical (ORB + E)")
    synthetic = json.loads((DOCS / "synthetic_baselines" / "results.json").read_text())
    assert len(synthetic["sequences"]) == 5
    for name, world in synthetic["sequences"].items():
        assert _ate(world["results"], "CUVO") < _ate(world["results"], "constant velocity"), name
    assert _ate(synthetic["mean"], "CUVO") > _ate(synthetic["mean"], "classical (ORB + E)")
