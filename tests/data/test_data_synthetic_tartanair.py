"""The synthetic generator's TartanAir output reads through the TartanAir adapter unchanged, and after
preprocessing (448x640, then 1/4) the rigid flow from depth, motion and the updated intrinsics matches the
preprocessed flow."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from cuvo.data.preprocess import RandomResizeCrop, pose_network_input, to_network
from cuvo.synthetic import SynthConfig, generate_sequence, render_sequence
from cuvo.data.tartanair import TartanAirPairs, open_sequence
from cuvo.geometry import in_view, rigid_flow
from cuvo.models.pose.inputs import FLOW_SCALE


@pytest.fixture(scope="module", params=[(640, 480), (320, 240)], ids=["640x480", "320x240"])
def synthetic(request, tmp_path_factory):
    width, height = request.param
    config = SynthConfig(frames=4, seed=11, width=width, height=height, style="driving", moving_objects=2)
    root = tmp_path_factory.mktemp("synth")
    generate_sequence(root / "synthworld" / "Easy" / "P000", config)
    return root, render_sequence(config)


def test_adapter_returns_the_generator_data_exactly(synthetic):
    root, mem = synthetic
    pairs = TartanAirPairs(root, load=("image", "flow", "depth"))
    assert len(pairs) == len(mem) - 1
    for k in range(len(pairs)):
        s = pairs[k]
        assert s.meta["indices"] == (k, k + 1)
        np.testing.assert_array_equal(s.flow.numpy(), mem.flows[k].transpose(2, 0, 1))
        np.testing.assert_array_equal(s.valid.numpy(), (mem.masks[k] & 127) == 0)
        np.testing.assert_array_equal(s.dynamic.numpy(), (mem.masks[k] & 128) != 0)
        np.testing.assert_array_equal(s.image0.numpy(), mem.images[k].transpose(2, 0, 1).astype(np.float32))
        np.testing.assert_array_equal(s.depth1.numpy(), mem.depths[k + 1])
        np.testing.assert_allclose(s.T_c0_c1.numpy(), mem.motions[k], atol=1e-9)
        np.testing.assert_allclose(s.intrinsics.numpy(), mem.intrinsics)  # from the sequence's camera.yaml
    assert pairs[0].dynamic.any()  # the moving objects are flagged, not dropped
    seq = open_sequence(root, "synthworld/Easy/P000")
    np.testing.assert_allclose(seq.motion(0, 2), np.linalg.inv(mem.T_w_c[0]) @ mem.T_w_c[2], atol=1e-9)


def _static(s):
    return s.valid & ~s.dynamic


def _smooth(s):
    """Static pixels inside smooth surfaces (3x3 depth range < 2 %, 3x3 all static): bilinear resampling of flow
    and depth agrees there; at depth edges it legitimately mixes surfaces."""
    d = s.depth0[None, None]
    spread = (F.max_pool2d(d, 3, 1, 1) + F.max_pool2d(-d, 3, 1, 1))[0, 0] / s.depth0
    static = -F.max_pool2d(-(_static(s).float()[None, None]), 3, 1, 1)[0, 0] > 0.5
    return (spread < 0.02) & static


def _rigid_error(s, depth, intrinsics, flow):
    re, in_front = rigid_flow(depth[None].double(), s.T_c0_c1[None], intrinsics[None])
    return (flow.double() - re[0]).norm(dim=0), in_front[0]


def test_rigid_flow_matches_after_preprocessing(synthetic):
    root, mem = synthetic
    pairs = TartanAirPairs(root, load=("flow", "depth"))
    s = pairs[1]
    # at the original size the generator's flow is the rigid flow on static pixels
    err, _ = _rigid_error(s, s.depth0, s.intrinsics, s.flow)
    assert float(err[_static(s)].max()) < 1e-3
    # flow network input: 448x640 (320x240 is first upscaled to 640x480, as TartanVO's CropCenter does)
    out = to_network(s)
    assert out.size == (448, 640)
    err, front = _rigid_error(out, out.depth0, out.intrinsics, out.flow)
    mask = _static(out) & front
    assert mask.float().mean() > 0.5
    # (a half-pixel error in the principal point would show as ~0.05 px here: the flow expands by ~10 %)
    if mem.images.shape[1:3] == (480, 640):  # a pure crop: exact (measured max 5e-6 px)
        assert float(err[mask].max()) < 1e-4
    else:  # bilinear upscaling of flow and depth: close inside surfaces (measured median 7e-4, 99 % 8e-3 px)
        smooth = _smooth(out) & front
        assert float(err[mask].median()) < 5e-3 and float(err[smooth].quantile(0.99)) < 0.03
    # pose network input at 1/4: flow x 0.05 (full-resolution pixels); the rigid flow at 1/4 with the 1/4
    # intrinsics (fx/4, (cx + 0.5)/4 - 0.5) is in 1/4 pixels, so x 4
    x = pose_network_input(out)
    flow4 = x[:2].double() / FLOW_SCALE
    k4 = out.intrinsics.clone()
    k4[:2] = k4[:2] / 4
    k4[2:] = (k4[2:] + 0.5) / 4 - 0.5
    depth4 = F.interpolate(out.depth0[None, None], size=(112, 160), mode="bilinear", align_corners=False)[0, 0]
    err4, front4 = _rigid_error(out, depth4, k4, flow4 / 4)
    valid4 = -F.max_pool2d(-(_static(out).float()[None, None]), 4)[0, 0] > 0.5  # all 16 pixels static
    mask4 = valid4 & front4
    assert mask4.float().mean() > 0.4
    # measured: median 3e-4 / 1e-3 px, 95 % 3e-3 / 1e-2 px (full-resolution pixels)
    assert float((4 * err4[mask4]).median()) < 5e-3 and float((4 * err4[mask4]).quantile(0.95)) < 0.05


def test_random_resize_crop_keeps_rigid_flow(synthetic):
    root, _ = synthetic
    s = TartanAirPairs(root, load=("flow", "depth"))[0]
    out = RandomResizeCrop()(s, torch.Generator().manual_seed(4))
    err, front = _rigid_error(out, out.depth0, out.intrinsics, out.flow)
    mask = _static(out) & front & in_view(out.flow[None])[0]
    smooth = _smooth(out) & mask
    assert float(err[mask].median()) < 5e-3 and float(err[smooth].quantile(0.99)) < 0.03  # measured 8e-4, 1e-2


@pytest.mark.parametrize("layout", ["kitti", "tum"])
def test_generator_kitti_and_tum_layouts(tmp_path, layout):
    from cuvo.data import kitti, tum

    config = SynthConfig(frames=3, seed=5, width=64, height=48, style="handheld")
    generate_sequence(tmp_path, config, layout=layout)
    mem = render_sequence(config)
    seq = kitti.open_sequence(tmp_path, "00", camera="image_2") if layout == "kitti" else tum.open_sequence(tmp_path)
    np.testing.assert_allclose(seq.intrinsics, mem.intrinsics)
    atol = 1e-5 if layout == "kitti" else 1e-6  # KITTI's text keeps ~7 digits
    for i in range(2):
        np.testing.assert_allclose(seq.motion(i, i + 1), mem.motions[i], atol=atol)
    np.testing.assert_array_equal(seq.image(1), mem.images[1])
