"""EPE and KITTI Fl-all, checked against the KITTI 2015 devkit's figures on its own sample."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cuvo.data.flow_io import read_kitti_flow
from cuvo.errors import UserError
from cuvo.models.flow import endpoint_error, flow_metrics, kitti_fl_all


def test_kitti_devkit_sample_figures(shared_dir):
    folder = shared_dir / "data" / "kitti_flow_devkit_sample"
    gt, valid = read_kitti_flow(folder / "flow_gt.png")
    estimate, _ = read_kitti_flow(folder / "flow_est.png")
    metrics = flow_metrics(estimate, gt, valid)
    assert metrics["n_valid"] == 111326
    assert metrics["fl_all"] == pytest.approx(20.6879, abs=5e-5)
    assert metrics["epe"] == pytest.approx(12.2007, abs=5e-5)
    assert metrics["outlier_3px"] == pytest.approx(28.6052, abs=5e-5)  # tau = 3 px only
    assert kitti_fl_all(torch.from_numpy(estimate), torch.from_numpy(gt), torch.from_numpy(valid)) == metrics["fl_all"]


def test_outlier_needs_both_thresholds():
    gt = np.zeros((2, 1, 4), np.float32)
    gt[0] = [0.0, 100.0, 100.0, 10.0]
    pred = gt.copy()
    pred[0] += [3.5, 4.0, 6.0, 2.9]  # EPE 3.5 (>3, >5% of 0), 4 (<5 of 100), 6 (>5 of 100), 2.9 (<3)
    assert kitti_fl_all(pred, gt) == pytest.approx(50.0)
    assert endpoint_error(pred, gt) == pytest.approx((3.5 + 4 + 6 + 2.9) / 4)
    assert endpoint_error(pred, gt, valid=np.array([[1, 0, 0, 0]])) == pytest.approx(3.5)


def test_batched_tensors_and_errors():
    pred, gt = torch.zeros(3, 2, 5, 6), torch.ones(3, 2, 5, 6)
    assert endpoint_error(pred, gt) == pytest.approx(2**0.5)
    assert np.isnan(flow_metrics(pred, gt, valid=torch.zeros(3, 5, 6))["epe"])
    with pytest.raises(UserError, match=r"\(\.\.\.,2,H,W\)"):
        endpoint_error(torch.zeros(3, 5, 6), torch.zeros(3, 5, 6))
    with pytest.raises(UserError, match="differ in shape"):
        endpoint_error(pred, gt[:, :, :4])
