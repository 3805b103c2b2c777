"""Cameras of the datasets: pinhole intrinsics, lens distortion, undistortion maps and calibration files.

A `Camera` holds `fx, fy, cx, cy` (pixel centres at integer coordinates, OpenCV), the image size and the
lens distortion in OpenCV's order: `radtan` = `k1 k2 p1 p2 [k3 [k4 k5 k6]]` (EuRoC "radial-tangential",
ROS "plumb_bob", TUM's d0..d4), `equidistant` = `k1 k2 k3 k4` (cv2.fisheye, Kannala-Brandt).
`Undistorter` remaps a distorted image to the pinhole camera with the *same* `fx, fy, cx, cy` (new camera
matrix = K, the image size unchanged), so after undistortion the dataset's published intrinsics hold exactly.

Calibration file readers: KITTI `calib.txt` (P0..P3 rows), EuRoC `sensor.yaml`, ETH3D `calibration.txt`,
and a generic intrinsics file for image folders and videos (YAML/JSON keys, or `fx fy cx cy [dist...]` text).
Every reader raises `DataFormatError` naming the file for a malformed or unknown calibration.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import yaml

from cuvo.data import calibration_formats as formats
from cuvo.errors import DataFormatError, UserError

DISTORTION_MODELS = {
    "none": "none",
    "radtan": "radtan",
    "radial-tangential": "radtan",
    "radial_tangential": "radtan",
    "plumb_bob": "radtan",
    "brown": "radtan",
    "equidistant": "equidistant",
    "fisheye": "equidistant",
    "kannala-brandt": "equidistant",
    "kannala_brandt": "equidistant",
}
"""Accepted distortion-model names -> our canonical name."""

CAMERA_MODELS = ("pinhole",)
"""Projection models we read; anything else (omni, double sphere, ...) is refused with an error."""


FIELD_OF_VIEW_DEG = (1.0, 170.0)
"""The fields of view (degrees, across the image width and height) a pinhole calibration may give: a longer
telephoto or a wider lens than this is a mistake in the intrinsics, not a camera cuvo can use."""


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with optional lens distortion.

    `width`/`height` may be None until the first image is seen (`with_size`); undistortion needs them.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None = None
    height: int | None = None
    distortion_model: str = "none"
    distortion: tuple[float, ...] = ()

    def __post_init__(self):
        if not (self.fx > 0 and self.fy > 0):
            raise UserError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if self.distortion_model not in ("none", "radtan", "equidistant"):
            raise UserError(f"unknown distortion model '{self.distortion_model}'")
        if self.size is not None:
            self._check_fits_size()

    def _check_fits_size(self) -> None:
        """Intrinsics that cannot belong to an image of this size (a typo, pixels vs normalised units, the
        calibration of another camera) are refused: the principal point must lie in the image and the field of
        view in `FIELD_OF_VIEW_DEG`."""
        h, w = self.size
        if not (0 <= self.cx <= w and 0 <= self.cy <= h):
            raise UserError(f"principal point (cx={self.cx:g}, cy={self.cy:g}) lies outside the {w}x{h} image; "
                            f"intrinsics are in pixels of the frames (cx in 0..{w}, cy in 0..{h})")
        lo, hi = FIELD_OF_VIEW_DEG
        for name, f, extent in (("fx", self.fx, w), ("fy", self.fy, h)):
            fov = float(np.degrees(2 * np.arctan2(extent / 2, f)))
            if not lo <= fov <= hi:
                raise UserError(f"focal length {name}={f:g} px gives a {fov:.3g}-degree field of view across "
                                f"{extent} px; expected {lo:g}..{hi:g} degrees (intrinsics are in pixels of the "
                                f"frames)")

    @property
    def intrinsics(self) -> np.ndarray:
        """(4,) float64 `fx, fy, cx, cy`."""
        return np.array([self.fx, self.fy, self.cx, self.cy], dtype=np.float64)

    @property
    def K(self) -> np.ndarray:
        """(3,3) float64 camera matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    @property
    def size(self) -> tuple[int, int] | None:
        """(H, W), or None when unknown."""
        return None if self.width is None or self.height is None else (int(self.height), int(self.width))

    @property
    def is_distorted(self) -> bool:
        return self.distortion_model != "none" and any(abs(d) > 0 for d in self.distortion)

    def with_size(self, height: int, width: int) -> "Camera":
        return replace(self, height=int(height), width=int(width))

    def undistorted(self) -> "Camera":
        """The camera of the undistorted images: same intrinsics, no distortion."""
        return replace(self, distortion_model="none", distortion=())

    def undistorter(self) -> "Undistorter | None":
        """Remap tables to the undistorted pinhole camera, or None when there is no distortion."""
        if not self.is_distorted:
            return None
        if self.size is None:
            raise UserError("undistortion needs the image size; call Camera.with_size first")
        return Undistorter(self)


def make_camera(fx, fy, cx, cy, width=None, height=None, distortion=(), distortion_model=None,
                path: str | os.PathLike = "<camera>") -> Camera:
    """Build a `Camera`, normalising the distortion-model name and coefficient count (errors name `path`)."""
    coeffs = tuple(float(d) for d in distortion or ())
    name = (distortion_model or ("radtan" if coeffs else "none")).strip().lower()
    if name not in DISTORTION_MODELS:
        raise DataFormatError(path, f"unknown distortion model '{distortion_model}' "
                                    f"(known: {', '.join(sorted(DISTORTION_MODELS))})")
    model = DISTORTION_MODELS[name]
    if model == "radtan" and len(coeffs) not in (0, 4, 5, 8):
        raise DataFormatError(path, f"radial-tangential distortion needs 4, 5 or 8 coefficients "
                                    f"(k1 k2 p1 p2 [k3 [k4 k5 k6]]), got {len(coeffs)}")
    if model == "equidistant" and len(coeffs) != 4:
        raise DataFormatError(path, f"equidistant distortion needs 4 coefficients (k1..k4), got {len(coeffs)}")
    if model == "none" and any(coeffs):
        raise DataFormatError(path, "distortion coefficients given with distortion model 'none'")
    try:
        return Camera(float(fx), float(fy), float(cx), float(cy),
                      None if width is None else int(width), None if height is None else int(height),
                      model if coeffs else "none", coeffs if model != "none" else ())
    except UserError as exc:
        raise DataFormatError(path, str(exc)) from None


class Undistorter:
    """Remaps images of a distorted camera to the pinhole camera with the same K (bilinear)."""

    def __init__(self, camera: Camera):
        h, w = camera.size
        K = camera.K
        D = np.array(camera.distortion, dtype=np.float64)
        if camera.distortion_model == "equidistant":
            self.map1, self.map2 = cv2.fisheye.initUndistortRectifyMap(K, D, np.eye(3), K, (w, h), cv2.CV_16SC2)
        else:
            self.map1, self.map2 = cv2.initUndistortRectifyMap(K, D, None, K, (w, h), cv2.CV_16SC2)
        self.camera = camera
        self.output_camera = camera.undistorted()

    def __call__(self, image: np.ndarray) -> np.ndarray:
        h, w = self.camera.size
        if image.shape[:2] != (h, w):
            raise UserError(f"image is {image.shape[1]}x{image.shape[0]}, the calibration is for {w}x{h}")
        return cv2.remap(image, self.map1, self.map2, interpolation=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def distort_points(self, points: np.ndarray) -> np.ndarray:
        """(N,2) pixels of the undistorted image -> where they lie in the distorted source image."""
        K = self.camera.K
        D = np.array(self.camera.distortion, dtype=np.float64)
        x = (points[:, 0] - K[0, 2]) / K[0, 0]
        y = (points[:, 1] - K[1, 2]) / K[1, 1]
        rays = np.stack([x, y, np.ones_like(x)], axis=1).reshape(-1, 1, 3)
        if self.camera.distortion_model == "equidistant":
            return cv2.fisheye.distortPoints(rays[:, :, :2].copy(), K, D).reshape(-1, 2)
        out, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, D)
        return out.reshape(-1, 2)


# --- TUM RGB-D ----------------------------------------------------------------------------------------

TUM_CAMERAS = {
    # https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats  ("Intrinsic Camera Calibration")
    "fr1": make_camera(517.306408, 516.469215, 318.643040, 255.313989, 640, 480,
                       (0.262383, -0.953104, -0.005358, 0.002628, 1.163314), "radtan"),
    "fr2": make_camera(520.908620, 521.007327, 325.141442, 249.701764, 640, 480,
                       (0.231222, -0.784899, -0.003257, -0.000105, 0.917205), "radtan"),
    # fr3 images are already undistorted (the "ROS default" RGB calibration of the Xtion).
    "fr3": make_camera(535.4, 539.2, 320.1, 247.6, 640, 480),
}
"""TUM RGB-D colour cameras (640x480): fr1/fr2 with their d0..d4 (= k1 k2 p1 p2 k3), fr3 undistorted."""


def tum_camera_for(name: str) -> Camera | None:
    """The TUM camera for a sequence name such as `rgbd_dataset_freiburg1_xyz` or `fr2_desk`, else None."""
    low = name.lower()
    for key, number in (("fr1", "1"), ("fr2", "2"), ("fr3", "3")):
        if f"freiburg{number}" in low or low.startswith(key) or f"_{key}" in low or f"{key}_" in low:
            return TUM_CAMERAS[key]
    return None


# --- KITTI odometry -----------------------------------------------------------------------------------

def read_kitti_calib(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """KITTI odometry `calib.txt` -> {"P0": (3,4), "P1": ..., "P2": ..., "P3": ..., "Tr": (3,4)}.

    Lines are `NAME: 12 numbers`; unlabelled 12-number lines are taken as P0, P1, P2, P3 in order.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: calibration file not found")
    result: dict[str, np.ndarray] = {}
    unlabelled = 0
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        name, _, rest = line.partition(":")
        if not _:
            name, rest = f"P{unlabelled}", line
            unlabelled += 1
        try:
            values = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            raise DataFormatError(path, f"non-numeric value in calibration row '{name.strip()}'", number) from None
        if values.size != 12:
            raise DataFormatError(path, f"calibration row '{name.strip()}' has {values.size} numbers, expected 12", number)
        result[name.strip()] = values.reshape(3, 4)
    if not result:
        raise DataFormatError(path, "no projection matrices found (expected lines 'P0: 12 numbers')")
    return result


def kitti_projection_camera(P: np.ndarray, path: str | os.PathLike = "calib.txt") -> tuple[Camera, np.ndarray]:
    """A rectified KITTI projection matrix P_i = K [I | t_i] -> (Camera, t_i).

    `t_i` (3,) maps rectified cam0 coordinates to camera i: X_i = X_0 + t_i (t_x = -baseline for cam1).
    """
    fx, fy, cx, cy = P[0, 0], P[1, 1], P[0, 2], P[1, 2]
    if fx <= 0 or fy <= 0 or abs(P[2, 2] - 1) > 1e-6 or abs(P[0, 1]) > 1e-6 or any(abs(P[2, :2]) > 1e-9):
        raise DataFormatError(path, f"not a rectified projection matrix K [I|t]: {P.tolist()}")
    tz = P[2, 3]
    t = np.array([(P[0, 3] - cx * tz) / fx, (P[1, 3] - cy * tz) / fy, tz], dtype=np.float64)
    return make_camera(fx, fy, cx, cy, path=path), t


# --- EuRoC ASL ----------------------------------------------------------------------------------------

def read_euroc_sensor(path: str | os.PathLike) -> tuple[Camera, np.ndarray]:
    """EuRoC/ASL `sensor.yaml` of a camera -> (Camera with distortion, T_B_S (4,4) sensor-to-body).

    Reads `intrinsics: [fu, fv, cu, cv]`, `resolution: [w, h]`, `camera_model` (pinhole only),
    `distortion_model` (radial-tangential or equidistant) with `distortion_coefficients`, and `T_BS`
    (`rows`, `cols`, row-major `data`).
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: sensor.yaml not found")
    text = path.read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("%YAML")]
    try:
        data = yaml.safe_load("\n".join(lines))
    except yaml.YAMLError as exc:
        raise DataFormatError(path, f"not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise DataFormatError(path, "expected a YAML mapping")
    for key in ("intrinsics", "resolution", "T_BS"):
        if key not in data:
            raise DataFormatError(path, f"missing key '{key}'")
    model = str(data.get("camera_model", "pinhole")).strip().lower()
    if model not in CAMERA_MODELS:
        raise DataFormatError(path, f"unknown camera model '{model}' (supported: {', '.join(CAMERA_MODELS)})")
    try:
        fu, fv, cu, cv = (float(v) for v in data["intrinsics"])
        width, height = (int(v) for v in data["resolution"])
    except (TypeError, ValueError):
        raise DataFormatError(path, "'intrinsics' must be [fu, fv, cu, cv] and 'resolution' [width, height]") from None
    camera = make_camera(fu, fv, cu, cv, width, height, data.get("distortion_coefficients") or (),
                         str(data.get("distortion_model", "none")), path=path)
    T = data["T_BS"]
    try:
        values = np.array(T["data"] if isinstance(T, dict) else T, dtype=np.float64).reshape(4, 4)
    except (TypeError, ValueError, KeyError):
        raise DataFormatError(path, "'T_BS' must hold 16 numbers in 'data' (row-major 4x4)") from None
    if not np.allclose(values[3], [0, 0, 0, 1]) or not np.allclose(values[:3, :3] @ values[:3, :3].T, np.eye(3), atol=1e-4):
        raise DataFormatError(path, "'T_BS' is not a rigid transform")
    return camera, values


# --- ETH3D SLAM ---------------------------------------------------------------------------------------

def read_eth3d_calibration(path: str | os.PathLike) -> Camera:
    """ETH3D-SLAM `calibration.txt`: one line `fx fy cx cy` (images already undistorted)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: calibration file not found")
    rows = [(n, ln.split()) for n, ln in enumerate(path.read_text().splitlines(), 1) if ln.strip() and not ln.startswith("#")]
    if len(rows) != 1 or len(rows[0][1]) != 4:
        raise DataFormatError(path, "expected one line 'fx fy cx cy'", rows[0][0] if rows else None)
    try:
        fx, fy, cx, cy = (float(v) for v in rows[0][1])
    except ValueError:
        raise DataFormatError(path, "non-numeric value, expected 'fx fy cx cy'", rows[0][0]) from None
    return make_camera(fx, fy, cx, cy, path=path)


# --- generic intrinsics (image folders, videos) -------------------------------------------------------

def parse_intrinsics(text: str) -> Camera:
    """`"fx,fy,cx,cy"` (commas or spaces), optionally followed by radtan coefficients -> Camera."""
    try:
        values = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise UserError(f"intrinsics '{text}': expected numbers 'fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]'") from None
    if len(values) < 4:
        raise UserError(f"intrinsics '{text}': expected at least 'fx,fy,cx,cy'")
    return make_camera(*values[:4], distortion=values[4:], path=f"intrinsics '{text}'")


def _from_calibration(c, path) -> Camera:
    return make_camera(c.fx, c.fy, c.cx, c.cy, c.width, c.height, c.distortion, c.distortion_model, path=path)


def read_intrinsics_file(path: str | os.PathLike) -> Camera:
    """A camera from a file: YAML/JSON (`fx fy cx cy` keys or `intrinsics: [fx, fy, cx, cy]`, optional `width`,
    `height` / `resolution`, `distortion_model`, `distortion`/`distortion_coefficients`, `camera_model`),
    an EuRoC `sensor.yaml`, the tools' layouts of `cuvo.data.calibration_formats` (ROS camera_info, Kalibr
    camchain, OpenCV FileStorage / ORB-SLAM, COLMAP `cameras.txt`), or text: `fx fy cx cy [dist...]` on one line
    (nine numbers are `fx fy cx cy k1 k2 p1 p2 k3` unless they end in `0 0 1`), a 3x3 camera matrix, or a
    KITTI `calib.txt` (labelled `P0: ...` rows or unlabelled 12-number rows; the camera of P0)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: intrinsics file not found")
    text = path.read_text()
    if path.name == "cameras.txt" or text.lstrip().startswith("# Camera list"):
        return _from_calibration(formats.read_colmap_cameras(path), path)
    if path.suffix.lower() in (".yaml", ".yml", ".json"):
        try:
            data = json.loads(text) if path.suffix.lower() == ".json" else formats.load_yaml(text, path)
        except json.JSONDecodeError as exc:
            raise DataFormatError(path, f"cannot parse ({exc})") from None
        if not isinstance(data, dict):
            raise DataFormatError(path, "expected a mapping of camera parameters")
        if "T_BS" in data:
            return read_euroc_sensor(path)[0]
        if formats.detect(data) is not None:
            return _from_calibration(formats.calibration_from_mapping(data, path), path)
        model = str(data.get("camera_model", data.get("model", "pinhole"))).lower()
        if model not in CAMERA_MODELS:
            raise DataFormatError(path, f"unknown camera model '{model}' (supported: {', '.join(CAMERA_MODELS)})")
        if not (all(k in data for k in ("fx", "fy", "cx", "cy")) or "intrinsics" in data):
            raise DataFormatError(path, "need keys fx, fy, cx, cy (or 'intrinsics: [fx, fy, cx, cy]')")
        try:
            if all(k in data for k in ("fx", "fy", "cx", "cy")):
                fx, fy, cx, cy = (float(data[k]) for k in ("fx", "fy", "cx", "cy"))
            else:
                fx, fy, cx, cy = (float(v) for v in data["intrinsics"])
            width, height = data.get("width"), data.get("height")
            if "resolution" in data:
                width, height = data["resolution"]
        except (TypeError, ValueError):
            raise DataFormatError(path, "intrinsics must be numbers") from None
        dist = data.get("distortion", data.get("distortion_coefficients")) or ()
        return make_camera(fx, fy, cx, cy, width, height, dist, data.get("distortion_model"), path=path)
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if lines and (any(re.match(r"\s*P\d\s*:", ln) for ln in lines)
                  or all(len(ln.replace(",", " ").split()) == 12 for ln in lines)):
        P0 = read_kitti_calib(path)["P0"]
        return make_camera(P0[0, 0], P0[1, 1], P0[0, 2], P0[1, 2], path=path)
    rows = []
    for number, line in enumerate(text.splitlines(), 1):
        if line.strip() and not line.lstrip().startswith("#"):
            try:
                rows.append([float(v) for v in line.replace(",", " ").split()])
            except ValueError:
                raise DataFormatError(path, "non-numeric value", number) from None
    flat = [v for r in rows for v in r]
    # nine numbers on one line are a flattened 3x3 matrix only when they end in 0 0 1; else DPVO's calib layout
    # `fx fy cx cy k1 k2 p1 p2 k3`
    one_line_matrix = len(rows) == 1 and len(flat) == 9 and np.allclose(flat[6:], [0, 0, 1])
    if len(rows) == 3 and all(len(r) == 3 for r in rows) or one_line_matrix:
        K = np.array(flat).reshape(3, 3)
        if not np.allclose(K[2], [0, 0, 1]):
            raise DataFormatError(path, "3x3 camera matrix must end with row 0 0 1")
        return make_camera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], path=path)
    if len(rows) == 1 and len(flat) >= 4:
        return make_camera(*flat[:4], distortion=flat[4:], path=path)
    raise DataFormatError(path, "expected 'fx fy cx cy [k1 k2 p1 p2 [k3]]' on one line or a 3x3 camera matrix")
