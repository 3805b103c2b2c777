"""Tiny dataset trees from the synthetic generator, in each dataset's own layout (KITTI, TartanAir test, TUM,
ETH3D), with exact ground truth: what the evaluation presets run on in the tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import yaml

from cuvo.data.synthetic import SynthConfig, generate_sequence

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
