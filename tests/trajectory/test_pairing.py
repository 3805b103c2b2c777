"""Pairing estimate and ground-truth files by sequence name (`cuvo.trajectory.pairing`)."""

import pytest

from cuvo.errors import UserError
from cuvo.trajectory.pairing import natural_key, pair_directories, pair_files, sequence_name


@pytest.mark.parametrize("path, role, name", [
    ("09.txt", "gt", "09"), ("poses/09.txt", "est", "09"), ("MH_01_gt.csv", "gt", "MH_01"),
    ("MH_01_est.txt", "est", "MH_01"), ("fr1_xyz-groundtruth.txt", "gt", "fr1_xyz"),
    ("pose_GT.txt", "gt", "pose"), ("x_ground_truth.txt", "gt", "x"), ("gt.txt", "gt", "gt"),
    ("run_gt.txt", "est", "run_gt"),  # a role suffix only counts for its own role
])
def test_sequence_name(path, role, name):
    assert sequence_name(path, role) == name


def test_natural_order():
    assert sorted(["10", "2", "1", "b", "a10", "a9"], key=natural_key) == ["1", "2", "10", "a9", "a10", "b"]


def test_pair_directories(tmp_path):
    est, gt = tmp_path / "est", tmp_path / "gt"
    est.mkdir()
    gt.mkdir()
    for name in ("10.txt", "2_est.txt", ".hidden.txt", "notes.md"):
        (est / name).write_text("x")
    for name in ("10.txt", "2_gt.txt", "3.txt", "times.txt", "00_times.txt"):
        (gt / name).write_text("x")
    (est / "sub.txt").mkdir()  # folders are not files
    pairing = pair_directories(est, gt)
    assert [(p.name, p.est_path.name, p.gt_path.name) for p in pairing.pairs] == [
        ("2", "2_est.txt", "2_gt.txt"), ("10", "10.txt", "10.txt")]
    assert pairing.unmatched_gt == ("3",)


def test_pairing_errors(tmp_path):
    with pytest.raises(UserError, match="not a folder"):
        pair_directories(tmp_path / "nope", tmp_path)
    with pytest.raises(UserError, match="no trajectory files"):
        pair_files([], [tmp_path / "1.txt"])
    with pytest.raises(UserError, match=r"a\.txt and a_gt\.txt are both sequence 'a'"):
        pair_files([tmp_path / "a.txt"], [tmp_path / "a.txt", tmp_path / "a_gt.txt"])
    with pytest.raises(UserError, match=r"no ground truth for sequence\(s\) b, c of .* \(found: a\)"):
        pair_files([tmp_path / n for n in ("a.txt", "b.txt", "c.txt")], [tmp_path / "a.txt"])
