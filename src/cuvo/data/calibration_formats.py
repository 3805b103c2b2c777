"""Calibration files as other tools write them, read into a `Camera`.

- ROS `camera_info` YAML, as `camera_calibration` writes it (`image_width`, `image_height`, `camera_matrix:
  {rows, cols, data}`, `distortion_model`, `distortion_coefficients: {data}`), and a `CameraInfo` message as
  `rostopic echo` / `ros2 topic echo` prints it (`width`, `height`, `K`/`k`, `D`/`d`, `distortion_model`);
- Kalibr `camchain.yaml` (`cam0: {camera_model: pinhole, intrinsics: [fu, fv, pu, pv], distortion_model:
  radtan | equidistant, distortion_coeffs, resolution: [w, h]}`; the first camera, or `camera=` by name);
- OpenCV `FileStorage` YAML as ORB-SLAM 2/3 and pySLAM write it (`%YAML:1.0`, `Camera.fx` ... or ORB-SLAM 3's
  `Camera1.fx` ..., `Camera.type: "PinHole" | "KannalaBrandt8"`, `Camera.k1 k2 p1 p2 [k3]` or `Camera1.k1..k4`),
  and OpenCV's own calibration output (`camera_matrix: !!opencv-matrix`, `distortion_coefficients`);
- COLMAP `cameras.txt` (`CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]`; PINHOLE, SIMPLE_PINHOLE, SIMPLE_RADIAL,
  RADIAL, OPENCV, OPENCV_FISHEYE, FULL_OPENCV). COLMAP puts pixel centres at half-integers, so its principal
  point is ours + `COLMAP_PIXEL_CENTRE_SHIFT`.

`detect(data)` tells which layout a parsed YAML mapping has; `calibration_from_mapping` reads it into a
`Calibration` (plain numbers: `cuvo.data.cameras` makes the `Camera` and checks the values). Every reader raises
`DataFormatError` naming the file and the key.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from cuvo.errors import DataFormatError

COLMAP_PIXEL_CENTRE_SHIFT = 0.5
"""COLMAP / nerfstudio principal point = ours + 0.5 (their pixel centres are at half-integers)."""
COLMAP_MODELS = {
    # name: (parameter names, distortion model)
    "SIMPLE_PINHOLE": (("f", "cx", "cy"), None),
    "PINHOLE": (("fx", "fy", "cx", "cy"), None),
    "SIMPLE_RADIAL": (("f", "cx", "cy", "k1"), "radtan"),
    "RADIAL": (("f", "cx", "cy", "k1", "k2"), "radtan"),
    "OPENCV": (("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"), "radtan"),
    "FULL_OPENCV": (("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"), "radtan"),
    "OPENCV_FISHEYE": (("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"), "equidistant"),
}
"""The COLMAP camera models read, with their parameter order (COLMAP's `src/colmap/sensor/models.h`)."""
ROS_MODELS = {"plumb_bob": "radtan", "rational_polynomial": "radtan", "equidistant": "equidistant"}


@dataclass(frozen=True)
class Calibration:
    """A pinhole camera as a calibration file gives it (our pixel convention: centres at integer coordinates)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None
    height: int | None
    distortion: tuple[float, ...]
    """OpenCV's order for `distortion_model` (empty: none)."""
    distortion_model: str | None


class _OpenCVLoader(yaml.SafeLoader):
    """YAML with OpenCV's `!!opencv-matrix` nodes (a mapping of rows, cols, dt, data)."""


def _opencv_matrix(loader, node):
    m = loader.construct_mapping(node, deep=True)
    return {"rows": m.get("rows"), "cols": m.get("cols"), "data": m.get("data")}


_OpenCVLoader.add_constructor("tag:yaml.org,2002:opencv-matrix", _opencv_matrix)


def load_yaml(text: str, path: str | os.PathLike):
    """YAML as ROS, Kalibr and OpenCV `FileStorage` write it: the `%YAML:1.0` directive (which PyYAML refuses)
    dropped and `!!opencv-matrix` nodes read as {rows, cols, data}."""
    lines = [ln for ln in text.splitlines() if not ln.startswith("%YAML")]
    try:
        return yaml.load("\n".join(lines), Loader=_OpenCVLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise DataFormatError(path, f"not valid YAML ({exc})") from None


def detect(data: dict) -> str | None:
    """The layout of a parsed calibration mapping: "ros", "ros_message", "kalibr", "opencv", or None."""
    if "camera_matrix" in data and ("image_width" in data or "distortion_model" in data):
        return "ros"
    if "camera_matrix" in data:
        return "opencv"
    if any(k in data for k in ("K", "k")) and any(k in data for k in ("D", "d")) and "width" in data:
        return "ros_message"
    if any(isinstance(v, dict) and "intrinsics" in v and "camera_model" in v for v in data.values()):
        return "kalibr"
    if any(f"{prefix}.fx" in data for prefix in ("Camera", "Camera1")):
        return "opencv"
    return None


def _numbers(value, path, key: str, count: int | None = None) -> list[float]:
    if isinstance(value, dict):
        value = value.get("data")
    try:
        numbers = [float(v) for v in value]
    except (TypeError, ValueError):
        raise DataFormatError(path, f"'{key}' must be a list of numbers") from None
    if count is not None and len(numbers) != count:
        raise DataFormatError(path, f"'{key}' must hold {count} numbers, got {len(numbers)}")
    return numbers


def _camera(fx, fy, cx, cy, width, height, distortion, model, path) -> Calibration:
    distortion = tuple(float(v) for v in distortion or ())
    if not any(distortion):
        distortion, model = (), None
    try:
        size = (int(width) if width else None, int(height) if height else None)
    except (TypeError, ValueError):
        raise DataFormatError(path, f"image size must be whole numbers, got {width!r} x {height!r}") from None
    return Calibration(float(fx), float(fy), float(cx), float(cy), *size, distortion, model)


def _ros(data: dict, path) -> Calibration:
    K = _numbers(data["camera_matrix"], path, "camera_matrix", 9)
    model = str(data.get("distortion_model", "plumb_bob")).strip().lower()
    if model not in ROS_MODELS:
        raise DataFormatError(path, f"distortion_model '{model}' is not one of {', '.join(ROS_MODELS)}")
    D = _numbers(data.get("distortion_coefficients") or [], path, "distortion_coefficients")
    return _camera(K[0], K[4], K[2], K[5], data.get("image_width"), data.get("image_height"), D[:8],
                   ROS_MODELS[model], path)


def _ros_message(data: dict, path) -> Calibration:
    K = _numbers(data.get("K", data.get("k")), path, "K", 9)
    D = _numbers(data.get("D", data.get("d")) or [], path, "D")
    model = str(data.get("distortion_model", "plumb_bob")).strip().lower() or "plumb_bob"
    if model not in ROS_MODELS:
        raise DataFormatError(path, f"distortion_model '{model}' is not one of {', '.join(ROS_MODELS)}")
    return _camera(K[0], K[4], K[2], K[5], data.get("width") or None, data.get("height") or None, D[:8],
                   ROS_MODELS[model], path)


def _kalibr(data: dict, path, camera: str | None) -> Calibration:
    names = [k for k, v in data.items() if isinstance(v, dict) and "intrinsics" in v]
    name = camera or sorted(names)[0]
    if name not in names:
        raise DataFormatError(path, f"no camera '{name}' (cameras: {', '.join(sorted(names))})")
    cam = data[name]
    if str(cam.get("camera_model", "pinhole")).lower() != "pinhole":
        raise DataFormatError(path, f"{name}.camera_model '{cam.get('camera_model')}': only pinhole is supported")
    fu, fv, pu, pv = _numbers(cam["intrinsics"], path, f"{name}.intrinsics", 4)
    width, height = (int(v) for v in _numbers(cam.get("resolution"), path, f"{name}.resolution", 2))
    model = str(cam.get("distortion_model", "none")).lower()
    return _camera(fu, fv, pu, pv, width, height, _numbers(cam.get("distortion_coeffs") or [], path,
                                                            f"{name}.distortion_coeffs"), model, path)


def _opencv(data: dict, path) -> Calibration:
    if "camera_matrix" in data:  # OpenCV's calibration sample output
        K = _numbers(data["camera_matrix"], path, "camera_matrix", 9)
        D = _numbers(data.get("distortion_coefficients") or [], path, "distortion_coefficients")
        return _camera(K[0], K[4], K[2], K[5], data.get("image_width"), data.get("image_height"), D[:8],
                       "radtan", path)
    prefix = "Camera1" if "Camera1.fx" in data else "Camera"
    kind = str(data.get("Camera.type", "PinHole")).strip().strip('"').lower()

    def value(key, default=None):
        for name in (f"{prefix}.{key}", f"Camera.{key}"):
            if name in data:
                try:
                    return float(data[name])
                except (TypeError, ValueError):
                    raise DataFormatError(path, f"'{name}' must be a number, got {data[name]!r}") from None
        if default is None:
            raise DataFormatError(path, f"missing key '{prefix}.{key}'")
        return default

    fx, fy, cx, cy = (value(k) for k in ("fx", "fy", "cx", "cy"))
    width = int(value("width", 0)) or None
    height = int(value("height", 0)) or None
    if kind in ("kannalabrandt8", "kannala_brandt", "fisheye"):
        return _camera(fx, fy, cx, cy, width, height, [value(k, 0.0) for k in ("k1", "k2", "k3", "k4")],
                       "equidistant", path)
    if kind != "pinhole":
        raise DataFormatError(path, f"Camera.type '{kind}': expected PinHole or KannalaBrandt8")
    dist = [value(k, 0.0) for k in ("k1", "k2", "p1", "p2")]
    k3 = value("k3", 0.0)
    return _camera(fx, fy, cx, cy, width, height, dist + ([k3] if k3 else []), "radtan", path)


def calibration_from_mapping(data: dict, path: str | os.PathLike, camera: str | None = None) -> Calibration:
    """The `Calibration` of a parsed calibration mapping of a layout `detect` knows (raises for any other)."""
    kind = detect(data)
    try:
        if kind == "ros":
            return _ros(data, path)
        if kind == "ros_message":
            return _ros_message(data, path)
        if kind == "kalibr":
            return _kalibr(data, path, camera)
        if kind == "opencv":
            return _opencv(data, path)
    except KeyError as exc:
        raise DataFormatError(path, f"missing key {exc}") from None
    raise DataFormatError(path, "not a calibration layout cuvo reads (ROS camera_info, Kalibr camchain, OpenCV "
                                "FileStorage / ORB-SLAM, EuRoC sensor.yaml, or fx/fy/cx/cy keys)")


def read_colmap_cameras(path: str | os.PathLike, camera_id: int | None = None) -> Calibration:
    """COLMAP `cameras.txt` -> the `Calibration` of `camera_id` (default: the first listed)."""
    path = Path(path)
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip() and not line.lstrip().startswith("#"):
            rows.append((number, line.split()))
    if not rows:
        raise DataFormatError(path, "no camera lines (CAMERA_ID MODEL WIDTH HEIGHT PARAMS[])")
    for number, parts in rows:
        if len(parts) < 5:
            raise DataFormatError(path, "expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]'", number)
        if camera_id is not None and parts[0] != str(camera_id):
            continue
        model = parts[1].upper()
        if model not in COLMAP_MODELS:
            raise DataFormatError(path, f"camera model '{parts[1]}' is not one of {', '.join(COLMAP_MODELS)}", number)
        names, distortion_model = COLMAP_MODELS[model]
        try:
            width, height = int(parts[2]), int(parts[3])
            params = dict(zip(names, (float(v) for v in parts[4:]), strict=True))
        except ValueError:
            raise DataFormatError(path, f"{model} takes {len(names)} numbers ({' '.join(names)})", number) from None
        fx = params.get("fx", params.get("f"))
        fy = params.get("fy", params.get("f"))
        cx, cy = params["cx"] - COLMAP_PIXEL_CENTRE_SHIFT, params["cy"] - COLMAP_PIXEL_CENTRE_SHIFT
        dist = [params[k] for k in names if k[0] in "kp"]
        if model in ("SIMPLE_RADIAL", "RADIAL"):
            dist = (dist + [0.0])[:2] + [0.0, 0.0]  # k1 [k2] -> OpenCV's k1 k2 p1 p2
        elif model == "FULL_OPENCV":
            dist = [params[k] for k in ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")]
        return _camera(fx, fy, cx, cy, width, height, dist, distortion_model, path)
    raise DataFormatError(path, f"no camera with id {camera_id}")
