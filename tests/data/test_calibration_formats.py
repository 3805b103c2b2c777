"""Calibration files in the layouts other tools write (cuvo.data.calibration_formats via read_intrinsics_file)."""

from __future__ import annotations

import numpy as np
import pytest

from cuvo.data.cameras import read_intrinsics_file
from cuvo.errors import DataFormatError

# ROS camera_calibration's ost.yaml (camera_calibration_parsers writes this layout)
ROS_CAMERA_INFO = """image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [517.306408, 0.000000, 318.643040, 0.000000, 516.469215, 255.313989, 0.000000, 0.000000, 1.000000]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.262383, -0.953104, -0.005358, 0.002628, 1.163314]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.000000, 0.000000, 0.000000, 0.000000, 1.000000, 0.000000, 0.000000, 0.000000, 1.000000]
projection_matrix:
  rows: 3
  cols: 4
  data: [517.3, 0.0, 318.6, 0.0, 0.0, 516.5, 255.3, 0.0, 0.0, 0.0, 1.0, 0.0]
"""

# `ros2 topic echo --once /cam/camera_info` (lower-case fields)
ROS2_ECHO = """header:
  stamp:
    sec: 1
    nanosec: 0
  frame_id: cam
height: 480
width: 752
distortion_model: plumb_bob
d:
- -0.28340811
- 0.07395907
- 0.00019359
- 1.76187114e-05
- 0.0
k:
- 458.654
- 0.0
- 367.215
- 0.0
- 457.296
- 248.375
- 0.0
- 0.0
- 1.0
r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
p: [458.654, 0.0, 367.215, 0.0, 0.0, 457.296, 248.375, 0.0, 0.0, 0.0, 1.0, 0.0]
binning_x: 0
binning_y: 0
"""

# Kalibr's camchain output (kalibr_calibrate_cameras), two cameras
KALIBR = """cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [0.9999972564779, 0.002312067192424, 0.0003760081024156, -0.110073808127187]
  - [-0.002317135723275, 0.999898048506644, 0.01408983112100, 0.000399121547014]
  - [-0.000343393120525, -0.01409065590074, 0.99990066169, -0.000853702503357]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  distortion_coeffs: [-0.0066, 0.0171, -0.0043, 0.0022]
  distortion_model: equidistant
  intrinsics: [190.978, 190.973, 254.932, 256.897]
  resolution: [512, 512]
  rostopic: /cam1/image_raw
"""

# ORB-SLAM2's Examples/Monocular/TUM1.yaml (OpenCV FileStorage)
ORB_SLAM2 = """%YAML:1.0

#--------------------------------------------------------------------------------------------
# Camera Parameters. Adjust them!
#--------------------------------------------------------------------------------------------

# Camera calibration and distortion parameters (OpenCV)
Camera.fx: 517.306408
Camera.fy: 516.469215
Camera.cx: 318.643040
Camera.cy: 255.313989

Camera.k1: 0.262383
Camera.k2: -0.953104
Camera.p1: -0.005358
Camera.p2: 0.002628
Camera.k3: 1.163314

# Camera frames per second
Camera.fps: 30.0

# Color order of the images (0: BGR, 1: RGB. It is ignored if images are grayscale)
Camera.RGB: 1

ORBextractor.nFeatures: 1000
"""

# ORB-SLAM3's Examples/Monocular/EuRoC.yaml (File.version "1.0", Camera1.* keys)
ORB_SLAM3 = """%YAML:1.0

File.version: "1.0"

Camera.type: "PinHole"

# Camera calibration and distortion parameters (OpenCV)
Camera1.fx: 458.654
Camera1.fy: 457.296
Camera1.cx: 367.215
Camera1.cy: 248.375

Camera1.k1: -0.28340811
Camera1.k2: 0.07395907
Camera1.p1: 0.00019359
Camera1.p2: 1.76187114e-05

Camera.width: 752
Camera.height: 480

Camera.fps: 20
Camera.RGB: 1
"""

ORB_SLAM3_FISHEYE = """%YAML:1.0
File.version: "1.0"
Camera.type: "KannalaBrandt8"
Camera1.fx: 190.978477
Camera1.fy: 190.973307
Camera1.cx: 254.931706
Camera1.cy: 256.897442
Camera1.k1: 0.003482389402
Camera1.k2: 0.000715034845
Camera1.k3: -0.002053236141
Camera1.k4: 0.000202936736
Camera.width: 512
Camera.height: 512
"""

# OpenCV's calibration sample output (cv::FileStorage with !!opencv-matrix nodes)
OPENCV_CALIB = """%YAML:1.0
---
calibration_time: "Fri Dec 25 12:00:00 2026"
image_width: 640
image_height: 480
flags: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 5.2e+02, 0., 3.2e+02, 0., 5.1e+02, 2.4e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ 1.0e-01, -2.0e-01, 1.0e-03, 2.0e-03, 0. ]
avg_reprojection_error: 0.3
"""

# COLMAP's cameras.txt (colmap model_converter --output_type TXT)
COLMAP = """# Camera list with one line of data per camera:
#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]
# Number of cameras: 2
1 OPENCV 752 480 458.654 457.296 367.715 248.875 -0.28340811 0.07395907 0.00019359 1.76187114e-05
2 SIMPLE_RADIAL 640 480 500.0 320.5 240.5 0.01
"""


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_ros_camera_info_yaml(tmp_path):
    cam = read_intrinsics_file(_write(tmp_path, "ost.yaml", ROS_CAMERA_INFO))
    np.testing.assert_allclose(cam.intrinsics, [517.306408, 516.469215, 318.643040, 255.313989])
    assert cam.size == (480, 640) and cam.distortion_model == "radtan"
    np.testing.assert_allclose(cam.distortion, [0.262383, -0.953104, -0.005358, 0.002628, 1.163314])


def test_ros2_camera_info_echo(tmp_path):
    cam = read_intrinsics_file(_write(tmp_path, "camera_info.yaml", ROS2_ECHO))
    np.testing.assert_allclose(cam.intrinsics, [458.654, 457.296, 367.215, 248.375])
    assert cam.size == (480, 752)
    np.testing.assert_allclose(cam.distortion[:4], [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05])


def test_kalibr_camchain_pinhole_radtan_and_equidistant(tmp_path):
    path = _write(tmp_path, "camchain-imucam.yaml", KALIBR)
    cam0 = read_intrinsics_file(path)
    np.testing.assert_allclose(cam0.intrinsics, [458.654, 457.296, 367.215, 248.375])
    assert cam0.size == (480, 752) and cam0.distortion_model == "radtan" and len(cam0.distortion) == 4
    from cuvo.data.calibration_formats import calibration_from_mapping, load_yaml

    cam1 = calibration_from_mapping(load_yaml(KALIBR, path), path, camera="cam1")
    assert (cam1.fx, cam1.cy, cam1.width, cam1.height) == (190.978, 256.897, 512, 512)
    assert cam1.distortion_model == "equidistant" and cam1.distortion == (-0.0066, 0.0171, -0.0043, 0.0022)
    with pytest.raises(DataFormatError, match="no camera 'cam7'"):
        calibration_from_mapping(load_yaml(KALIBR, path), path, camera="cam7")


def test_orb_slam2_and_3_file_storage(tmp_path):
    cam = read_intrinsics_file(_write(tmp_path, "TUM1.yaml", ORB_SLAM2))
    np.testing.assert_allclose(cam.intrinsics, [517.306408, 516.469215, 318.643040, 255.313989])
    np.testing.assert_allclose(cam.distortion, [0.262383, -0.953104, -0.005358, 0.002628, 1.163314])
    cam3 = read_intrinsics_file(_write(tmp_path, "EuRoC.yaml", ORB_SLAM3))
    np.testing.assert_allclose(cam3.intrinsics, [458.654, 457.296, 367.215, 248.375])
    assert cam3.size == (480, 752) and cam3.distortion_model == "radtan"
    fish = read_intrinsics_file(_write(tmp_path, "EuRoC_fisheye.yaml", ORB_SLAM3_FISHEYE))
    assert fish.distortion_model == "equidistant" and fish.size == (512, 512)
    np.testing.assert_allclose(fish.distortion, [0.003482389402, 0.000715034845, -0.002053236141, 0.000202936736])


def test_opencv_calibration_output_with_opencv_matrix_nodes(tmp_path):
    cam = read_intrinsics_file(_write(tmp_path, "out_camera_data.yml", OPENCV_CALIB))
    np.testing.assert_allclose(cam.intrinsics, [520.0, 510.0, 320.0, 240.0])
    assert cam.size == (480, 640)
    np.testing.assert_allclose(cam.distortion[:4], [0.1, -0.2, 0.001, 0.002])


def test_colmap_cameras_txt_shifts_the_principal_point(tmp_path):
    cam = read_intrinsics_file(_write(tmp_path, "cameras.txt", COLMAP))
    # COLMAP's pixel centres are at +0.5: its 367.715 is our 367.215
    np.testing.assert_allclose(cam.intrinsics, [458.654, 457.296, 367.215, 248.375])
    assert cam.size == (480, 752) and cam.distortion_model == "radtan"
    from cuvo.data.calibration_formats import read_colmap_cameras

    radial = read_colmap_cameras(tmp_path / "cameras.txt", camera_id=2)
    assert (radial.fx, radial.fy, radial.cx, radial.cy) == (500.0, 500.0, 320.0, 240.0)
    assert radial.distortion == (0.01, 0.0, 0.0, 0.0)


def test_colmap_round_trip_with_our_export(tmp_path):
    from cuvo.vo.export_formats import write_colmap

    K = (300.25, 301.5, 279.5, 149.5)
    write_colmap(tmp_path / "out", np.stack([np.eye(4)] * 2), K, (300, 560))
    cameras = next((tmp_path / "out").rglob("cameras.txt"))
    cam = read_intrinsics_file(cameras)
    assert tuple(cam.intrinsics) == K and cam.size == (300, 560)  # the +0.5 of the export undone exactly


def test_nine_numbers_are_a_matrix_only_when_they_end_in_0_0_1(tmp_path):
    dpvo = read_intrinsics_file(_write(tmp_path, "calib.txt", "517.3 516.5 318.6 255.3 0.2624 -0.9531 -0.0054 0.0026 1.1633\n"))
    np.testing.assert_allclose(dpvo.intrinsics, [517.3, 516.5, 318.6, 255.3])
    np.testing.assert_allclose(dpvo.distortion, [0.2624, -0.9531, -0.0054, 0.0026, 1.1633])
    flat = read_intrinsics_file(_write(tmp_path, "K.txt", "500 0 320 0 501 240 0 0 1\n"))
    np.testing.assert_allclose(flat.intrinsics, [500, 501, 320, 240]) and not flat.is_distorted


def test_bad_tool_files_name_the_key(tmp_path):
    bad = ORB_SLAM2.replace("Camera.fy: 516.469215\n", "")
    with pytest.raises(DataFormatError, match="Camera.fy"):
        read_intrinsics_file(_write(tmp_path, "bad.yaml", bad))
    with pytest.raises(DataFormatError, match="OPENCV takes 8 numbers"):
        read_intrinsics_file(_write(tmp_path, "cameras.txt", "1 OPENCV 752 480 1 2 3\n"))
    with pytest.raises(DataFormatError, match="camera model 'THIN_PRISM'"):
        read_intrinsics_file(_write(tmp_path, "cameras.txt", "1 THIN_PRISM_FISHEYE 752 480 1 2 3\n".replace("_FISHEYE", "")))
