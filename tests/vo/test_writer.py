"""Incremental trajectory / uncertainty files: valid after every frame, readable by cuvo.trajectory.io."""

import json

import numpy as np
import pytest

from cuvo.errors import UserError
from cuvo.trajectory.io import read_kitti, read_tum
from cuvo.vo.writer import RunWriter, TrajectoryWriter, check_output_dir, read_uncertainty


def _poses(n, seed=0):
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    T = np.stack([np.eye(4)] * n)
    T[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.5, size=(n, 3))).as_matrix()
    T[:, :3, 3] = rng.normal(scale=3.0, size=(n, 3))
    return T


@pytest.mark.parametrize("fmt", ["tum", "kitti"])
def test_each_line_is_on_disk_as_soon_as_it_is_written(tmp_path, fmt):
    poses = _poses(4)
    path = tmp_path / "traj.txt"
    writer = TrajectoryWriter(path, fmt)
    for k, T in enumerate(poses):
        writer.write(0.1 * k + 5.0, T)
        # read back while the writer is still open: the prefix written so far is a valid file
        traj = read_tum(path) if fmt == "tum" else read_kitti(path, times_path=tmp_path / "times.txt")
        assert len(traj) == k + 1
        np.testing.assert_allclose(traj.T_w_c, poses[: k + 1], atol=1e-8)
        np.testing.assert_allclose(traj.timestamps, 5.0 + 0.1 * np.arange(k + 1), atol=1e-6)
    writer.close()


def test_writer_rejects_bad_input(tmp_path):
    with pytest.raises(UserError, match="format"):
        TrajectoryWriter(tmp_path / "x.txt", "euroc")
    writer = TrajectoryWriter(tmp_path / "x.txt")
    with pytest.raises(ValueError, match="finite"):
        writer.write(0.0, np.full((4, 4), np.nan))
    writer.close()


def test_run_writer_files_and_metadata(tmp_path):
    poses = _poses(3)
    with RunWriter(tmp_path / "out", "tum", metadata={"sequence": "s"}) as run:
        assert json.loads(run.meta_path.read_text())["complete"] is False
        run.write_frame(0.0, poses[0], first=True)
        run.write_frame(1.0, poses[1], np.arange(6.0), 1.5)
        run.write_frame(2.0, poses[2], None, 2.5)
    meta = json.loads((tmp_path / "out" / "run.json").read_text())
    assert meta["complete"] is True and meta["frames"] == 3 and meta["sequence"] == "s"
    t, values = read_uncertainty(tmp_path / "out" / "uncertainty.txt")
    np.testing.assert_allclose(t, [1.0, 2.0])
    np.testing.assert_allclose(values[0], [0, 1, 2, 3, 4, 5, 1.5])
    assert np.isnan(values[1, :6]).all() and values[1, 6] == 2.5
    assert len(read_tum(tmp_path / "out" / "trajectory.txt")) == 3


def test_interrupted_run_keeps_its_frames(tmp_path):
    poses = _poses(5)
    with pytest.raises(KeyboardInterrupt):
        with RunWriter(tmp_path, "kitti") as run:
            for k in range(5):
                if k == 3:
                    raise KeyboardInterrupt
                run.write_frame(float(k), poses[k], np.ones(6), 1.0, first=k == 0)
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["complete"] is False and meta["frames"] == 3
    np.testing.assert_allclose(read_kitti(tmp_path / "trajectory.txt").T_w_c, poses[:3], atol=1e-8)


def test_output_folder_checks(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(UserError, match="not a folder"):
        check_output_dir(blocker)
    with pytest.raises(UserError, match="cannot create"):
        check_output_dir(blocker / "sub")
    assert check_output_dir(tmp_path / "a" / "b").is_dir()
