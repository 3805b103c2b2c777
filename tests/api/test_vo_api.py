"""`cuvo.VO`: every input kind gives the runner's numbers; streaming equals sequence mode; save/plot; errors;
the README example as written."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

import cuvo
from cuvo.errors import UserError
from cuvo.trajectory.io import read_trajectory
from cuvo.vo.runner import VORunner
from cuvo.vo.writer import read_uncertainty

pytestmark = pytest.mark.usefixtures("one_thread")

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def reference(model, frames, size, intrinsics):
    """The runner's own result on the frames (timestamps = index)."""
    return VORunner(model, intrinsics, size=size).run(list(frames))


def test_public_names_are_exported():
    assert {"VO", "VOResult", "Trajectory", "load_cuvo", "save_pretrained", "export_poses"} <= set(cuvo.__all__)
    assert cuvo.VO is __import__("cuvo.api").api.VO
    assert cuvo.Trajectory is __import__("cuvo.trajectory").trajectory.Trajectory
    with pytest.raises(AttributeError):
        cuvo.no_such_name


def test_every_input_kind_gives_the_runners_poses(vo, reference, frames, frame_folder, intrinsics):
    expected = np.asarray(reference.trajectory.T_w_c)
    paths = sorted(frame_folder.glob("*.png"))
    inputs = {
        "folder": str(frame_folder),
        "path list": [str(p) for p in paths],
        "Path list": paths,
        "list of arrays": list(frames),
        "(N,H,W,3) array": np.stack(frames),
        "(N,3,H,W) tensor": torch.from_numpy(np.stack(frames)).permute(0, 3, 1, 2).float(),
    }
    for what, source in inputs.items():
        result = vo.run(source, intrinsics=intrinsics)
        assert isinstance(result, cuvo.VOResult)
        # PNG round trip is lossless, so file inputs see the same pixels as the arrays
        np.testing.assert_allclose(result.poses, expected, atol=1e-9, err_msg=what)
        np.testing.assert_array_equal(result.timestamps, np.arange(4.0))
        assert result.image_size == (300, 560) and result.intrinsics.tolist() == list(intrinsics)
        assert result.uncertainty.shape == (3, 7)
        np.testing.assert_allclose(result.pose_uncertainty, reference.pose_uncertainty, rtol=1e-6, err_msg=what)
        np.testing.assert_allclose(result.flow_uncertainty, reference.flow_uncertainty, rtol=1e-6, err_msg=what)
    assert vo.run(paths, intrinsics=intrinsics).image_paths == paths
    assert vo.run(np.stack(frames), intrinsics=intrinsics).image_paths is None


def test_intrinsics_forms_timestamps_and_max_frames(vo, reference, frames, tmp_path, intrinsics):
    calib = tmp_path / "calib.txt"
    calib.write_text(" ".join(str(v) for v in intrinsics) + "\n")
    expected = np.asarray(reference.trajectory.T_w_c)
    for form in (np.array(intrinsics), ",".join(str(v) for v in intrinsics), str(calib)):
        np.testing.assert_allclose(vo.run(frames, intrinsics=form).poses, expected, atol=1e-9)
    result = vo.run(frames, intrinsics=intrinsics, fps=20)
    np.testing.assert_allclose(result.timestamps, [0.0, 0.05, 0.1, 0.15])
    result = vo.run(frames, intrinsics=intrinsics, timestamps=[1.0, 1.5, 2.0, 2.5], max_frames=3)
    assert len(result) == 3 and result.timestamps.tolist() == [1.0, 1.5, 2.0]
    np.testing.assert_allclose(result.poses, expected[:3], atol=1e-9)


def test_streaming_equals_sequence_mode(vo, reference, frames, intrinsics):
    poses = [vo.step(frame, intrinsics=intrinsics if k == 0 else None) for k, frame in enumerate(frames)]
    np.testing.assert_array_equal(poses[0], np.eye(4))
    expected = np.asarray(reference.trajectory.T_w_c)
    # streaming runs one pair per forward, sequence mode batches: equal up to float rounding
    np.testing.assert_allclose(np.stack(poses), expected, atol=1e-6)
    assert vo.last is not None and vo.last.index == 2
    streamed = vo.result()
    assert len(streamed) == 4 and streamed.uncertainty.shape == (3, 7)
    np.testing.assert_allclose(streamed.flow_uncertainty, reference.flow_uncertainty, rtol=1e-5)
    vo.reset()
    np.testing.assert_array_equal(vo.step(frames[2], timestamp=7.0, intrinsics=intrinsics), np.eye(4))
    assert vo.result().timestamps.tolist() == [7.0]


def test_save_writes_the_run_files_and_keeps_existing_ones(vo, frames, tmp_path, intrinsics):
    result = vo.run(frames, intrinsics=intrinsics, fps=10)
    out = result.save(tmp_path / "out")
    est = read_trajectory(out / "trajectory.txt", "tum")
    np.testing.assert_allclose(est.T_w_c, result.poses, atol=1e-8)
    np.testing.assert_allclose(est.timestamps, result.timestamps)
    times, values = read_uncertainty(out / "uncertainty.txt")
    np.testing.assert_allclose(times, result.timestamps[1:])
    np.testing.assert_allclose(values[:, 6], result.flow_uncertainty, rtol=1e-5)
    meta = json.loads((out / "run.json").read_text())
    assert meta["complete"] and meta["frames"] == 4 and meta["intrinsics"] == list(intrinsics)
    assert (out / "trajectory.png").stat().st_size > 5_000
    with pytest.raises(UserError, match="exists"):
        result.save(out)
    before = (out / "trajectory.txt").read_text()
    result.save(out, fmt="kitti", plot=False, overwrite=True)
    assert (out / "trajectory.txt").read_text() != before and (out / "times.txt").is_file()


def test_plot_draws_the_trajectory(vo, frames, intrinsics):
    result = vo.run(frames, intrinsics=intrinsics)
    fig = result.plot()
    lines = fig.axes[0].get_lines()
    assert lines, "no curve drawn"
    xs = np.concatenate([line.get_xdata() for line in lines])
    assert len(xs) >= 4
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_bad_inputs_are_one_line_errors(vo, frames, tmp_path, intrinsics):
    with pytest.raises(UserError, match="intrinsics needed"):
        vo.run(frames)
    with pytest.raises(UserError, match="no such folder"):
        vo.run(str(tmp_path / "missing"), intrinsics=intrinsics)
    with pytest.raises(UserError, match="at least 2"):
        vo.run(frames[:1], intrinsics=intrinsics)
    with pytest.raises(UserError, match=r"\(N,H,W\)"):
        vo.run(np.zeros((3, 4)), intrinsics=intrinsics)
    with pytest.raises(UserError, match="cannot read frames"):
        vo.run(42, intrinsics=intrinsics)
    with pytest.raises(UserError, match="topic applies to ROS bags"):
        vo.run(str(tmp_path), intrinsics=intrinsics, topic="/cam")
    with pytest.raises(UserError, match="needs the intrinsics"):
        vo.reset() or vo.step(frames[0])
    with pytest.raises(UserError, match="no frames streamed"):
        vo.result()


def _readme_python_block() -> str:
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "the README has no python example"
    return blocks[0]


def test_readme_three_line_example_runs_as_written(tmp_path, monkeypatch, frames):
    """The README's Python example, executed verbatim in a folder holding `frames/` (the bundled model)."""
    import cv2

    code = _readme_python_block()
    assert code.count("\n") <= 6 and "cuvo.VO(" in code and ".run(" in code
    (tmp_path / "frames").mkdir()
    for k, frame in enumerate(frames[:3]):
        cv2.imwrite(str(tmp_path / "frames" / f"{k}.png"), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    result = namespace["result"]
    assert isinstance(result, cuvo.VOResult) and len(result) == 3
    assert result.metadata["weights"]["sha256"] == cuvo.load_cuvo.__globals__["REGISTRY"]["cuvo_synthetic"].sha256
    # the camera moves towards the textured plane: unit-scale steps, each of length 1
    np.testing.assert_allclose(result.trajectory.step_lengths, 1.0, atol=1e-9)


def test_result_export_uses_the_input_files(vo, frame_folder, tmp_path, intrinsics):
    from cuvo.vo.export_formats import read_nerfstudio_poses

    result = vo.run(frame_folder, intrinsics=intrinsics)
    target = result.export(tmp_path / "ns", "nerfstudio")
    data = json.loads(target.read_text())
    assert [f["file_path"] for f in data["frames"]] == [str(p.resolve()) for p in sorted(frame_folder.glob("*.png"))]
    np.testing.assert_allclose(read_nerfstudio_poses(target), result.poses, atol=1e-12)
    images = (result.export(tmp_path / "colmap", "colmap") / "images.txt").read_text()
    assert "000003.png" in images
