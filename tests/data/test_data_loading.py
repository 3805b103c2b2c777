"""Training loaders: per-(seed, epoch, rank, worker) seeds, shuffling, sharding, the decoded-image cache."""

import itertools
import os
import time

import numpy as np
import torch

from cuvo.data.images import DecodedCache, decode_image
from cuvo.data.loading import PinnablePairs, derive_seed, make_loader
from cuvo.data.preprocess import ToNetwork
from cuvo.data.sample import PairSample
from cuvo.data.tartanair import TartanAirPairs
from test_data_layouts import write_tartanair_traj


class Draws(torch.utils.data.Dataset):
    """Each item reports its index, the worker and a draw from torch's and numpy's global RNGs."""

    def __len__(self):
        return 8

    def __getitem__(self, k):
        info = torch.utils.data.get_worker_info()
        return PairSample(image0=None, image1=None, intrinsics=torch.ones(4, dtype=torch.float64),
                          T_c0_c1=torch.eye(4, dtype=torch.float64), flow=torch.zeros(2, 4, 4),
                          meta={"k": k, "worker": info.id if info else 0, "torch": float(torch.rand(())),
                                "numpy": float(np.random.rand())})


def _run(loader):
    return [m for batch in loader for m in batch.meta]


def test_derive_seed_distinct_and_reproducible():
    combos = list(itertools.product(range(3), range(3), range(2), range(3)))
    seeds = {derive_seed(*c) for c in combos}
    assert len(seeds) == len(combos)
    assert derive_seed(1, 2, 0, 1) == derive_seed(1, 2, 0, 1)
    assert derive_seed(0, 0, -1, -1) != derive_seed(0, 0, 0, 0)


def test_loader_seeds_per_worker_and_epoch():
    ds = Draws()
    runs = {e: _run(make_loader(ds, 2, seed=5, epoch=e, num_workers=2)) for e in (0, 1)}
    again = _run(make_loader(ds, 2, seed=5, epoch=0, num_workers=2))
    assert [m["k"] for m in again] == [m["k"] for m in runs[0]]  # same order
    assert [m["torch"] for m in again] == [m["torch"] for m in runs[0]]  # same draws
    assert [m["k"] for m in runs[0]] != [m["k"] for m in runs[1]]  # the order changes with the epoch
    assert sorted(m["k"] for m in runs[0]) == list(range(8))
    draws0 = {m["torch"] for m in runs[0]}
    assert len(draws0) == 8 and not draws0 & {m["torch"] for m in runs[1]}  # no stream repeats
    assert {m["worker"] for m in runs[0]} == {0, 1}
    # worker w of epoch e is seeded from derive_seed(seed, e, rank, w)
    first = {}
    for m in runs[0]:
        first.setdefault(m["worker"], m)
    for w, m in first.items():
        torch.manual_seed(derive_seed(5, 0, 0, w))
        assert m["torch"] == float(torch.rand(()))
        np.random.seed(derive_seed(5, 0, 0, w) % 2**32)
        assert m["numpy"] == float(np.random.rand())


def test_ranks_get_disjoint_shards_of_one_order():
    ds = Draws()
    shards = [[m["k"] for m in _run(make_loader(ds, 2, seed=1, epoch=3, rank=r, world_size=2, num_workers=0))]
              for r in (0, 1)]
    assert not set(shards[0]) & set(shards[1]) and sorted(shards[0] + shards[1]) == list(range(8))


def test_tartanair_loader_batches(tmp_path):
    write_tartanair_traj(tmp_path / "env" / "Easy" / "P000", n=5)
    ds = TartanAirPairs(tmp_path, load=("image", "flow"), transform=ToNetwork())
    loader = make_loader(ds, batch_size=2, seed=0, num_workers=2, drop_last=True)
    batches = list(loader)
    assert len(batches) == 2
    b = batches[0]
    assert isinstance(b, PinnablePairs) and isinstance(b, PairSample)
    assert b.image0.shape == (2, 3, 448, 640) and b.flow.shape == (2, 2, 448, 640)
    assert b.intrinsics_layer.shape == (2, 2, 112, 160) and b.T_c0_c1.dtype == torch.float64
    np.testing.assert_allclose(b.intrinsics[0].numpy(), [320, 320, 320, 224])


def test_decoded_cache(tmp_path):
    import cv2

    img = np.random.default_rng(0).integers(0, 256, (30, 40, 3), dtype=np.uint8)
    path = tmp_path / "a.png"
    cv2.imwrite(str(path), img)
    for cache in (DecodedCache(tmp_path / "cache"), DecodedCache()):
        first = cache.get(path)
        second = cache.get(path)
        assert cache.misses == 1 and cache.hits == 1
        np.testing.assert_array_equal(first, decode_image(path))
        np.testing.assert_array_equal(second, first)
    # a changed source is decoded again
    cache = DecodedCache(tmp_path / "cache")
    time.sleep(0.01)
    cv2.imwrite(str(path), img[::-1].copy())
    os.utime(path)
    np.testing.assert_array_equal(cache.get(path), decode_image(path))
    assert cache.misses == 1
