"""Shared test fixtures: where `../shared` lives (read-only data and reference vectors)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CUVO_SHARED", REPO_ROOT.parent / "shared"))


REQUIRE_SHARED = os.environ.get("CUVO_REQUIRE_SHARED") == "1"
"""Set by `.ci/run`: a missing `../shared` fails the tests that read it instead of skipping them."""


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The read-only `../shared` folder (real data, reference vectors, the paper's text); the one way a test
    reaches it. Tests never write into it. Without it those tests skip, or fail under CUVO_REQUIRE_SHARED=1."""
    if not SHARED.is_dir():
        reason = f"needs ../shared (real data and reference vectors): {SHARED} not found; set CUVO_SHARED"
        if REQUIRE_SHARED:
            pytest.fail(reason + " (CUVO_REQUIRE_SHARED=1)", pytrace=False)
        pytest.skip(reason)
    return SHARED


@pytest.fixture(scope="session")
def shared_data(shared_dir) -> Path:
    """`../shared/data`: the small real data (KITTI clips, peers' trajectories and numbers, flow ground truth)."""
    return shared_dir / "data"


@pytest.fixture(scope="session")
def evo_testdata(shared_data) -> Path:
    """evo's test trajectories and the metrics evo 1.38.1 printed for them."""
    return shared_data / "evo_testdata"


@pytest.fixture(scope="session")
def kitti_clip(shared_data) -> Path:
    """The real KITTI odometry 06 clip (51 frames of image_2, poses.txt, calib.txt)."""
    return shared_data / "kitti_odom_06_clip"


def pytest_configure(config):
    # `make test` runs two xdist workers on a 2-core machine: one intra-op thread each avoids OpenMP
    # oversubscription (2 threads per worker were 3-5x slower here).
    if os.environ.get("PYTEST_XDIST_WORKER"):
        import torch

        torch.set_num_threads(1)


@pytest.fixture
def one_thread():
    """One torch intra-op thread for the test, restored afterwards (OpenMP barriers cost up to 10x when two
    test processes share 2 cores)."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def tiny_cuvo():
    """`make(variant="full", flow_iters=2, seed=0) -> CUVO`: a CUVO with a small SEA-RAFT (its ConvNeXt gates
    opened, so the refinement reaches the outputs) and a thin decoder: the same code paths at a fraction of
    the cost, in eval mode."""
    import torch

    from cuvo.models import CUVO, CUVOConfig, PoseNetConfig
    from cuvo.models.flow import SEARAFT, SEARAFTConfig

    def make(variant: str = "full", flow_iters: int = 2, seed: int = 0) -> CUVO:
        torch.manual_seed(seed)
        flow = SEARAFT(SEARAFTConfig(name="tiny", blocks_per_stage=(1, 1, 1), initial_dim=16,
                                     block_dims=(16, 24, 32), dim=32, radius=2, iters=2))
        with torch.no_grad():
            for block in flow.update_block.refine:
                block.gamma.fill_(0.1)
        pose = PoseNetConfig.for_variant(variant, context_channels=32, decoder_channels=(32, 32, 16, 16, 8))
        return CUVO(CUVOConfig(variant=variant, pose=pose, flow_iters=flow_iters), flow_net=flow).eval()

    return make


class TartanVOIntrinsicsLayer:
    """The test oracle of K^c: TartanVO's construction step by step on full-size maps (numpy-like float32 layer
    at the original size, torch bilinear with `align_corners=False` = cv2 `INTER_LINEAR`, crop, 1/downscale),
    against which `cuvo.models.pose.inputs.transformed_intrinsics_layer` is checked."""

    @staticmethod
    def full_size(width: int, height: int, fx: float, fy: float, cx: float, cy: float):
        """(2,H,W) `[(u - cx + 0.5)/fx, (v - cy + 0.5)/fy]` float32."""
        import torch

        u = torch.arange(width, dtype=torch.float64)
        v = torch.arange(height, dtype=torch.float64)
        k_x = ((u - cx + 0.5) / fx).view(1, width).expand(height, width)
        k_y = ((v - cy + 0.5) / fy).view(height, 1).expand(height, width)
        return torch.stack([k_x, k_y]).to(torch.float32)

    @staticmethod
    def resize(layer, size):
        import torch.nn.functional as F

        return F.interpolate(layer[None], size=size, mode="bilinear", align_corners=False, antialias=False)[0]

    def center_crop(self, width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                    crop=(448, 640), downscale: int = 4):
        """TartanVO's `CropCenter` (upscaled first when smaller) and `DownscaleFlow` of the layer."""
        from cuvo.models.pose.inputs import center_crop_size

        layer = self.full_size(width, height, fx, fy, cx, cy)
        new_h, new_w, top, left = center_crop_size(height, width, crop)
        if (new_h, new_w) != (height, width):
            layer = self.resize(layer, (new_h, new_w))
        layer = layer[:, top:top + crop[0], left:left + crop[1]]
        return self.resize(layer, (round(crop[0] / downscale), round(crop[1] / downscale)))


@pytest.fixture(scope="session")
def kc_reference():
    """The step-by-step K^c construction (`TartanVOIntrinsicsLayer`)."""
    return TartanVOIntrinsicsLayer()
