"""Fixtures of the API tests: a small CUVO (the runner's code paths at a fraction of the cost) and frames."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

SIZE = (288, 544)
"""The smallest network input the full pose network takes (pose input 72x136)."""
K = (300.0, 300.0, 279.5, 149.5)
"""Intrinsics of the 300x560 test frames."""


def small_cuvo(variant: str = "full", seed: int = 0):
    from cuvo.models.cuvo import CUVO, CUVOConfig
    from cuvo.models.flow import SEARAFT, SEARAFTConfig
    from cuvo.models.pose.config import PoseNetConfig

    with torch.random.fork_rng():
        torch.manual_seed(seed)
        flow = SEARAFT(SEARAFTConfig(name="tiny", blocks_per_stage=(1, 1, 1), initial_dim=16, block_dims=(16, 24, 32),
                                     dim=32, radius=2, iters=2))
        pose = PoseNetConfig.for_variant(variant, width_multiplier=0.25, context_channels=32,
                                          decoder_channels=(32, 32, 16, 16, 8))
        model = CUVO(CUVOConfig(variant=variant, pose=pose, flow_iters=1), flow_net=flow)
    return model.eval()


def zoom_frames(count: int = 4) -> list[np.ndarray]:
    """`count` (300,560,3) uint8 frames of a textured plane the camera moves towards."""
    rng = np.random.default_rng(0)
    texture = cv2.resize(rng.integers(0, 255, (60, 112, 3), dtype=np.uint8), (1120, 600), interpolation=cv2.INTER_CUBIC)
    frames = []
    for k in range(count):
        s = 1.0 + 0.03 * k
        crop = texture[int(300 - 150 / s):int(300 + 150 / s), int(560 - 280 / s):int(560 + 280 / s)]
        frames.append(cv2.resize(crop, (560, 300), interpolation=cv2.INTER_LINEAR))
    return frames


@pytest.fixture(scope="session")
def model():
    return small_cuvo()


@pytest.fixture(scope="session")
def frames():
    return zoom_frames()


@pytest.fixture
def frame_folder(tmp_path, frames):
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, frame in enumerate(frames):
        cv2.imwrite(str(folder / f"{k:06d}.png"), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    return folder


@pytest.fixture(scope="session")
def intrinsics():
    return K


@pytest.fixture(scope="session")
def size():
    return SIZE


@pytest.fixture
def vo(model):
    import cuvo

    return cuvo.VO(model, size=SIZE)
