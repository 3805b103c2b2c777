"""`cuvo run --gt FILE` of an unknown format: the message names the CLI flag (--gt-format)."""

import cv2
import numpy as np
import pytest

from cuvo.data import folder
from cuvo.errors import UserError


def test_unknown_ground_truth_format_names_the_cli_flag(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(2):
        cv2.imwrite(str(frames / f"{i:06d}.png"), np.full((24, 32), 40 * i, np.uint8))
    gt = tmp_path / "gt.txt"
    gt.write_text("1 2 3 4 5\n1 2 3 4 5\n")  # 5 values: no known layout
    with pytest.raises(UserError) as info:
        folder.open_sequence(frames, camera="30,30,16,12", fps=10, ground_truth=gt)
    msg = str(info.value)
    assert "--gt-format" in msg and "ground_truth_format" not in msg and str(gt) in msg
