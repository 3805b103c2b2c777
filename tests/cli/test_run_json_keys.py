"""run.json has the same keys whoever runs: `cuvo run`, `cuvo demo` and `cuvo.VO.run(...).save()` describe a
run with the one builder of the run service."""

from __future__ import annotations

import json

import numpy as np
import pytest

import cuvo
from cuvo.cli.main import main

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """A random model of the bundled architecture (112x160), saved as a checkpoint."""
    from cuvo.weights.build_bundled import bundled_config
    from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint

    return save_cuvo_checkpoint(load_cuvo("random", config=bundled_config()),
                                tmp_path_factory.mktemp("w") / "w.safetensors")


def test_run_demo_and_the_api_write_the_same_keys(shared_dir, weights, tmp_path, capsys):
    clip = shared_dir / "data" / "kitti_odom_06_clip"
    P0 = np.loadtxt(clip / "calib.txt")[0].reshape(3, 4)
    intrinsics = (P0[0, 0], P0[1, 1], P0[0, 2], P0[1, 2])
    fast = ["--weights", str(weights), "--no-progress"]
    assert main(["run", "--input", str(clip / "image_0"), "--intrinsics", ",".join(map(str, intrinsics)),
                 "--max-frames", "3", "--gt", str(clip / "poses.txt"), "--out", str(tmp_path / "run"), *fast]) == 0
    assert main(["demo", "--quick", "--frames", "3", "--out", str(tmp_path / "demo"), *fast]) == 0
    capsys.readouterr()
    result = cuvo.VO(str(weights)).run(str(clip / "image_0"), intrinsics=intrinsics, max_frames=3)
    result.save(tmp_path / "api", plot=False)
    records = {name: json.loads(path.read_text()) for name, path in (
        ("cuvo run", tmp_path / "run" / "run.json"), ("cuvo demo", tmp_path / "demo" / "cuvo" / "run.json"),
        ("cuvo.VO", tmp_path / "api" / "run.json"))}
    keys = {name: list(record) for name, record in records.items()}
    assert keys["cuvo run"] == keys["cuvo demo"] == keys["cuvo.VO"], keys
    assert [records[name]["command"] for name in records] == ["cuvo run", "cuvo demo", "cuvo.VO.run"]
    for record in records.values():  # what the API's copy used to leave out
        assert record["intrinsics"] and record["precision"] == "fp32" and record["refine"] is False
        assert record["flow"] == "model" and record["network_size"] == [112, 160] and record["complete"]
    assert records["cuvo run"]["open_args"]["input"] == str((clip / "image_0").resolve())
