"""The `Trajectory` type: validation at construction, immutability, operations returning new objects."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuvo.geometry import so3_exp
from cuvo.trajectory import Trajectory


def random_poses(n, seed=0, step=1.0):
    rng = np.random.default_rng(seed)
    R = so3_exp(torch.from_numpy(rng.normal(scale=0.5, size=(n, 3)))).numpy()
    p = np.cumsum(rng.normal(scale=step, size=(n, 3)), axis=0)
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = p
    T[:, 3, 3] = 1
    return T


def make(n=10, seed=0):
    return Trajectory(np.arange(n) * 0.1, random_poses(n, seed))


def test_basic_properties():
    T = random_poses(5)
    traj = Trajectory(np.arange(5, dtype=float), T)
    assert traj.num_poses == len(traj) == 5
    np.testing.assert_array_equal(traj.positions, T[:, :3, 3])
    np.testing.assert_array_equal(traj.rotations, T[:, :3, :3])
    steps = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
    assert traj.length_m == pytest.approx(steps.sum())
    np.testing.assert_allclose(traj.distances, np.concatenate([[0], np.cumsum(steps)]))
    assert traj.timestamps.dtype == np.float64 and traj.T_w_c.dtype == np.float64
    assert "5 poses" in repr(traj)


def test_arrays_are_copied_and_read_only():
    T = random_poses(4)
    t = np.arange(4, dtype=float)
    traj = Trajectory(t, T)
    T[0, 0, 3] = 99.0
    t[0] = -5
    assert traj.T_w_c[0, 0, 3] != 99.0 and traj.timestamps[0] == 0
    with pytest.raises(ValueError):
        traj.T_w_c[0, 0, 3] = 1.0
    with pytest.raises(ValueError):
        traj.timestamps[0] = 1.0
    with pytest.raises(ValueError):
        traj.positions[0, 0] = 1.0


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda t, T: (t[:3], T), "3 timestamps but 4 poses"),
        (lambda t, T: (t, T[:, :3, :]), "shape"),
        (lambda t, T: (t.reshape(2, 2), T), "1-D"),
        (lambda t, T: (t[:0], T[:0]), "at least one pose"),
        (lambda t, T: (np.array([0, 1, np.nan, 3.0]), T), "not finite"),
        (lambda t, T: (t, np.where(np.arange(4)[:, None, None] == 2, np.inf, T)), "non-finite"),
        (lambda t, T: (np.array([0, 2, 1, 3.0]), T), "never decrease: pose 2 has t=1.0 after t=2.0"),
    ],
)
def test_invalid_construction(mutate, message):
    t = np.arange(4, dtype=float)
    T = random_poses(4)
    with pytest.raises(ValueError, match=message):
        Trajectory(*mutate(t, T))


def test_invalid_rotation_and_bottom_row():
    T = random_poses(3)
    bad = T.copy()
    bad[1, :3, :3] *= 1.1
    with pytest.raises(ValueError, match="pose 1 has an invalid rotation"):
        Trajectory(np.arange(3.0), bad)
    refl = T.copy()
    refl[2, :3, 0] *= -1  # a reflection (det -1)
    with pytest.raises(ValueError, match="pose 2 has an invalid rotation"):
        Trajectory(np.arange(3.0), refl)
    bottom = T.copy()
    bottom[0, 3, 0] = 0.5
    with pytest.raises(ValueError, match="not homogeneous"):
        Trajectory(np.arange(3.0), bottom)
    # a small defect (KITTI files with 7 significant digits) is accepted
    near = T.copy()
    near[0, :3, :3] += 1e-6
    Trajectory(np.arange(3.0), near)


def test_operations_return_new_objects():
    traj = make(8)
    before = traj.T_w_c.copy()
    M = np.eye(4)
    M[:3, :3] = so3_exp(torch.tensor([0.1, -0.2, 0.3], dtype=torch.float64)).numpy()
    M[:3, 3] = [1, 2, 3]
    moved = traj.transformed(M)
    scaled = traj.scaled(2.0)
    sim = traj.sim3_transformed(M[:3, :3], M[:3, 3], 0.5)
    for other in (moved, scaled, sim, traj.time_shifted(1.0), traj.relative_to_first(), traj[1:4]):
        assert other is not traj
    np.testing.assert_array_equal(traj.T_w_c, before)
    np.testing.assert_allclose(moved.T_w_c, M @ before)
    np.testing.assert_allclose(scaled.positions, 2 * before[:, :3, 3])
    np.testing.assert_array_equal(scaled.rotations, before[:, :3, :3])
    np.testing.assert_allclose(sim.positions, 0.5 * before[:, :3, 3] @ M[:3, :3].T + M[:3, 3])
    np.testing.assert_allclose(traj.time_shifted(1.0).timestamps, traj.timestamps + 1.0)
    rel = traj.relative_to_first()
    np.testing.assert_allclose(rel.T_w_c[0], np.eye(4), atol=1e-12)
    with pytest.raises(ValueError):
        traj.scaled(0.0)


def test_slicing_and_indexing():
    traj = make(10)
    part = traj[2:7]
    assert part.num_poses == 5
    np.testing.assert_array_equal(part.timestamps, traj.timestamps[2:7])
    one = traj[-1]
    assert one.num_poses == 1 and one.timestamps[0] == traj.timestamps[-1]
    picked = traj[np.array([0, 3, 9])]
    np.testing.assert_array_equal(picked.T_w_c, traj.T_w_c[[0, 3, 9]])
    mask = np.zeros(10, dtype=bool)
    mask[::2] = True
    assert traj[mask].num_poses == 5
    with pytest.raises(ValueError, match="never decrease"):
        traj[np.array([3, 1])]
    assert traj[np.array([1, 1, 2])].num_repeated_timestamps == 1  # a repeated pose (evo's association)
    with pytest.raises(IndexError):
        traj[20]
    with pytest.raises(IndexError):
        traj[5:5]
    assert len(list(traj)) == 10


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 30), st.integers(0, 10_000), st.integers(1, 3))
def test_relative_motions_and_from_motions_round_trip(n, seed, delta):
    T = random_poses(n, seed)
    traj = Trajectory(np.arange(n, dtype=float), T)
    motions = traj.relative_motions(1)
    back = Trajectory.from_motions(motions, T_w_c0=T[0], timestamps=traj.timestamps)
    np.testing.assert_allclose(back.T_w_c, T, atol=1e-9)
    if n > delta:
        m = traj.relative_motions(delta)
        np.testing.assert_allclose(m, np.linalg.inv(T[:-delta]) @ T[delta:], atol=1e-9)


def test_from_motions_defaults():
    traj = Trajectory.from_motions(np.repeat(np.eye(4)[None], 3, axis=0))
    assert traj.num_poses == 4
    np.testing.assert_array_equal(traj.timestamps, [0, 1, 2, 3])
    single = Trajectory.from_motions(np.zeros((0, 4, 4)))
    assert single.num_poses == 1


def test_from_positions_rotations():
    T = random_poses(4)
    traj = Trajectory.from_positions_rotations(np.arange(4.0), T[:, :3, 3], T[:, :3, :3])
    np.testing.assert_array_equal(traj.T_w_c, T)
    with pytest.raises(ValueError):
        Trajectory.from_positions_rotations(np.arange(4.0), T[:, :3, 3], T[:3, :3, :3])
