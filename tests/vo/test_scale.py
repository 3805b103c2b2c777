"""Scale policies for monocular steps."""

import numpy as np
import pytest

from cuvo.errors import UserError
from cuvo.vo.scale import FixedScale, GroundTruthScale, RawScale, UnitScale, parse_scale


def _step(t, angle=0.1):
    T = np.eye(4)
    c, s = np.cos(angle), np.sin(angle)
    T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    T[:3, 3] = t
    return T


def test_policies_change_only_the_translation_length():
    T = _step([0.3, 0.0, 0.4])
    for policy, length in ((RawScale(), 0.5), (UnitScale(), 1.0), (FixedScale(2.5), 2.5)):
        out = policy.apply(0, T)
        np.testing.assert_allclose(out[:3, :3], T[:3, :3])
        np.testing.assert_allclose(np.linalg.norm(out[:3, 3]), length)
        np.testing.assert_allclose(out[:3, 3] / np.linalg.norm(out[:3, 3]), [0.6, 0.0, 0.8])
    assert not np.shares_memory(RawScale().apply(0, T), T)


def test_zero_translation_stays_zero():
    out = UnitScale().apply(0, _step([0.0, 0.0, 0.0]))
    np.testing.assert_array_equal(out[:3, 3], 0.0)


def test_ground_truth_scale_uses_each_pair_step_length():
    gt = np.stack([np.eye(4)] * 4)
    for k, z in enumerate([0.0, 1.0, 3.0, 3.5]):
        gt[k, 2, 3] = z
    policy = GroundTruthScale.from_poses(gt)
    np.testing.assert_allclose(policy.step_lengths, [1.0, 2.0, 0.5])
    for k, want in enumerate([1.0, 2.0, 0.5]):
        np.testing.assert_allclose(np.linalg.norm(policy.apply(k, _step([1.0, 1.0, 0.0]))[:3, 3]), want)
    with pytest.raises(UserError, match="no ground truth"):
        policy.apply(3, _step([1.0, 0, 0]))


def test_parse_scale():
    assert isinstance(parse_scale(None), UnitScale)
    assert isinstance(parse_scale("raw"), RawScale)
    assert parse_scale("fixed:0.8").step == 0.8
    assert parse_scale("1.5").step == 1.5
    assert parse_scale(2).describe() == "fixed:2"
    assert isinstance(parse_scale("gt", np.stack([np.eye(4)] * 2)), GroundTruthScale)
    with pytest.raises(UserError, match="needs ground truth"):
        parse_scale("gt")
    with pytest.raises(UserError, match="scale must be one of"):
        parse_scale("metres")
    with pytest.raises(UserError, match="positive"):
        parse_scale("fixed:-1")
