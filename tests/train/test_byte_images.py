"""Stage-2 training pairs carry uint8 images through resizing and augmentation and become float32 on the
device: the bytes are the float images' values exactly, resizing rounds to the nearest byte, and the model
sees the same numbers either way."""

from pathlib import Path

import numpy as np
import torch

from cuvo.augment import MirrorParams, ReversalParams, apply_mirror, apply_reversal
from cuvo.data.images import image_to_tensor
from cuvo.data.preprocess import resize_sample, to_network
from cuvo.data.sample import PairSample
from cuvo.train.config import load_config
from cuvo.train.datasets import SyntheticSequencePairs, build_pairs, make_views_fn
from cuvo.train.inputs import stage2_inputs
from cuvo.train.stage2 import Stage2Task

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _pair(dtype) -> PairSample:
    g = torch.Generator().manual_seed(3)
    img = torch.randint(0, 256, (2, 3, 60, 90), generator=g, dtype=torch.uint8)
    return PairSample(image0=img[0].to(dtype), image1=img[1].to(dtype),
                      intrinsics=torch.tensor([80.0, 80.0, 44.5, 29.5], dtype=torch.float64),
                      T_c0_c1=torch.eye(4, dtype=torch.float64))


def test_image_to_tensor_bytes_equal_the_floats():
    image = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    as_bytes, as_float = image_to_tensor(image, torch.uint8), image_to_tensor(image)
    assert as_bytes.dtype == torch.uint8 and as_float.dtype == torch.float32
    assert torch.equal(as_bytes.float(), as_float) and as_bytes.is_contiguous()


def test_resizing_bytes_rounds_the_float_result():
    s8, sf = _pair(torch.uint8), _pair(torch.float32)
    for resize in (lambda s: resize_sample(s, size=(45, 61)), lambda s: to_network(s, (48, 64))):
        r8, rf = resize(s8), resize(sf)
        assert r8.image0.dtype == torch.uint8
        # round-to-nearest, not truncation: within half a grey level of the float resize
        assert float((r8.image0.float() - rf.image0).abs().max()) <= 0.5 + 1e-4
        assert torch.equal(r8.intrinsics, rf.intrinsics)


def test_stage2_inputs_keep_bytes_and_round_after_a_resize():
    s8, sf = _pair(torch.uint8), _pair(torch.float32)
    same8, samef = stage2_inputs(s8), stage2_inputs(sf)
    assert same8["image0"].dtype == torch.uint8 and samef["image0"].dtype == torch.float32
    assert torch.equal(same8["image0"].float(), samef["image0"])
    small8, smallf = stage2_inputs(s8, (30, 45)), stage2_inputs(sf, (30, 45))
    assert small8["image1"].dtype == torch.uint8
    assert torch.equal(small8["image1"], smallf["image1"].round().to(torch.uint8))
    assert torch.equal(small8["intrinsics"], smallf["intrinsics"])


def test_training_pairs_are_bytes_through_the_views_and_the_model_sees_the_same_numbers():
    cfg = load_config(CONFIGS / "smoke" / "stage2.yaml", ["data.train.size=[112,160]", "model.cuvo.image_size=[112,160]",
                                                           "augment.strategy=full"])
    task = Stage2Task(cfg)
    pairs = build_pairs(cfg.data.train, stage=2)
    floats = SyntheticSequencePairs(1, cfg.data.train.sequence_length, (112, 160), cfg.data.train.seed,
                                    cfg.data.train.motion)
    sample8, samplef = pairs[0], floats[0]
    assert sample8.image0.dtype == torch.uint8
    assert torch.equal(sample8.image0.float(), samplef.image0) and torch.equal(sample8.image1.float(), samplef.image1)
    # exact transforms keep bytes exactly; every view of the full strategy stays uint8
    for t in (lambda s: apply_mirror(s, MirrorParams("horizontal")), lambda s: apply_reversal(s, ReversalParams("exact"))):
        assert torch.equal(t(sample8).image0.float(), t(samplef).image0)
    views = make_views_fn(cfg.augment)(sample8, torch.Generator().manual_seed(0))
    assert len(views) == 4 and all(v.image0.dtype == torch.uint8 == v.image1.dtype for v in views)
    torch.manual_seed(0)
    model = task.build_model().eval()
    batch8 = {k: v[None] for k, v in task.prepare(sample8).items()}
    batchf = {k: v[None] for k, v in task.prepare(samplef).items()}
    assert batch8["image0"].dtype == torch.uint8
    with torch.no_grad():
        assert torch.equal(task.predict(model, batch8), task.predict(model, batchf))
