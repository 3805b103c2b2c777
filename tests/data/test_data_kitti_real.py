"""Real KITTI: the clip of sequence 06 (51 frames) arranged in the KITTI odometry layout.

Shows that the adapter's motions are the ground-truth relative poses, the intrinsics come from P0, and the
ground truth agrees with the images in our conventions (median epipolar error of ORB matches < 1 px).
"""

import cv2
import numpy as np
import pytest
import torch

from cuvo.data import kitti
from cuvo.geometry import cv_to_ned_transform
from cuvo.trajectory.io import read_kitti


@pytest.fixture(scope="module")
def clip(shared_dir):
    return shared_dir.resolve() / "data" / "kitti_odom_06_clip"


@pytest.fixture(scope="module")
def kitti_root(tmp_path_factory, clip):
    """ROOT/sequences/06/{image_0 -> clip, calib.txt (labelled), times.txt (51 lines)}, ROOT/poses/06.txt."""
    root = tmp_path_factory.mktemp("kitti")
    seq = root / "sequences" / "06"
    seq.mkdir(parents=True)
    (seq / "image_0").symlink_to(clip / "image_0", target_is_directory=True)
    rows = [ln for ln in (clip / "calib.txt").read_text().splitlines() if ln.strip()]
    (seq / "calib.txt").write_text("".join(f"P{k}: {row.strip()}\n" for k, row in enumerate(rows)))
    times = (clip / "times_full_seq06.txt").read_text().splitlines()[:51]
    (seq / "times.txt").write_text("\n".join(times) + "\n")
    (root / "poses").mkdir()
    (root / "poses" / "06.txt").write_text((clip / "poses.txt").read_text())
    return root


@pytest.fixture(scope="module")
def sequence(kitti_root):
    return kitti.open_sequence(kitti_root, "06", camera="image_0")


def test_layout_found(kitti_root, sequence, clip):
    assert kitti.list_sequences(kitti_root) == ["06"]
    assert len(sequence) == 51
    assert sequence.has_ground_truth and sequence.pose_valid.all()
    times = np.loadtxt(clip / "times_full_seq06.txt")[:51]
    np.testing.assert_array_equal(sequence.timestamps, times)
    image = sequence.image(0)
    assert image.shape == (370, 1226, 3) and image.dtype == np.uint8
    assert (image[..., 0] == image[..., 1]).all() and (image[..., 1] == image[..., 2]).all()  # gray -> 3 channels


def test_intrinsics_from_P0(sequence):
    np.testing.assert_allclose(sequence.intrinsics, [707.0912, 707.0912, 601.8873, 183.1104], rtol=0, atol=1e-9)


def test_motions_equal_ground_truth(sequence, clip):
    gt = read_kitti(clip / "poses.txt")
    for gap in (1, 2):
        expected = gt.relative_motions(gap)
        for i in range(len(sequence) - gap):
            np.testing.assert_allclose(sequence.motion(i, i + gap), expected[i], atol=1e-12)
        sample = sequence.pair(0, gap)
        np.testing.assert_allclose(sample.T_c0_c1.numpy(), expected[0], atol=1e-12)
    # the car drives forward: +z in the OpenCV camera frame
    assert sequence.motion(0, 1)[2, 3] > 1.0


@pytest.fixture(scope="module")
def orb_features(sequence):
    orb = cv2.ORB_create(3000)
    return [orb.detectAndCompute(cv2.cvtColor(sequence.image(i), cv2.COLOR_RGB2GRAY), None) for i in range(len(sequence))]


def _matches(f0, f1, ratio=0.75):
    """ORB matches with Lowe's ratio test -> (p0, p1) pixel arrays (no geometric filtering)."""
    (k0, d0), (k1, d1) = f0, f1
    pairs = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(d0, d1, k=2)
    good = [m for m, n in (p for p in pairs if len(p) == 2) if m.distance < ratio * n.distance]
    return np.array([k0[m.queryIdx].pt for m in good]), np.array([k1[m.trainIdx].pt for m in good])


def _epipolar_errors(p0, p1, T_c0_c1, K):
    """Symmetric point-to-epipolar-line distance (px) of matches under the motion T_c0_c1 and camera K."""
    # X0 = R X1 + t  ->  x0^T [t]x R x1 = 0
    R, t = T_c0_c1[:3, :3], T_c0_c1[:3, 3]
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    Kinv = np.linalg.inv(K)
    F = Kinv.T @ tx @ R @ Kinv
    h0 = np.c_[p0, np.ones(len(p0))]
    h1 = np.c_[p1, np.ones(len(p1))]
    lines0 = h1 @ F.T  # epipolar lines in image 0 of the points of image 1
    lines1 = h0 @ F  # epipolar lines in image 1 of the points of image 0
    d_0 = np.abs((h0 * lines0).sum(1)) / np.linalg.norm(lines0[:, :2], axis=1)
    d_1 = np.abs((h1 * lines1).sum(1)) / np.linalg.norm(lines1[:, :2], axis=1)
    return 0.5 * (d_0 + d_1)


@pytest.mark.parametrize("gap", [1, 2])
def test_ground_truth_agrees_with_images(sequence, orb_features, gap):
    """Median epipolar error of all ORB matches of all pairs (i, i+gap) under the ground truth < 1 px.

    Measured: 0.56 px (gap 1) and 0.68 px (gap 2) pooled; per pair the median stays under 2.5 px (the worst,
    frames 7-9, is where KITTI's GPS/IMU ground truth is least consistent with the images).
    """
    fx, fy, cx, cy = sequence.intrinsics
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])
    pooled, pooled_bad, per_pair = [], [], []
    for i in range(len(sequence) - gap):
        p0, p1 = _matches(orb_features[i], orb_features[i + gap])
        assert len(p0) > 200
        errors = _epipolar_errors(p0, p1, sequence.motion(i, i + gap), K)
        pooled.append(errors)
        # the check is discriminative: the same motion in the wrong axes (NED instead of OpenCV) fails
        wrong = cv_to_ned_transform(torch.from_numpy(sequence.motion(i, i + gap))).numpy()
        pooled_bad.append(_epipolar_errors(p0, p1, wrong, K))
        per_pair.append(float(np.median(errors)))
    median = float(np.median(np.concatenate(pooled)))
    assert median < 1.0, median
    assert max(per_pair) < 2.5, per_pair
    assert float(np.median(np.concatenate(pooled_bad))) > 2.5 * median, np.median(np.concatenate(pooled_bad))


def test_unlabelled_calib_rows_are_P0_P1(kitti_root, tmp_path, clip):
    # the clip's own calib.txt has no 'P0:' labels: rows are taken as P0, P1, ... in order
    calib = kitti.read_kitti_calib(clip / "calib.txt")
    assert set(calib) == {"P0", "P1"}
    cam, t1 = kitti.kitti_projection_camera(calib["P1"])
    np.testing.assert_allclose(t1, [-379.8145 / 707.0912, 0, 0], atol=1e-12)  # stereo baseline 0.537 m
    assert abs(np.linalg.norm(t1) - 0.537) < 1e-3
