"""Flow file formats: Middlebury .flo, KITTI 16-bit PNG, .pfm and TartanAir .npy."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest
import torch

from cuvo.data.flow_io import (
    flo_valid_mask,
    read_flo,
    read_flow,
    read_kitti_flow,
    read_pfm,
    read_pfm_flow,
    read_tartanair_flow,
    write_flo,
    write_flow,
    write_kitti_flow,
    write_pfm,
)
from cuvo.errors import DataFormatError, UserError

SCENES = {"Dimetrodon": (388, 584), "Grove2": (480, 640), "RubberWhale": (388, 584), "Urban2": (480, 640)}


def random_flow(height=7, width=9, seed=0) -> np.ndarray:
    return (np.random.default_rng(seed).normal(size=(2, height, width)) * 20).astype(np.float32)


def backward_warp(image: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """image(x + flow(x)) with bilinear interpolation, NaN outside."""
    height, width = image.shape
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    return cv2.remap(image, xs + flow[0], ys + flow[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=np.nan)


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_middlebury_ground_truth_aligns_frame11_to_frame10(scene, shared_dir):
    folder = shared_dir / "data" / "middlebury_flow_other" / scene
    flow, valid = read_flow(folder / "flow10.flo")
    assert flow.shape == (2, *SCENES[scene]) and flow.dtype == np.float32
    assert 0.93 <= valid.mean() <= 1.0
    frame10 = cv2.imread(str(folder / "frame10.png"), cv2.IMREAD_GRAYSCALE).astype(np.float32)
    frame11 = cv2.imread(str(folder / "frame11.png"), cv2.IMREAD_GRAYSCALE).astype(np.float32)
    warped = backward_warp(frame11, np.where(valid, flow, 0))
    inside = valid & np.isfinite(warped)
    before = np.abs(frame11 - frame10)[valid].mean()
    after = np.abs(warped - frame10)[inside].mean()
    assert after < 0.3 * before, (before, after)
    # swapping u and v (a wrong channel order) does not align the frames
    swapped = backward_warp(frame11, np.where(valid, flow[::-1], 0))
    assert np.abs(swapped - frame10)[valid & np.isfinite(swapped)].mean() > 1.5 * after


def test_flo_roundtrip_and_unknown_values(tmp_path):
    flow = random_flow()
    flow[:, 2, 3] = 1e10  # Middlebury "unknown"
    path = write_flo(tmp_path / "a.flo", flow)
    assert path.stat().st_size == 12 + 8 * 7 * 9
    raw = path.read_bytes()
    assert struct.unpack("<fii", raw[:12]) == (202021.25, 9, 7)
    assert struct.unpack("<ff", raw[12:20]) == (flow[0, 0, 0], flow[1, 0, 0])  # (u, v) interleaved
    back = read_flo(path)
    assert np.array_equal(back, flow)
    valid = flo_valid_mask(back)
    assert not valid[2, 3] and valid.sum() == 7 * 9 - 1
    write_flo(tmp_path / "t.flo", torch.from_numpy(flow))
    assert np.array_equal(read_flo(tmp_path / "t.flo"), flow)


def test_flo_errors(tmp_path):
    bad = tmp_path / "bad.flo"
    bad.write_bytes(struct.pack("<fii", 1.0, 2, 2) + bytes(32))
    with pytest.raises(DataFormatError, match="bad.flo: not a .flo file"):
        read_flo(bad)
    short = tmp_path / "short.flo"
    short.write_bytes(struct.pack("<fii", 202021.25, 2, 2) + bytes(8))
    with pytest.raises(DataFormatError, match="expected 44"):
        read_flo(short)
    with pytest.raises(UserError, match="not found"):
        read_flo(tmp_path / "missing.flo")
    with pytest.raises(UserError, match=r"\(2,H,W\)"):
        write_flo(tmp_path / "x.flo", np.zeros((7, 9, 2)))


def test_kitti_png_layout_roundtrip_and_valid(tmp_path):
    flow = random_flow(seed=1)
    valid = np.ones((7, 9), bool)
    valid[0, 0] = False
    path = write_kitti_flow(tmp_path / "f.png", flow, valid)
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.shape == (7, 9, 3)
    assert raw[1, 1, 2] == round(flow[0, 1, 1] * 64 + 32768)  # R = u (OpenCV order B, G, R)
    assert raw[1, 1, 1] == round(flow[1, 1, 1] * 64 + 32768)  # G = v
    assert raw[1, 1, 0] == 1 and raw[0, 0, 0] == 0  # B = valid
    back, back_valid = read_kitti_flow(path)
    assert np.array_equal(back_valid, valid)
    assert np.abs(back - flow)[:, valid].max() <= 0.5 / 64 + 1e-6
    assert np.all(back[:, 0, 0] == 0)
    with pytest.raises(UserError, match="must end in .png"):
        write_kitti_flow(tmp_path / "f.flo", flow)


def test_kitti_png_rejects_8_bit(tmp_path):
    path = tmp_path / "rgb.png"
    cv2.imwrite(str(path), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(DataFormatError, match="16-bit with 3 channels"):
        read_kitti_flow(path)


def test_pfm_roundtrip_orientation_and_byte_order(tmp_path):
    image = np.arange(12, dtype=np.float32).reshape(3, 4)
    path = write_pfm(tmp_path / "g.pfm", image)
    raw = path.read_bytes()
    assert raw.startswith(b"Pf\n4 3\n-1.0\n")
    first_stored_row = np.frombuffer(raw[len(b"Pf\n4 3\n-1.0\n"):], "<f4", count=4)
    assert np.array_equal(first_stored_row, image[-1])  # bottom row first
    assert np.array_equal(read_pfm(path), image)

    big_endian = tmp_path / "be.pfm"
    big_endian.write_bytes(b"PF\n2 1\n1.0\n" + np.array([1, 2, 3, 4, 5, 6], ">f4").tobytes())
    assert np.array_equal(read_pfm(big_endian), np.array([[[1, 2, 3], [4, 5, 6]]], np.float32))

    flow = random_flow(seed=2)
    write_flow(tmp_path / "f.pfm", flow)
    assert np.array_equal(read_pfm_flow(tmp_path / "f.pfm"), flow)
    assert np.all(read_pfm(tmp_path / "f.pfm")[:, :, 2] == 0)
    (tmp_path / "bad.pfm").write_bytes(b"P6\n1 1\n255\n\0\0\0")
    with pytest.raises(DataFormatError, match="not a PFM file"):
        read_pfm(tmp_path / "bad.pfm")


def test_tartanair_npy_sample_and_roundtrip(tmp_path, shared_dir):
    path = shared_dir / "data" / "tartanair_v2_sample" / "flow_img.npy"
    flow = read_tartanair_flow(path)
    raw = np.load(path)
    assert flow.shape == (2, 200, 200) and flow.dtype == np.float32
    assert np.array_equal(flow[0], raw[:, :, 0]) and np.array_equal(flow[1], raw[:, :, 1])
    assert flow.min() == pytest.approx(-15.818, abs=1e-3) and flow.max() == pytest.approx(79.852, abs=1e-3)
    write_flow(tmp_path / "f.npy", flow)
    back, valid = read_flow(tmp_path / "f.npy")
    assert np.array_equal(back, flow) and valid.all()
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(DataFormatError, match="not a plain .npy array"):
        read_tartanair_flow(tmp_path / "obj.npy")


def test_dispatch_rejects_unknown_extension(tmp_path):
    with pytest.raises(UserError, match="unknown flow format '.txt'"):
        read_flow(tmp_path / "flow.txt")
