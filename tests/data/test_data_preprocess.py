"""Preprocessing to the network: exact intrinsics through resize/crop, TartanVO's K^c, random resize-crop."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from cuvo.data.preprocess import (
    RandomResizeCrop,
    ToNetwork,
    crop_sample,
    pose_network_input,
    resize_sample,
    to_network,
)
from cuvo.data.sample import PairSample, collate_pairs
from cuvo.geometry import pixel_grid, rigid_flow
from cuvo.models.pose.inputs import flow_input

EXPANSION = 0.1  # forward motion towards a fronto-parallel plane: flow = (x - c) * EXPANSION, linear in x


def linear_sample(H, W, fx, fy, cx, cy, images=True):
    """A pair whose flow is the expansion field about the principal point, (x - c)·k: a resize/crop keeps it
    linear about the *new* principal point only if the intrinsics update is exact."""
    grid = pixel_grid(H, W, torch.float64)
    flow = torch.stack([(grid[0] - cx) * EXPANSION, (grid[1] - cy) * EXPANSION]).to(torch.float32)
    valid = torch.ones(H, W, dtype=torch.bool)
    valid[0, 0] = False
    img = torch.rand(3, H, W, generator=torch.Generator().manual_seed(0)) * 255 if images else None
    return PairSample(image0=img, image1=img, intrinsics=torch.tensor([fx, fy, cx, cy], dtype=torch.float64),
                      T_c0_c1=torch.eye(4, dtype=torch.float64), flow=flow, valid=valid,
                      depth0=torch.full((H, W), 4.0), depth1=torch.full((H, W), 4.0), meta={"dataset": "x"})


def expected_flow(sample):
    H, W = sample.size
    fx, fy, cx, cy = sample.intrinsics.tolist()
    grid = pixel_grid(H, W, torch.float64)
    return torch.stack([(grid[0] - cx) * EXPANSION, (grid[1] - cy) * EXPANSION])


def interior(x, margin=2):
    return x[..., margin:-margin, margin:-margin]


@pytest.mark.parametrize("case", ["tartanair", "kitti", "euroc", "small"])
def test_to_network_exact_intrinsics_and_official_layer(case, kc_reference):
    W, H, fx, fy, cx, cy = {
        "tartanair": (640, 480, 320.0, 320.0, 320.0, 240.0),
        "kitti": (1226, 370, 707.0912, 707.0912, 601.8873, 183.1104),
        "euroc": (752, 480, 458.654, 457.296, 367.215, 248.375),
        "small": (320, 240, 160.0, 160.0, 159.5, 119.5),
    }[case]
    s = to_network(linear_sample(H, W, fx, fy, cx, cy))
    assert s.size == (448, 640) and s.image0.shape == (3, 448, 640) and s.flow.shape == (2, 448, 640)
    assert s.valid.shape == (448, 640) and s.depth0.shape == (448, 640)
    # the flow stays the expansion field about the new principal point: the intrinsics update is exact
    torch.testing.assert_close(interior(s.flow.double()), interior(expected_flow(s)), atol=2e-4, rtol=0)
    # the official TartanVO K^c (built at the original size, cropped, resized by 1/4)
    official = kc_reference.center_crop(W, H, fx, fy, cx, cy)
    assert s.intrinsics_layer.shape == (2, 112, 160)
    torch.testing.assert_close(s.intrinsics_layer, official, atol=1e-6, rtol=0)
    if case == "tartanair":  # 480 -> 448: a pure crop of 16 rows
        np.testing.assert_allclose(s.intrinsics.numpy(), [320, 320, 320, 224])
        assert s.meta["preprocess"][0]["top"] == 16
    if case == "kitti":  # TartanVO's CropCenter: upscale to 1484x448, cut the centre 640
        assert s.meta["preprocess"][0]["resized"] == (448, 1484)
        sx, sy = 1484 / 1226, 448 / 370
        np.testing.assert_allclose(s.intrinsics.numpy(), [fx * sx, fy * sy, (cx + 0.5) * sx - 0.5 - 422,
                                                          (cy + 0.5) * sy - 0.5], rtol=1e-12)


def test_resize_and_crop_primitives():
    s = linear_sample(60, 80, 50.0, 52.0, 39.3, 30.1)
    r = resize_sample(s, size=(90, 100))
    torch.testing.assert_close(interior(r.flow.double()), interior(expected_flow(r)), atol=1e-4, rtol=0)
    c = crop_sample(r, 7, 11, 40, 60)
    np.testing.assert_allclose(c.intrinsics.numpy(), r.intrinsics.numpy() - [0, 0, 11, 7])
    torch.testing.assert_close(c.flow, r.flow[:, 7:47, 11:71])
    corner = crop_sample(r, 0, 1, 40, 60)  # holds the invalid pixels: the mask is cut at the window, not resampled
    assert torch.equal(corner.valid, r.valid[0:40, 1:61]) and not corner.valid.all()
    # the invalid pixel spreads to its bilinear neighbours, never the other way
    assert not r.valid[0, 0] and r.valid[10:, 10:].all()


def test_batched_equals_per_sample():
    a = linear_sample(370, 1226, 707.0, 707.0, 601.0, 183.0)
    b = linear_sample(370, 1226, 700.0, 705.0, 610.0, 180.0)
    one = collate_pairs([to_network(a), to_network(b)])
    both = to_network(collate_pairs([a, b]))
    for name in ("image0", "flow", "valid", "intrinsics", "intrinsics_layer"):
        torch.testing.assert_close(getattr(both, name), getattr(one, name))


def test_random_resize_crop_is_tartanvo_like_and_exact(kc_reference):
    rrc = RandomResizeCrop()
    s = linear_sample(480, 640, 320.0, 320.0, 320.0, 240.0)
    g = torch.Generator().manual_seed(3)
    params = [rrc.sample_params((480, 640), g) for _ in range(20)]
    for p in params:
        assert 1 <= p["scale_w"] <= 2.5 and 1 <= p["scale_h"] <= 2.5
        assert p["crop_w"] == int(np.ceil(640 / p["scale_w"])) and p["crop_h"] == int(np.ceil(448 / p["scale_h"]))
        assert 0 <= p["x1"] <= 640 - p["crop_w"] and 0 <= p["y1"] <= 480 - p["crop_h"]
    assert len({round(p["scale_w"], 6) for p in params}) == 20
    p = params[0]
    out = rrc.apply(s, p)
    assert out.size == (448, 640) and out.intrinsics_layer.shape == (2, 112, 160)
    fx, fy, cx, cy = out.intrinsics.tolist()
    assert fx == pytest.approx(320 * p["scale_w"]) and fy == pytest.approx(320 * p["scale_h"])
    assert cx == pytest.approx((320 - p["x1"] + 0.5) * p["scale_w"] - 0.5)
    # flow scaled with the resize and consistent with the new intrinsics
    torch.testing.assert_close(interior(out.flow.double()), interior(expected_flow(out)), atol=2e-4, rtol=0)
    # K^c: the original-size layer sampled where each output pixel comes from, then 1/4
    d = torch.arange(160, dtype=torch.float64)
    u_out = 4 * d + 1.5
    u_src = (u_out + 0.5) / p["scale_w"] - 0.5 + p["x1"]
    torch.testing.assert_close(out.intrinsics_layer[0, 50].double(), (u_src - 320 + 0.5) / 320, atol=1e-5, rtol=0)
    # ... and equal to transforming the original-size layer like the image (TartanVO's construction)
    for q in params[:6]:
        layer = kc_reference.full_size(640, 480, 320.0, 320.0, 320.0, 240.0)[None]
        layer = layer[..., q["y1"]:q["y1"] + q["crop_h"], q["x1"]:q["x1"] + q["crop_w"]]
        layer = F.interpolate(layer, scale_factor=(q["scale_h"], q["scale_w"]), mode="bilinear",
                              align_corners=False, recompute_scale_factor=False)[..., :448, :640]
        layer = F.interpolate(layer, size=(112, 160), mode="bilinear", align_corners=False)[0]
        torch.testing.assert_close(rrc.apply(s, q).intrinsics_layer, layer, atol=2e-6, rtol=0)
    # replay: the same params give the same sample; the draw is logged in meta
    again = rrc.apply(s, out.meta["preprocess"][-1] | {})
    torch.testing.assert_close(again.flow, out.flow)
    # seeded draws are reproducible
    a = rrc(s, torch.Generator().manual_seed(5))
    b = rrc(s, torch.Generator().manual_seed(5))
    torch.testing.assert_close(a.flow, b.flow)
    # fix_ratio / keep_center
    p2 = RandomResizeCrop(fix_ratio=True, keep_center=True).sample_params((480, 640), torch.Generator().manual_seed(1))
    assert p2["scale_w"] == p2["scale_h"] and p2["x1"] == (640 - p2["crop_w"]) // 2


def test_random_resize_crop_small_image_keeps_target():
    out = RandomResizeCrop()(linear_sample(240, 320, 160.0, 160.0, 160.0, 120.0), torch.Generator().manual_seed(0))
    assert out.size == (448, 640)
    torch.testing.assert_close(interior(out.flow.double()), interior(expected_flow(out)), atol=2e-4, rtol=0)


def test_pose_network_input():
    s = to_network(linear_sample(480, 640, 320.0, 320.0, 320.0, 240.0))
    x = pose_network_input(s)
    assert x.shape == (4, 112, 160)
    torch.testing.assert_close(x[:2], flow_input(s.flow[None])[0])
    torch.testing.assert_close(x[2:], s.intrinsics_layer)
    # without a stored K^c it is built from the intrinsics at the network size (batched too)
    batch = collate_pairs([s.replace(intrinsics_layer=None)] * 2)
    xb = pose_network_input(batch)
    assert xb.shape == (2, 4, 112, 160)
    torch.testing.assert_close(xb[0, 2:], s.intrinsics_layer, atol=1e-4, rtol=0)


def test_rigid_flow_after_preprocessing_plane():
    """A tilted plane, a general motion: the preprocessed flow equals the rigid flow from the preprocessed depth,
    the motion and the updated intrinsics (at 448x640 and at 1/4)."""
    H, W, K = 370, 1226, torch.tensor([[707.0912, 707.0912, 601.8873, 183.1104]], dtype=torch.float64)
    grid = pixel_grid(H, W, torch.float64)
    # plane n.X = d with n = (0.1, -0.2, 1): z = d / (n . ray)
    rays_dot = 0.1 * (grid[0] - K[0, 2]) / K[0, 0] - 0.2 * (grid[1] - K[0, 3]) / K[0, 1] + 1.0
    depth = (8.0 / rays_dot)[None]
    from cuvo.geometry import pose6_to_transform

    T = pose6_to_transform(torch.tensor([[0.1, -0.05, 0.8, 0.01, -0.02, 0.005]], dtype=torch.float64))
    flow, _ = rigid_flow(depth, T, K)
    s = PairSample(image0=None, image1=None, intrinsics=K[0], T_c0_c1=T[0], flow=flow[0].float(),
                   valid=torch.ones(H, W, dtype=torch.bool), depth0=depth[0].float())
    out = ToNetwork()(s)
    re_flow, _ = rigid_flow(out.depth0[None].double(), T, out.intrinsics[None])
    err = (interior(out.flow.double()) - interior(re_flow[0])).abs()
    assert float(err.max()) < 0.01
    small = flow_input(out.flow[None].double(), scale=1.0)[0]
    k4 = out.intrinsics.clone()
    k4[:2] /= 4
    k4[2:] = (k4[2:] + 0.5) / 4 - 0.5
    d4 = torch.nn.functional.interpolate(out.depth0[None, None].double(), size=(112, 160), mode="bilinear",
                                         align_corners=False)[0]
    flow4, _ = rigid_flow(d4, T, k4[None])
    assert float((interior(small) - 4 * interior(flow4[0])).abs().max()) < 0.05
