"""COLMAP and nerfstudio export: read back with pycolmap (poses, camera, the projection of a point), the
nerfstudio OpenGL-axes convention round-tripped, and `cuvo run --export` end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cuvo.errors import UserError
from cuvo.vo.export_formats import (
    OPENCV_TO_OPENGL,
    export_poses,
    read_nerfstudio_poses,
    write_colmap,
    write_nerfstudio,
)

K = (300.0, 301.0, 279.5, 149.5)
SIZE = (300, 560)


def random_poses(n=5, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.from_rotvec(rng.normal(0, 0.6, (n, 3))).as_matrix()
    poses[:, :3, 3] = rng.normal(0, 2.0, (n, 3))
    return poses


def project_ours(T_w_c, point_w):
    """Pixel of a world point with our intrinsics (pixel centres at integer coordinates)."""
    p_c = np.linalg.inv(T_w_c) @ np.append(point_w, 1.0)
    fx, fy, cx, cy = K
    return np.array([fx * p_c[0] / p_c[2] + cx, fy * p_c[1] / p_c[2] + cy])


def test_colmap_model_reads_back_with_pycolmap(tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    poses = random_poses()
    names = [f"{k:06d}.png" for k in range(len(poses))]
    model = write_colmap(tmp_path, poses, K, SIZE, [f"/data/frames/{n}" for n in names])
    assert model == tmp_path / "sparse" / "0"
    rec = pycolmap.Reconstruction(str(model))
    assert len(rec.images) == len(poses) and len(rec.cameras) == 1 and len(rec.points3D) == 0
    camera = rec.cameras[1]
    assert camera.model == pycolmap.CameraModelId.PINHOLE and (camera.height, camera.width) == SIZE
    np.testing.assert_allclose(camera.params, [K[0], K[1], K[2] + 0.5, K[3] + 0.5])
    point_w = np.array([0.3, -0.2, 0.0])
    projected = 0
    for image_id, image in rec.images.items():
        k = image_id - 1
        assert image.name == names[k]
        cam_from_world = image.cam_from_world().matrix()
        np.testing.assert_allclose(cam_from_world, np.linalg.inv(poses[k])[:3], atol=1e-12)
        # a world point lands on the same pixel centre in both conventions (COLMAP's centres are at +0.5)
        p_c = cam_from_world @ np.append(point_w, 1.0)
        if p_c[2] > 0.1:
            colmap_px = camera.img_from_cam(p_c[None])[0]
            np.testing.assert_allclose(colmap_px - 0.5, project_ours(poses[k], point_w), atol=1e-9)
            projected += 1
    assert projected >= 2


def test_nerfstudio_transforms_round_trip_the_opengl_axes(tmp_path):
    poses = random_poses(seed=1)
    frames = tmp_path / "images"
    paths = [frames / f"{k}.png" for k in range(len(poses))]
    target = write_nerfstudio(tmp_path, poses, K, SIZE, paths)
    data = json.loads(target.read_text())
    assert data["camera_model"] == "OPENCV" and (data["h"], data["w"]) == SIZE
    assert (data["fl_x"], data["fl_y"], data["cx"], data["cy"]) == (K[0], K[1], K[2] + 0.5, K[3] + 0.5)
    assert [f["file_path"] for f in data["frames"]] == [f"images/{k}.png" for k in range(len(poses))]
    np.testing.assert_allclose(read_nerfstudio_poses(target), poses, atol=1e-12)
    for T, frame in zip(poses, data["frames"]):
        M = np.asarray(frame["transform_matrix"])
        np.testing.assert_allclose(M[:3, 3], T[:3, 3])  # same camera centre
        # OpenGL looks down -z and has y up: -z_gl = z_cv (forward), y_gl = -y_cv (OpenCV's y points down)
        np.testing.assert_allclose(-M[:3, 2], T[:3, 2], atol=1e-12)
        np.testing.assert_allclose(M[:3, 1], -T[:3, 1], atol=1e-12)
        np.testing.assert_allclose(M[:3, 0], T[:3, 0], atol=1e-12)
        assert np.linalg.det(M[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_array_equal(OPENCV_TO_OPENGL @ OPENCV_TO_OPENGL, np.eye(4))


def test_existing_files_are_kept_and_bad_input_is_refused(tmp_path):
    poses = random_poses(2)
    write_nerfstudio(tmp_path, poses, K, SIZE)
    with pytest.raises(UserError, match="transforms.json exists"):
        write_nerfstudio(tmp_path, poses, K, SIZE)
    with pytest.raises(UserError, match="export format must be one of colmap, nerfstudio"):
        export_poses(tmp_path, "ply", poses, K, SIZE)
    with pytest.raises(UserError, match="1 image paths for 2 poses"):
        write_colmap(tmp_path / "c", poses, K, SIZE, ["a.png"])
    with pytest.raises(UserError, match=r"poses must be \(N,4,4\)"):
        write_colmap(tmp_path / "d", np.eye(4), K, SIZE)


@pytest.mark.usefixtures("one_thread")
def test_cuvo_run_export_writes_both_formats(tmp_path, capsys):
    pycolmap = pytest.importorskip("pycolmap")
    import cv2

    from cuvo.cli.main import main
    from cuvo.trajectory.io import read_trajectory

    rng = np.random.default_rng(0)
    folder = tmp_path / "frames"
    folder.mkdir()
    texture = cv2.resize(rng.integers(0, 255, (30, 56, 3), dtype=np.uint8), (560, 300), interpolation=cv2.INTER_CUBIC)
    for k in range(3):
        cv2.imwrite(str(folder / f"{k}.png"), np.roll(texture, 3 * k, axis=1))
    out = tmp_path / "out"
    rc = main(["run", "--input", str(folder), "--intrinsics", ",".join(map(str, K)), "--out", str(out),
               "--weights", "random", "--size", "288x544", "--flow-iters", "1", "--no-progress", "--no-plot",
               "--export", "colmap", "--export", "nerfstudio"])
    assert rc == 0, capsys.readouterr().err
    est = read_trajectory(out / "trajectory.txt", "tum")
    rec = pycolmap.Reconstruction(str(out / "colmap" / "sparse" / "0"))
    for image in rec.images.values():
        np.testing.assert_allclose(np.linalg.inv(est.T_w_c[image.image_id - 1])[:3], image.cam_from_world().matrix(),
                                   atol=1e-7)  # the TUM file holds 9 decimals
    assert sorted(i.name for i in rec.images.values()) == ["0.png", "1.png", "2.png"]
    transforms = json.loads((out / "nerfstudio" / "transforms.json").read_text())
    assert [f["file_path"] for f in transforms["frames"]] == [str((folder / f"{k}.png").resolve()) for k in range(3)]
    np.testing.assert_allclose(read_nerfstudio_poses(out / "nerfstudio" / "transforms.json"), est.T_w_c, atol=1e-7)
