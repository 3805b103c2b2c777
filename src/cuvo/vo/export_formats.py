"""A run's camera and poses for mapping tools: COLMAP text models and nerfstudio `transforms.json`.

COLMAP (`<out>/sparse/0/`, the layout COLMAP and nerfstudio's `colmap` data parser read):
- `cameras.txt`: one `PINHOLE` camera `1 PINHOLE W H fx fy cx cy` (the frames' intrinsics; COLMAP's pixel
  centres are at +0.5, so `cx, cy` are written +0.5 from ours, docs/design.md §2: centres at integer coordinates);
- `images.txt`: per frame `IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME` with the world-to-camera pose
  `T_c_w = inv(T_w_c)` (COLMAP's camera axes are OpenCV's), followed by an empty 2D-points line;
- `points3D.txt`: empty (VO gives no points).
nerfstudio (`<out>/transforms.json`): `fl_x fl_y cx cy w h camera_model "OPENCV"` and per frame
`file_path` (relative to the file when possible) and `transform_matrix`, the camera-to-world pose in OpenGL
camera axes (x right, y up, z backward): `T_w_c @ diag(1, -1, -1, 1)`. nerfstudio's own pixel-centre
convention is COLMAP's (+0.5), so `cx, cy` get the same shift.

Monocular VO poses are up to one global scale (see the run's `scale`); both tools accept that.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from cuvo.data.calibration_formats import COLMAP_PIXEL_CENTRE_SHIFT as PIXEL_CENTRE_SHIFT
from cuvo.errors import UserError

FORMATS = ("colmap", "nerfstudio")
OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])
"""Right-multiplied onto `T_w_c` (OpenCV camera axes) gives the OpenGL-axes camera-to-world (its own inverse)."""


def _check_poses(T_w_c) -> np.ndarray:
    poses = np.asarray(T_w_c, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) == 0:
        raise UserError(f"poses must be (N,4,4) camera-to-world, got shape {poses.shape}")
    if not np.isfinite(poses).all():
        raise UserError("poses hold non-finite values")
    return poses


def rotation_to_quaternion_wxyz(R: np.ndarray) -> np.ndarray:
    """(3,3) rotation -> (qw, qx, qy, qz), qw >= 0 (COLMAP's order)."""
    import torch

    from cuvo.geometry.quaternion import matrix_to_quaternion_wxyz

    return matrix_to_quaternion_wxyz(torch.tensor(np.array(R, dtype=np.float64))).numpy()


def colmap_images(T_w_c, names) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """[(q_wxyz of R_c_w, t_c_w, name)] per frame: COLMAP's world-to-camera poses."""
    out = []
    for T, name in zip(_check_poses(T_w_c), names):
        T_c_w = np.linalg.inv(T)
        out.append((rotation_to_quaternion_wxyz(T_c_w[:3, :3]), T_c_w[:3, 3], str(name)))
    return out


def nerfstudio_transforms(T_w_c, intrinsics, image_size: tuple[int, int], file_paths) -> dict:
    """The `transforms.json` content (see the module docstring)."""
    fx, fy, cx, cy = (float(v) for v in np.asarray(intrinsics, dtype=np.float64).reshape(4))
    height, width = (int(v) for v in image_size)
    frames = [{"file_path": str(path), "transform_matrix": (T @ OPENCV_TO_OPENGL).tolist()}
              for T, path in zip(_check_poses(T_w_c), file_paths)]
    return {"camera_model": "OPENCV", "fl_x": fx, "fl_y": fy, "cx": cx + PIXEL_CENTRE_SHIFT,
            "cy": cy + PIXEL_CENTRE_SHIFT, "w": width, "h": height, "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
            "frames": frames}


def read_nerfstudio_poses(path: str | os.PathLike) -> np.ndarray:
    """(N,4,4) `T_w_c` in OpenCV camera axes from a `transforms.json` (the inverse of the export's convention)."""
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    return np.stack([np.asarray(f["transform_matrix"], dtype=np.float64) @ OPENCV_TO_OPENGL for f in data["frames"]])


def _names(count: int, image_paths) -> list[Path]:
    if image_paths is None:
        return [Path(f"frame_{k:06d}.png") for k in range(count)]
    paths = [Path(p) for p in image_paths]
    if len(paths) < count:
        raise UserError(f"{len(paths)} image paths for {count} poses")
    return paths[:count]


def _check_target(paths: list[Path], overwrite: bool) -> None:
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        raise UserError(f"{existing[0]} exists; pass --overwrite (or overwrite=True) or another folder")


def write_colmap(folder, T_w_c, intrinsics, image_size: tuple[int, int], image_paths=None,
                 overwrite: bool = False) -> Path:
    """COLMAP text model in `folder/sparse/0/` (see the module docstring); image names are the files' names
    (COLMAP's `--image_path` is then their folder). Returns the model folder."""
    model = Path(folder) / "sparse" / "0"
    files = [model / "cameras.txt", model / "images.txt", model / "points3D.txt"]
    _check_target(files, overwrite)
    poses = _check_poses(T_w_c)
    names = [p.name for p in _names(len(poses), image_paths)]
    fx, fy, cx, cy = (float(v) for v in np.asarray(intrinsics, dtype=np.float64).reshape(4))
    height, width = (int(v) for v in image_size)
    model.mkdir(parents=True, exist_ok=True)
    files[0].write_text("# Camera list with one line of data per camera:\n"
                        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                        f"1 PINHOLE {width} {height} {fx!r} {fy!r} {cx + PIXEL_CENTRE_SHIFT!r} "
                        f"{cy + PIXEL_CENTRE_SHIFT!r}\n", encoding="utf-8")
    lines = ["# Image list with two lines of data per image:",
             "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
             "#   POINTS2D[] as (X, Y, POINT3D_ID)"]
    for k, (q, t, name) in enumerate(colmap_images(poses, names), 1):
        lines.append(f"{k} " + " ".join(repr(float(v)) for v in (*q, *t)) + f" 1 {name}")
        lines.append("")
    files[1].write_text("\n".join(lines) + "\n", encoding="utf-8")
    files[2].write_text("# 3D point list (empty: visual odometry gives no points)\n", encoding="utf-8")
    return model


def write_nerfstudio(folder, T_w_c, intrinsics, image_size: tuple[int, int], image_paths=None,
                     overwrite: bool = False) -> Path:
    """`folder/transforms.json` (see the module docstring); `file_path` is relative to `folder` when the
    images are below it, else absolute. Returns the file."""
    folder = Path(folder)
    target = folder / "transforms.json"
    _check_target([target], overwrite)
    poses = _check_poses(T_w_c)
    paths = _names(len(poses), image_paths)
    folder.mkdir(parents=True, exist_ok=True)
    base = folder.resolve()
    rel = []
    for p in paths:
        absolute = p if p.is_absolute() else Path.cwd() / p
        try:
            rel.append(absolute.resolve().relative_to(base).as_posix())
        except ValueError:
            rel.append(str(absolute.resolve()) if image_paths is not None else p.as_posix())
    data = nerfstudio_transforms(poses, intrinsics, image_size, rel)
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, target)
    return target


def export_poses(folder, fmt: str, T_w_c, intrinsics, image_size: tuple[int, int], image_paths=None,
                 overwrite: bool = False) -> Path:
    """`write_colmap` or `write_nerfstudio` by name."""
    fmt = str(fmt).lower()
    if fmt == "colmap":
        return write_colmap(folder, T_w_c, intrinsics, image_size, image_paths, overwrite)
    if fmt == "nerfstudio":
        return write_nerfstudio(folder, T_w_c, intrinsics, image_size, image_paths, overwrite)
    raise UserError(f"export format must be one of {', '.join(FORMATS)}, got {fmt!r}")
