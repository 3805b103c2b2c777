"""The network encoding (docs/design.md §2.1) and rigid-flow geometry."""

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuvo.geometry import pose6_to_transform, rigid_flow, warp_backward, backproject, project
from cuvo.models.pose.encoding import POSE_STD, encoding_to_motion, motion_to_encoding


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=6, max_size=6))
def test_encoding_round_trip(values):
    pose = torch.tensor(values, dtype=torch.float64).unsqueeze(0)
    T = encoding_to_motion(pose)
    assert torch.allclose(motion_to_encoding(T), pose, atol=1e-9)


def test_encoding_axes_and_scale():
    # OpenCV forward motion 0.13 m (+z) is NED +x, i.e. encoding [1, 0, 0, ...]
    T = torch.eye(4, dtype=torch.float64).unsqueeze(0)
    T[0, 2, 3] = 0.13
    assert torch.allclose(motion_to_encoding(T), torch.tensor([[1.0, 0, 0, 0, 0, 0]], dtype=torch.float64))
    # a rotation of 0.013 rad about OpenCV +y (yaw right) is NED +z: encoding rz = 1
    T = pose6_to_transform(torch.tensor([[0, 0, 0, 0, 0.013, 0]], dtype=torch.float64))
    assert torch.allclose(motion_to_encoding(T), torch.tensor([[0, 0, 0, 0, 0, 1.0]], dtype=torch.float64))
    assert POSE_STD.tolist() == [0.13, 0.13, 0.13, 0.013, 0.013, 0.013]


def test_rigid_flow_matches_point_projection():
    g = torch.Generator().manual_seed(0)
    depth = 2 + 3 * torch.rand(1, 6, 8, generator=g, dtype=torch.float64)
    K = torch.tensor([[50.0, 55.0, 3.5, 2.5]], dtype=torch.float64)
    T_c0_c1 = pose6_to_transform(torch.tensor([[0.1, -0.05, 0.3, 0.02, -0.03, 0.01]], dtype=torch.float64))
    flow, ok = rigid_flow(depth, T_c0_c1, K)
    assert ok.all()
    # pixel (u=5, v=4): back-project, move into camera 1 explicitly, project
    X0 = backproject(depth, K)[0, 4, 5]
    X1 = torch.linalg.inv(T_c0_c1[0]) @ torch.cat([X0, torch.ones(1, dtype=torch.float64)])
    uv1, _ = project(X1[:3].view(1, 1, 3), K)
    assert torch.allclose(flow[0, :, 4, 5], uv1[0, 0] - torch.tensor([5.0, 4.0], dtype=torch.float64), atol=1e-12)


def test_forward_motion_expands_flow():
    depth = torch.full((1, 9, 9), 4.0, dtype=torch.float64)
    K = torch.tensor([[10.0, 10.0, 4.0, 4.0]], dtype=torch.float64)
    T = torch.eye(4, dtype=torch.float64).unsqueeze(0)
    T[0, 2, 3] = 1.0  # forward (+z): points move away from the centre
    flow, _ = rigid_flow(depth, T, K)
    assert flow[0, 0, 4, 8] > 0 and flow[0, 0, 4, 0] < 0 and flow[0, 1, 8, 4] > 0
    assert flow[0, :, 4, 4].abs().max() < 1e-12


def test_warp_backward_integer_shift():
    image1 = torch.arange(2 * 5 * 7, dtype=torch.float32).view(1, 2, 5, 7)
    flow = torch.zeros(1, 2, 5, 7)
    flow[:, 0] = 2.0
    flow[:, 1] = 1.0
    out = warp_backward(image1, flow)
    assert torch.equal(out[0, :, :4, :5], image1[0, :, 1:, 2:])
