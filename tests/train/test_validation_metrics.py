"""Held-out pair metrics on hand-made predictions whose errors are known."""

import math

import torch

from cuvo.train.validation import evaluate_pairs


def _encoding(tx, ty, tz, rz=0.0):
    return torch.tensor([tx, ty, tz, 0.0, 0.0, rz], dtype=torch.float32)


def test_direction_errors_and_flipped_fraction():
    targets = torch.stack([_encoding(1, 0, 0), _encoding(1, 0, 0), _encoding(0, 1, 0), _encoding(0, 0, 1)])
    preds = torch.stack([
        _encoding(1, 0, 0),                 # exact
        _encoding(-2, 0, 0),                # reversed: 180 degrees, flipped
        _encoding(1, 1, 0),                 # 45 degrees
        _encoding(0, math.sin(0.1), -math.cos(0.1)),  # 180 - 5.73 degrees, flipped
    ])
    out = evaluate_pairs(lambda batch: preds, [{"target": targets}])
    expected = torch.tensor([0.0, 180.0, 45.0, 180.0 - math.degrees(0.1)])
    assert out["pairs"] == 4
    assert abs(out["trans_dir_err_deg"] - float(expected.mean())) < 1e-3
    assert out["trans_flipped_fraction"] == 0.5
    assert out["rot_err_deg"] < 1e-3


def test_sequence_flipped_fraction_counts_backward_steps():
    from cuvo.train.validation import HeldOutSequence, evaluate_sequences

    T_w_c = torch.eye(4, dtype=torch.float64).repeat(3, 1, 1)
    T_w_c[1, 0, 3], T_w_c[2, 0, 3] = 1.0, 2.0
    targets = [_encoding(1, 0, 0), _encoding(1, 0, 0)]
    seq = HeldOutSequence(name="line", pairs=[{"target": t} for t in targets], T_w_c=T_w_c)
    preds = torch.stack([_encoding(1, 0, 0), _encoding(-1, 0.1, 0)])
    out = evaluate_sequences(lambda batch: preds, [seq], batch_size=2)  # both pairs in one batch
    assert out["seq_trans_flipped_fraction"] == 0.5
    assert out["ate"] > 0.1  # the backward step costs the trajectory twice its length before alignment
