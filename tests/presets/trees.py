"""Tiny dataset trees from the synthetic generator, in each dataset's own layout (KITTI, TartanAir test, TUM,
ETH3D), with exact ground truth: what the evaluation presets run on in the tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import yaml

from cuvo.synthetic import SynthConfig, generate_sequence

FRAMES = 3
SIZE = (120, 160)  # (H, W): tiny frames, cropped and resized to the bundled model's 112x160


def _config(seed: int, style: str, frames: int = FRAMES, size=SIZE) -> SynthConfig:
    return SynthConfig(frames=frames, seed=seed, style=style, width=size[1], height=size[0])


def kitti_tree(root: Path, sequences=("06", "07"), frames: int = FRAMES) -> Path:
    """ROOT/sequences/SS/{image_0,image_2,calib.txt,times.txt}, ROOT/poses/SS.txt."""
    for i, seq in enumerate(sequences):
        tmp = root.parent / f"_kitti_{seq}"
        generate_sequence(tmp, _config(10 + i, "driving", frames), layout="kitti", sequence=seq)
        (root / "sequences").mkdir(parents=True, exist_ok=True)
        (root / "poses").mkdir(exist_ok=True)
        shutil.move(str(tmp / "sequences" / seq), str(root / "sequences" / seq))
        shutil.move(str(tmp / "poses" / f"{seq}.txt"), str(root / "poses" / f"{seq}.txt"))
        shutil.rmtree(tmp)
    return root


def tartanair_test_tree(root: Path, sequences=("ME000",)) -> Path:
    """ROOT/mono/NAME/000000.png ..., ROOT/mono_gt/NAME.txt (TartanAir's NED pose lines). 640x480 with the
    generator's default camera, which is TartanAir's (320, 320, 320, 240): the adapter assumes it."""
    for i, name in enumerate(sequences):
        tmp = root.parent / f"_tartan_{name}"
        generate_sequence(tmp, _config(20 + i, "handheld", size=(480, 640)))
        (root / "mono" / name).mkdir(parents=True)
        for k, png in enumerate(sorted((tmp / "image_left").glob("*_left.png"))):
            shutil.move(str(png), str(root / "mono" / name / f"{k:06d}.png"))
        (root / "mono_gt").mkdir(exist_ok=True)
        shutil.move(str(tmp / "pose_left.txt"), str(root / "mono_gt" / f"{name}.txt"))
        shutil.rmtree(tmp)
    return root


def tum_tree(root: Path, names=("desk",)) -> Path:
    """ROOT/rgbd_dataset_freiburg1_NAME/{rgb/, rgb.txt, groundtruth.txt, camera.yaml, ...}."""
    for i, name in enumerate(names):
        generate_sequence(root / f"rgbd_dataset_freiburg1_{name}", _config(30 + i, "handheld"), layout="tum")
    return root


def eth3d_tree(root: Path, names=("sofa_1",)) -> Path:
    """ROOT/NAME/{rgb/, rgb.txt, calibration.txt, groundtruth.txt}: the TUM layout's files (the same formats)
    with ETH3D's one-line calibration."""
    for i, name in enumerate(names):
        folder = root / name
        generate_sequence(folder, _config(40 + i, "handheld"), layout="tum")
        camera = yaml.safe_load((folder / "camera.yaml").read_text())
        (folder / "calibration.txt").write_text(f"{camera['fx']} {camera['fy']} {camera['cx']} {camera['cy']}\n")
        for extra in ("camera.yaml", "depth", "depth.txt"):
            path = folder / extra
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    return root


EUROC_SENSOR = """sensor_type: camera
comment: synthetic (cuvo.synthetic), camera = body
T_BS:
  cols: 4
  rows: 4
  data: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
rate_hz: {fps}
resolution: [{width}, {height}]
camera_model: pinhole
intrinsics: [{fx}, {fy}, {cx}, {cy}]
distortion_model: radial-tangential
distortion_coefficients: [0.0, 0.0, 0.0, 0.0]
"""


def euroc_tree(root: Path, names=("MH_01_easy",), frames: int = 4) -> Path:
    """ROOT/NAME/mav0/{cam0/data.csv, cam0/data/<ns>.png, cam0/sensor.yaml, state_groundtruth_estimate0/data.csv}
    from the TUM layout's files (30 Hz; T_BS = identity, so the body ground truth is the camera's)."""
    import cv2
    import numpy as np

    from cuvo.trajectory.io import read_tum

    for i, name in enumerate(names):
        tmp = root.parent / f"_euroc_{name}"
        config = _config(50 + i, "hover", frames)
        config.fps = 30.0
        generate_sequence(tmp, config, layout="tum")
        camera = yaml.safe_load((tmp / "camera.yaml").read_text())
        cam = root / name / "mav0" / "cam0"
        (cam / "data").mkdir(parents=True)
        rows = ["#timestamp [ns],filename"]
        for line in (tmp / "rgb.txt").read_text().splitlines():
            if not line.strip() or line.startswith("#"):
                continue
            t, rel = line.split()
            ns = int(round(float(t) * 1e9))
            grey = cv2.cvtColor(cv2.imread(str(tmp / rel)), cv2.COLOR_BGR2GRAY)
            cv2.imwrite(str(cam / "data" / f"{ns}.png"), grey)
            rows.append(f"{ns},{ns}.png")
        (cam / "data.csv").write_text("\n".join(rows) + "\n")
        (cam / "sensor.yaml").write_text(EUROC_SENSOR.format(fps=30, width=camera["width"], height=camera["height"],
                                                             fx=camera["fx"], fy=camera["fy"], cx=camera["cx"],
                                                             cy=camera["cy"]))
        gt = read_tum(tmp / "groundtruth.txt")
        from scipy.spatial.transform import Rotation

        lines = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []"]
        for t, T in zip(np.asarray(gt.timestamps), np.asarray(gt.T_w_c)):
            qx, qy, qz, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
            p = T[:3, 3]
            lines.append(f"{int(round(t * 1e9))},{p[0]:.9f},{p[1]:.9f},{p[2]:.9f},{qw:.12f},{qx:.12f},{qy:.12f},"
                         f"{qz:.12f}")
        (root / name / "mav0" / "state_groundtruth_estimate0").mkdir(parents=True)
        (root / name / "mav0" / "state_groundtruth_estimate0" / "data.csv").write_text("\n".join(lines) + "\n")
        shutil.rmtree(tmp)
    return root
