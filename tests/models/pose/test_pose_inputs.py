"""Pose-network inputs: TartanVO's intrinsics layer, the 1/4-resolution flow (×0.05) and pooled uncertainty."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from cuvo.errors import UserError
from cuvo.models.pose.inputs import (
    center_crop_size,
    flow_input,
    Crop,
    Resize,
    center_crop_steps,
    intrinsics_layer,
    transformed_intrinsics_layer,
    uncertainty_input,
)


@pytest.fixture(scope="module")
def ref(shared_dir):
    data = torch.load(shared_dir / "reference" / "tartanvo_posenet_ref.pt", weights_only=True)
    return {"intrinsics": data["intrinsics"], "params": data["intrinsics_params"], "input": data["input"]}


@pytest.mark.parametrize("camera", ["tartanair", "euroc", "kitti10"])
def test_official_construction_matches_the_reference(ref, camera, kc_reference):
    w, h, fx, fy, cx, cy = ref["params"][camera].tolist()
    expected = ref["intrinsics"][camera]
    oracle = kc_reference.center_crop(int(w), int(h), fx, fy, cx, cy)
    layer = transformed_intrinsics_layer(torch.tensor([[fx, fy, cx, cy]]), (int(h), int(w)),
                                         center_crop_steps(int(h), int(w)))[0]
    assert layer.shape == oracle.shape == expected.shape == (2, 112, 160)
    assert (oracle - expected).abs().max() <= 1e-6
    assert (layer - expected).abs().max() <= 1e-6 and (layer - oracle).abs().max() <= 1e-6


@pytest.mark.parametrize("size", [(370, 1226), (480, 640), (376, 1241), (300, 560), (600, 900)])
def test_the_builder_equals_the_step_by_step_construction(kc_reference, size):
    """The one builder against the oracle: centre crops with and without upscaling, and an arbitrary chain."""
    h, w = size
    fx, fy, cx, cy = 0.9 * w, 0.85 * w, 0.52 * w - 3.25, 0.47 * h + 1.5
    K = torch.tensor([[fx, fy, cx, cy]], dtype=torch.float64)
    layer = transformed_intrinsics_layer(K, size, center_crop_steps(h, w))[0]
    torch.testing.assert_close(layer, kc_reference.center_crop(w, h, fx, fy, cx, cy), atol=1e-6, rtol=0)
    chain = (Crop(7, 11, h - 20, w - 30), Resize(2 * h, 3 * w), Resize(h // 4, w // 4))
    full = kc_reference.full_size(w, h, fx, fy, cx, cy)[:, 7:h - 13, 11:w - 19]
    expected = kc_reference.resize(kc_reference.resize(full, (2 * h, 3 * w)), (h // 4, w // 4))
    torch.testing.assert_close(transformed_intrinsics_layer(K, size, chain)[0], expected, atol=1e-6, rtol=0)
    # no steps: the full-size layer itself
    torch.testing.assert_close(transformed_intrinsics_layer(K, size)[0], kc_reference.full_size(w, h, fx, fy, cx, cy),
                               atol=1e-6, rtol=0)


def test_reference_input_channels_are_those_layers(ref):
    assert torch.equal(ref["input"][0, 2:], ref["intrinsics"]["tartanair"])
    assert torch.equal(ref["input"][1, 2:], ref["intrinsics"]["euroc"])


def test_crop_geometry():
    assert center_crop_size(480, 640, (448, 640)) == (480, 640, 16, 0)
    assert center_crop_size(480, 752, (448, 640)) == (480, 752, 16, 56)
    assert center_crop_size(370, 1226, (448, 640)) == (448, 1484, 0, 422)  # KITTI: upscaled by 448/370 first


@pytest.mark.parametrize("camera", ["tartanair", "euroc"])
def test_batched_layer_equals_official_for_images_at_network_size(ref, camera):
    """A centre crop only shifts the principal point, so the batched builder fed the cropped image's
    intrinsics gives the official layer."""
    w, h, fx, fy, cx, cy = ref["params"][camera].tolist()
    _, _, top, left = center_crop_size(int(h), int(w), (448, 640))
    K = torch.tensor([[fx, fy, cx - left, cy - top], [fx, fy, cx - left, cy - top]])
    layer = intrinsics_layer(K, (448, 640))
    assert layer.shape == (2, 2, 112, 160)
    assert (layer - ref["intrinsics"][camera]).abs().max() <= 1e-6


def test_kitti_recomputed_from_resized_intrinsics_is_off(ref):
    """The reason for the official construction: rescaled intrinsics give sub-pixel offsets (docs/design.md §2.1)."""
    w, h, fx, fy, cx, cy = ref["params"]["kitti10"].tolist()
    s = 448 / 370
    K = torch.tensor([[fx * s, fy * s, cx * s - 422, cy * s]])
    diff = (intrinsics_layer(K, (448, 640))[0] - ref["intrinsics"]["kitti10"]).abs().max()
    assert 1e-5 < diff < 1e-2


def test_full_resolution_layer_formula():
    layer = transformed_intrinsics_layer(torch.tensor([[2.0, 4.0, 1.0, 2.0]]), (3, 5))[0]
    assert torch.allclose(layer[0, 1], torch.tensor([-0.25, 0.25, 0.75, 1.25, 1.75]))
    assert torch.allclose(layer[1, :, 0], torch.tensor([-0.375, -0.125, 0.125]))


def test_flow_input_is_cv2_bilinear_quarter_times_005():
    gen = torch.Generator().manual_seed(0)
    flow = torch.randn(2, 2, 64, 96, generator=gen) * 20
    ours = flow_input(flow)
    cv = np.stack([cv2.resize(f.permute(1, 2, 0).numpy(), (0, 0), fx=0.25, fy=0.25, interpolation=cv2.INTER_LINEAR)
                   for f in flow])
    expected = torch.from_numpy(cv).permute(0, 3, 1, 2) * 0.05
    assert ours.shape == (2, 2, 16, 24)
    assert (ours - expected).abs().max() <= 1e-5
    # a constant flow keeps its value × 0.05 (not divided by 4)
    assert torch.allclose(flow_input(torch.full((1, 2, 8, 8), 40.0)), torch.full((1, 2, 2, 2), 2.0))


def test_uncertainty_is_average_pooled():
    u = torch.arange(64.0).view(1, 1, 8, 8)
    pooled = uncertainty_input(u)
    assert pooled.shape == (1, 1, 2, 2)
    assert pooled[0, 0, 0, 0].item() == pytest.approx(np.mean([r * 8 + c for r in range(4) for c in range(4)]))


def test_input_checks():
    with pytest.raises(UserError, match="multiple of the pose-network downscale 4"):
        flow_input(torch.zeros(1, 2, 10, 16))
    with pytest.raises(UserError, match=r"\(B,2,H,W\)"):
        flow_input(torch.zeros(1, 3, 16, 16))
    with pytest.raises(UserError, match=r"\(B,4\)"):
        intrinsics_layer(torch.zeros(1, 3), (448, 640))
    with pytest.raises(UserError, match="positive"):
        intrinsics_layer(torch.tensor([[0.0, 1.0, 2.0, 3.0]]), (448, 640))
    with pytest.raises(UserError, match=r"\(B,1,H,W\)"):
        uncertainty_input(torch.zeros(1, 2, 8, 8))
