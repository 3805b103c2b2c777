"""Ground-truth consistency of the synthetic generator: warping, rigid flow from the written files, poses."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cuvo.synthetic import SynthConfig, build_world, decode_mask, generate_sequence, iter_frames, render_pair
from cuvo.geometry import rigid_flow, so3_exp, warp_backward
from cuvo.trajectory.io import read_tartanair


def _grey(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(image.astype(np.float64) @ np.array([0.299, 0.587, 0.114]))


def _textured(image: np.ndarray, threshold: float = 6.0) -> np.ndarray:
    """Pixels with local structure (grey-level gradient magnitude above `threshold`)."""
    g = _grey(image).numpy()
    gy, gx = np.gradient(g)
    return np.hypot(gx, gy) > threshold


def _warp_errors(img0: np.ndarray, img1: np.ndarray, flow: np.ndarray, mask: np.ndarray):
    g0, g1 = _grey(img0), _grey(img1)
    f = torch.from_numpy(flow.astype(np.float64)).permute(2, 0, 1)[None]
    warped = warp_backward(g1[None, None], f)[0, 0]
    valid, _ = decode_mask(mask)
    sel = torch.from_numpy(valid & _textured(img0))
    err_flow = (warped - g0).abs()[sel].mean().item()
    err_zero = (g1 - g0).abs()[sel].mean().item()
    return err_flow, err_zero, int(sel.sum())


@pytest.mark.parametrize("style,scene,moving,seed", [
    ("handheld", "room", 2, 12), ("driving", "street", 3, 11), ("handheld", "open", 2, 11),
    ("rotation", "corridor", 1, 14),
])
def test_backward_warp_reproduces_frame0(style, scene, moving, seed):
    world = build_world(SynthConfig(frames=3, seed=seed, style=style, scene=scene, moving_objects=moving))
    recs = list(iter_frames(world))
    for a in (0, 1):
        err_flow, err_zero, n = _warp_errors(recs[a].view.image, recs[a + 1].view.image, recs[a].flow, recs[a].mask)
        assert n > 20000, "too few textured valid pixels"
        assert err_flow < 3.0, f"{style}/{scene} pair {a}: warp error {err_flow:.2f} grey levels"
        assert err_zero > 20.0, f"{style}/{scene} pair {a}: zero-flow error only {err_zero:.2f}"


def test_written_flow_is_rigid_flow_from_written_depth_and_poses(tmp_path):
    config = SynthConfig(frames=5, seed=5, style="handheld", scene="open", moving_objects=3, width=320, height=240)
    world = build_world(config)
    seq = generate_sequence(tmp_path / "P000", world)
    traj = read_tartanair(seq / "pose_left.txt")
    intr = torch.from_numpy(world.intrinsics)[None]
    moving_seen = 0
    for i in range(config.frames - 1):
        depth = torch.from_numpy(np.load(seq / "depth_left" / f"{i:06d}_left_depth.npy")).double()[None]
        flow = np.load(seq / "flow" / f"{i:06d}_{i + 1:06d}_flow.npy")
        mask = np.load(seq / "flow" / f"{i:06d}_{i + 1:06d}_mask.npy")
        assert flow.dtype == np.float32 and flow.shape == (240, 320, 2)
        assert mask.dtype == np.uint8 and depth.dtype == torch.float64
        T = torch.from_numpy(np.linalg.inv(traj.T_w_c[i]) @ traj.T_w_c[i + 1])[None]
        rigid, in_front = rigid_flow(depth, T, intr)
        rigid = rigid[0].permute(1, 2, 0).numpy()
        moving = (mask & 128) != 0
        static = ~moving & in_front[0].numpy()
        err = np.abs(rigid - flow).max(axis=2)
        assert err[static].max() < 0.01, f"pair {i}: static flow differs from rigid flow by {err[static].max()}"
        assert set(np.unique(mask[~moving])) <= {0, 1, 10, 100}
        if moving.sum() > 50:
            moving_seen += 1
            # moving objects move on their own: their flow is not the rigid flow, and they are masked
            assert np.median(err[moving]) > 0.2
            assert (mask[moving] != 0).all()
    assert moving_seen >= 2


def test_pose_file_reads_back_to_the_renderer_motion(tmp_path):
    world = build_world(SynthConfig(frames=30, seed=2, style="handheld", scene="open", width=32, height=24))
    seq = generate_sequence(tmp_path / "P001", world)
    traj = read_tartanair(seq / "pose_left.txt")
    assert np.abs(traj.T_w_c - world.T_w_c).max() < 1e-9
    rel_file = np.linalg.inv(traj.T_w_c[:-1]) @ traj.T_w_c[1:]
    rel_render = np.linalg.inv(world.T_w_c[:-1]) @ world.T_w_c[1:]
    assert np.abs(rel_file - rel_render).max() < 1e-9
    # the file itself is NED: a camera moving along its optical axis moves along NED x
    rows = np.loadtxt(seq / "pose_left.txt")
    assert rows.shape == (30, 7)
    from cuvo.geometry import cv_to_ned_transform

    T_ned = cv_to_ned_transform(torch.from_numpy(world.T_w_c)).numpy()
    assert np.abs(rows[:, :3] - T_ned[:, :3, 3]).max() < 1e-9


def test_occlusion_codes_at_a_known_occluder():
    """Camera slides right past a box in front of a wall: wall pixels beside the box get hidden (code 1)."""
    from cuvo.synthetic.render import exact_flow, render_view
    from cuvo.synthetic.scene import Lighting, Scene, SceneBuilder, TexturePool

    rng = np.random.default_rng(0)
    pool = TexturePool(rng)
    b = SceneBuilder(rng, pool)
    b.quad([-10, -5, 8], [0, 10, 0], [20, 0, 0], tex=pool.get("wall"))  # wall z = 8, facing -z (towards the camera)
    b.box([0, 0, 3], [0.5, 0.5, 0.5], yaw=0.6, kind="object")
    scene = Scene("test", b.build(), Lighting(np.array([0, -1.0, 0]), np.ones(3) * 0.5, np.ones(3) * 0.5),
                  pool.bank(), outdoor=False)
    intr = np.array([160.0, 160.0, 160.0, 120.0])
    T0, T1 = np.eye(4), np.eye(4)
    T1[0, 3] = 0.4
    v0 = render_view(scene, T0, intr, (240, 320))
    v1 = render_view(scene, T1, intr, (240, 320))
    flow, mask = exact_flow(scene, v0, v1)
    wall = v0.prim == 0
    box = v0.prim >= 1
    assert (mask[wall] == 1).sum() > 100, "wall pixels behind the box in frame 1 must be cross-occluded"
    assert (mask[box] == 1).sum() == 0, "the box is in front of everything"
    assert (mask[30:-30, :5] == 100).all() and (mask[30:-30, -20:] == 0).all()
    # the right-hand face of the box turns away when the camera circles left around it: self-occlusion
    T2 = np.eye(4)
    c, s = np.cos(-0.9), np.sin(-0.9)
    T2[:3, :3] = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    T2[:3, 3] = np.array([0, 0, 3]) - T2[:3, :3] @ np.array([0, 0, 3])  # orbit about the box centre
    v2 = render_view(scene, T2, intr, (240, 320))
    _, mask2 = exact_flow(scene, v0, v2)
    assert (mask2[box] == 10).sum() > 50, "a box face turning away is hidden by its own box (self-occlusion)"


def test_render_pair_arbitrary_views_match_rotated_camera():
    """Rendering the scene from a camera rolled by 90 degrees about its axis gives the rotated image."""
    world = build_world(SynthConfig(frames=3, seed=4, style="handheld", scene="room", width=96, height=96))
    intr = np.array([48.0, 48.0, 47.5, 47.5])  # centre on the pixel grid's centre: a 90 deg roll maps pixels to pixels
    T0 = world.T_w_c[1]
    roll = np.eye(4)
    roll[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    pair = render_pair(world, T0, T0 @ roll, intr, (96, 96), t0=1.0, t1=1.0)
    img0 = pair.image0.permute(1, 2, 0).numpy()
    img1 = pair.image1.permute(1, 2, 0).numpy()
    # X' = R^T X: u' = v, v' = W-1-u  =>  img1[W-1-u, v] = img0[v, u]  =>  img1 = rot90(img0)
    expected = np.rot90(img0, k=1)
    close = np.abs(img1 - expected).max(axis=2) <= 2
    assert close.mean() > 0.99
    assert torch.allclose(pair.depth1, torch.from_numpy(np.rot90(pair.depth0.numpy(), k=1).copy()), rtol=1e-4)
    # and the flow of a pure roll is the rotation of the pixel grid, exact for every pixel
    u, v = np.meshgrid(np.arange(96.0), np.arange(96.0))
    flow = pair.flow.numpy()
    assert np.abs(flow[0] - (v - u)).max() < 1e-3 and np.abs(flow[1] - (95 - u - v)).max() < 1e-3


def test_pure_rotation_has_no_occlusion():
    """A camera rotating about its centre sees the same surfaces: only 'valid' and 'out of view' codes."""
    world = build_world(SynthConfig(frames=3, seed=4, style="handheld", scene="open", width=320, height=240,
                                    moving_objects=2))
    T0 = world.T_w_c[1]
    R = np.eye(4)
    R[:3, :3] = so3_exp(torch.tensor([0.03, 0.08, -0.02], dtype=torch.float64)).numpy()
    pair = render_pair(world, T0, T0 @ R, world.intrinsics, (240, 320), t0=1.0, t1=1.0)
    codes = set(np.unique(pair.meta["mask"] & 127).tolist())
    assert codes <= {0, 100} and 100 in codes
