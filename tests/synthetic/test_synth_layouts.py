"""KITTI and TUM layouts, determinism, the in-memory API, and every scene preset with every style."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cuvo.data.sample import collate_pairs
from cuvo.synthetic import (
    MOTION_STYLES,
    SCENE_PRESETS,
    SynthConfig,
    build_world,
    generate_sequence,
    render_sequence,
)
from cuvo.errors import UserError
from cuvo.trajectory.io import read_kitti, read_tartanair, read_tum


def test_kitti_layout_reads_back(tmp_path):
    world = build_world(SynthConfig(frames=6, seed=3, style="driving", width=96, height=32))
    seq = generate_sequence(tmp_path / "kitti", world, layout="kitti", sequence="07")
    assert seq == tmp_path / "kitti" / "sequences" / "07"
    for cam in ("image_2", "image_0"):
        assert sorted(p.name for p in (seq / cam).iterdir()) == [f"{i:06d}.png" for i in range(6)]
    traj = read_kitti(tmp_path / "kitti" / "poses" / "07.txt", times_path=seq / "times.txt")
    expected = np.linalg.inv(world.T_w_c[0]) @ world.T_w_c
    assert np.abs(traj.T_w_c - expected).max() < 1e-9
    assert np.allclose(traj.T_w_c[0], np.eye(4))
    assert np.allclose(traj.timestamps, np.arange(6) / 10.0)
    motions = np.linalg.inv(traj.T_w_c[:-1]) @ traj.T_w_c[1:]
    assert (motions[:, 2, 3] > 0.3).all(), "driving forward gives t_z > 0"
    calib = (seq / "calib.txt").read_text().splitlines()
    assert [line.split(":")[0] for line in calib] == ["P0", "P1", "P2", "P3"]
    P2 = np.array(calib[2].split()[1:], float).reshape(3, 4)
    assert np.allclose(P2[:, :3], [[48, 0, 48], [0, 48, 16], [0, 0, 1]]) and np.allclose(P2[:, 3], 0)
    from cuvo.data import kitti

    frames = kitti.open_sequence(tmp_path / "kitti", "07", camera="image_2")
    assert len(frames) == 6


def test_tum_layout_reads_back(tmp_path):
    world = build_world(SynthConfig(frames=5, seed=4, style="handheld", width=64, height=48, fps=30.0))
    seq = generate_sequence(tmp_path / "rgbd_dataset_freiburg3_synthetic", world, layout="tum")
    traj = read_tum(seq / "groundtruth.txt")
    assert np.abs(traj.T_w_c - world.T_w_c).max() < 1e-9
    lines = [ln for ln in (seq / "rgb.txt").read_text().splitlines() if not ln.startswith("#")]
    assert len(lines) == 5
    stamps = [float(ln.split()[0]) for ln in lines]
    assert np.allclose(stamps, traj.timestamps) and np.allclose(np.diff(stamps), 1 / 30, atol=2e-6)
    for ln in lines:
        assert (seq / ln.split()[1]).is_file()
    import cv2

    depth = cv2.imread(str(seq / "depth" / f"{stamps[0]:.6f}.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth.shape == (48, 64)
    from cuvo.data.cameras import read_intrinsics_file

    cam = read_intrinsics_file(seq / "camera.yaml")
    assert np.allclose([cam.fx, cam.fy, cam.cx, cam.cy], world.intrinsics)


def test_generate_refuses_non_empty_folder_and_bad_layout(tmp_path):
    out = tmp_path / "x"
    out.mkdir()
    (out / "a").write_text("a")
    config = SynthConfig(frames=2, width=16, height=16)
    with pytest.raises(UserError, match="not empty"):
        generate_sequence(out, config)
    with pytest.raises(UserError, match="layout"):
        generate_sequence(tmp_path / "y", config, layout="euroc")
    with pytest.raises(UserError, match="size must be positive"):
        SynthConfig(width=0).validate()
    with pytest.raises(UserError, match="frames"):
        SynthConfig(frames=0).validate()
    with pytest.raises(UserError, match="style"):
        SynthConfig(style="jetpack").validate()


def test_deterministic_from_the_seed():
    a = render_sequence(SynthConfig(frames=3, seed=9, style="handheld", moving_objects=2, width=80, height=60))
    b = render_sequence(SynthConfig(frames=3, seed=9, style="handheld", moving_objects=2, width=80, height=60))
    c = render_sequence(SynthConfig(frames=3, seed=10, style="handheld", moving_objects=2, width=80, height=60))
    assert np.array_equal(a.images, b.images) and np.array_equal(a.flows, b.flows)
    assert np.array_equal(a.masks, b.masks) and np.array_equal(a.T_w_c, b.T_w_c)
    assert not np.array_equal(a.images, c.images)
    # moving objects do not change the scene or the camera path
    d = render_sequence(SynthConfig(frames=3, seed=9, style="handheld", moving_objects=0, width=80, height=60))
    assert np.array_equal(a.T_w_c, d.T_w_c)


def test_in_memory_sequence_and_pair_samples():
    seq = render_sequence(SynthConfig(frames=3, seed=1, style="driving", moving_objects=3, width=128, height=96))
    assert seq.images.shape == (3, 96, 128, 3) and seq.images.dtype == np.uint8
    assert seq.depths.shape == (3, 96, 128) and seq.depths.dtype == np.float32
    assert seq.flows.shape == (2, 96, 128, 2) and seq.masks.shape == (2, 96, 128)
    assert seq.T_w_c.shape == (3, 4, 4) and seq.object_poses.shape[1:] == (3, 4, 4)
    pairs = [seq.pair(0), seq.pair(1)]
    batch = collate_pairs(pairs)
    assert batch.image0.shape == (2, 3, 96, 128) and batch.flow.shape == (2, 2, 96, 128)
    assert batch.T_c0_c1.dtype == torch.float64 and batch.intrinsics.shape == (2, 4)
    assert torch.allclose(batch.T_c0_c1[0], torch.from_numpy(np.linalg.inv(seq.T_w_c[0]) @ seq.T_w_c[1]))
    assert batch.T_c0_c1[0, 2, 3] > 0.3


@pytest.mark.parametrize("scene", SCENE_PRESETS)
def test_every_preset_and_style_renders_textured_views_without_collisions(scene):
    for style in MOTION_STYLES:
        world = build_world(SynthConfig(frames=12, seed=5, style=style, scene=scene, width=64, height=48,
                                        moving_objects=1))
        depths, stds = [], []
        for i in range(0, 12, 3):
            view = world.render(i)
            depths.append(view.depth.min())
            stds.append(view.image.astype(float).std())
            if scene in ("room", "corridor"):
                assert (view.prim >= 0).mean() > 0.99, f"{scene}/{style}: indoor views must not see the void"
        assert min(depths) > 0.15, f"{scene}/{style}: camera too close to geometry ({min(depths):.2f} m)"
        assert np.mean(stds) > 15, f"{scene}/{style}: images look flat"
        assert world.scene.preset == scene


def test_motion_styles_have_their_statistics():
    from cuvo.synthetic import make_trajectory

    rng = np.random.default_rng(0)
    stats = {}
    for style in MOTION_STYLES:
        T = make_trajectory(style, 200, rng).T_w_c
        M = np.linalg.inv(T[:-1]) @ T[1:]
        trans = np.linalg.norm(M[:, :3, 3], axis=1)
        angle = np.degrees(np.arccos(np.clip((np.trace(M[:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1)))
        stats[style] = (np.median(trans), np.median(angle), M[:, 2, 3].mean())
    assert 0.5 < stats["driving"][0] < 1.6 and stats["driving"][2] > 0.5
    assert 0.03 < stats["handheld"][0] < 0.35 and stats["handheld"][1] > 0.8
    assert stats["rotation"][0] < 0.02 and stats["rotation"][1] > 1.0
    assert stats["hover"][0] < 0.06 and stats["hover"][1] < 0.6
    assert np.allclose(make_trajectory("hover", 3, np.random.default_rng(1)).T_w_c,
                       make_trajectory("hover", 3, np.random.default_rng(1)).T_w_c)
    # poses are proper rotations
    R = make_trajectory("handheld", 50, rng).T_w_c[:, :3, :3]
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-12) and np.allclose(np.linalg.det(R), 1)


def test_tartanair_adapter_reads_the_output(tmp_path):
    from cuvo.data import tartanair

    world = build_world(SynthConfig(frames=4, seed=6, style="handheld", scene="open", width=64, height=48,
                                    moving_objects=2))
    seq = generate_sequence(tmp_path / "P000", world)
    assert np.abs(read_tartanair(seq / "pose_left.txt").T_w_c - world.T_w_c).max() < 1e-9
    pairs = tartanair.TartanAirPairs(seq, load=("image", "flow", "depth"))
    assert len(pairs) == 3
    s = pairs[1]
    assert np.allclose(s.intrinsics.numpy(), world.intrinsics)
    assert torch.allclose(s.T_c0_c1, torch.from_numpy(np.linalg.inv(world.T_w_c[1]) @ world.T_w_c[2]), atol=1e-9)
    assert s.image0.shape == (3, 48, 64) and s.flow.shape == (2, 48, 64)
    mask = np.load(seq / "flow" / "000001_000002_mask.npy")
    assert np.array_equal(s.valid.numpy(), (mask & 127) == 0)
    assert np.array_equal(s.dynamic.numpy(), (mask & 128) != 0)
