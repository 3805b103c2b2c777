"""`all_finite`, the fast finiteness check of the training inputs: exact, including a sum that overflows."""

import torch

from cuvo.train.inputs import all_finite


def test_all_finite_is_exact():
    x = torch.rand(3, 20, 30) * 255
    assert all_finite(x)
    for bad in (float("nan"), float("inf"), -float("inf")):
        y = x.clone()
        y[1, 7, 11] = bad
        assert not all_finite(y)
    both = x.clone()
    both[0, 0, 0], both[2, 3, 4] = float("inf"), -float("inf")  # sums to NaN
    assert not all_finite(both)
    huge = torch.full((4,), 3e38)  # finite values whose float32 sum overflows: the exact check decides
    assert torch.isinf(huge.sum()) and all_finite(huge)
