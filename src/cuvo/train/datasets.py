"""Datasets of the training configs (`data.train`, `data.val`, `data.val_sequences`) and the views builder.

| `source` | what | stage |
|---|---|---|
| `synthetic_flow` | `cuvo.synthetic.FlowSampler`: flow-only pairs (ground-truth rigid flow of random scenes and motions) | 1 |
| `synthetic_sequences` | rendered synthetic sequences (`cuvo.synthetic.render_sequence`): images, flow, depth, poses | 1, 2 |
| `tartanair` | `cuvo.data.tartanair.TartanAirPairs` under `root` (or `CUVO_DATA_ROOT`), centre-cropped to the network size | 1, 2 |

`pairs` picks a deterministic subset (the paper's 27k / 90k / 270k); `options` are passed to the adapter /
generator (e.g. `environments`, `difficulties`, `random_crop` for TartanAir; `moving_objects`, `scene` for the
synthetic sequences).
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np
import torch
from torch.utils.data import Dataset

from cuvo.errors import UserError
from cuvo.train.config import AugmentConfig, DataSplitConfig, ConfigError
from cuvo.train.data import Subset
from cuvo.train.validation import HeldOutSequence


TRAIN_IMAGE_DTYPE = torch.uint8
"""Training pairs carry their images as decoded bytes through resizing and augmentation (OpenCV's uint8
warps are about twice as fast as float ones, docs/augmentation.md; the batches are 4x smaller) and become
float32 on the training device (`Stage2Task.predict`)."""


MIXED_STYLES = ("driving", "handheld")
"""The rendered motion styles that `motion: mixed` alternates (the real validation clips drive and are hand-held)."""


class SyntheticSequencePairs(Dataset):
    """Consecutive pairs (i, i+gap) of `count` rendered synthetic sequences (seeds `seed + k`), rendered on
    first use and kept in memory (rendering is deterministic, so every worker renders the same data).
    Images are float32, or uint8 with `image_dtype=torch.uint8` (what the stage-2 training loader uses).

    `motion="mixed"` alternates the styles of `MIXED_STYLES` over the sequences (k = 0, 1, ...), and the
    option `focal_range=(lo, hi)` gives sequence k its own focal length fx = fy = (W/2) * exp(U(log lo, log hi))
    drawn from (seed + k) (see `cuvo.synthetic.flow_sampler`: real frames after the paper's crop reach 2.67);
    the other options are `SynthConfig` fields."""

    def __init__(self, count: int, frames: int, size: tuple[int, int], seed: int = 0, motion: str = "default",
                 gap: int = 1, load_images: bool = True, image_dtype: torch.dtype = torch.float32, **options):
        if count < 1 or frames < gap + 1:
            raise UserError(f"synthetic_sequences needs at least one sequence of more than {gap} frames")
        self.count, self.frames, self.size, self.seed, self.gap = int(count), int(frames), tuple(size), int(seed), gap
        self.motion = "handheld" if motion == "default" else motion
        from cuvo.synthetic.flow_sampler import check_focal_range

        try:
            self.focal_range = check_focal_range(options.pop("focal_range", None))
        except ValueError as exc:
            raise UserError(f"synthetic_sequences options: {exc}") from None
        self.options = options
        self.load_images = load_images
        self.image_dtype = image_dtype
        self._cache: dict[int, object] = {}
        self.pairs_per_sequence = self.frames - gap

    def sequence(self, k: int):
        if k not in self._cache:
            from cuvo.synthetic.world import SynthConfig, render_sequence

            H, W = self.size
            options = dict(self.options)
            if self.focal_range is not None:  # one camera per sequence, drawn from (seed + k)
                from cuvo.synthetic.flow_sampler import sample_intrinsics

                rng = np.random.default_rng(np.random.SeedSequence([self.seed + k, 1]))
                options["fx"] = options["fy"] = float(sample_intrinsics(rng, H, W, self.focal_range)[0])
            style = MIXED_STYLES[k % len(MIXED_STYLES)] if self.motion == "mixed" else self.motion
            cfg = SynthConfig(frames=self.frames, seed=self.seed + k, style=style, width=W, height=H, **options)
            self._cache[k] = render_sequence(cfg)
        return self._cache[k]

    def prerender(self) -> "SyntheticSequencePairs":
        """Render every sequence now (in the main process, so forked DataLoader workers share the result)."""
        for k in range(self.count):
            self.sequence(k)
        return self

    def __len__(self) -> int:
        return self.count * self.pairs_per_sequence

    def __getitem__(self, index: int):
        k, i = divmod(int(index), self.pairs_per_sequence)
        seq = self.sequence(k)
        if self.gap == 1:
            sample = seq.pair(i, self.image_dtype)
        else:  # gap > 1: motion from the poses, flow not available
            from cuvo.data.sample import PairSample

            T = np.linalg.inv(seq.T_w_c[i]) @ seq.T_w_c[i + self.gap]
            sample = PairSample(
                image0=seq.image_tensor(i, self.image_dtype), image1=seq.image_tensor(i + self.gap, self.image_dtype),
                intrinsics=torch.from_numpy(seq.intrinsics.copy()), T_c0_c1=torch.from_numpy(T),
                meta={"dataset": "synthetic", "sequence": f"seed{self.seed + k}", "indices": (i, i + self.gap)})
        if not self.load_images:
            sample = sample.replace(image0=None, image1=None)
        return sample

    def describe(self, index: int) -> str:
        k, i = divmod(int(index), self.pairs_per_sequence)
        return f"synthetic sequence seed {self.seed + k}, pair ({i}, {i + self.gap})"


class RandomTransformed(Dataset):
    """`base` whose samples get a random transform drawn from the per-sample generator of `KeyedViews`
    (`random_transform(sample, generator)`), e.g. TartanVO's random resize-crop."""

    def __init__(self, base: Dataset, transform):
        self.base = base
        self.transform = transform

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, index: int):
        return self.base[index]

    def random_transform(self, sample, generator: torch.Generator):
        return self.transform(sample, generator)

    def describe(self, index: int) -> str:
        from cuvo.train.data import describe_sample

        return describe_sample(self.base, index)


def select_sequences(root: str, split: DataSplitConfig, what: str) -> list[str] | None:
    """TartanAir trajectory names matching `split.sequences` (glob patterns; empty = all) and not
    `split.exclude`; None = all trajectories."""
    import fnmatch

    if not split.sequences and not split.exclude:
        return None
    from cuvo.data.tartanair import list_sequences

    names = list_sequences(root)
    keep = [n for n in names if not split.sequences or any(fnmatch.fnmatch(n.lower(), p.lower()) for p in split.sequences)]
    keep = [n for n in keep if not any(fnmatch.fnmatch(n.lower(), p.lower()) for p in split.exclude)]
    if not keep:
        raise ConfigError(f"{what}.sequences/exclude: no TartanAir trajectory under {root} matches "
                          f"{split.sequences or ['*']} minus {split.exclude} (found e.g. {names[:4]})")
    return keep


def _root(split: DataSplitConfig, what: str) -> str:
    root = split.root or os.environ.get("CUVO_DATA_ROOT")
    if not root:
        raise ConfigError(f"{what}.root: the {split.source} source needs a dataset root (set {what}.root or "
                          "CUVO_DATA_ROOT)")
    return root


class CameraEffectsTransform:
    """`(sample, generator) -> sample` with `CameraEffects` applied to its two images (dtype kept)."""

    def __init__(self, effects=None):
        from cuvo.augment.photometric import CameraEffects

        self.effects = effects or CameraEffects()

    def __call__(self, sample, generator: torch.Generator):
        image0, image1 = self.effects.apply(sample.image0, sample.image1, generator)
        dtype = sample.image0.dtype  # the effects round to whole grey levels, so uint8 stays exact
        return sample.replace(image0=image0.to(dtype), image1=image1.to(dtype))


class _Composed:
    def __init__(self, *transforms):
        self.transforms = transforms

    def __call__(self, sample, generator: torch.Generator):
        for transform in self.transforms:
            sample = transform(sample, generator)
        return sample


def build_pairs(split: DataSplitConfig, stage: int, what: str = "data.train") -> Dataset:
    """The Dataset of unbatched `PairSample`s for one split."""
    dataset = _build_pairs(split, stage, what)
    if not split.camera_effects:
        return dataset
    if stage != 2:
        raise ConfigError(f"{what}.camera_effects: photometric effects need images (stage 2)")
    effects = CameraEffectsTransform()
    if isinstance(dataset, RandomTransformed):
        return RandomTransformed(dataset.base, _Composed(dataset.transform, effects))
    return RandomTransformed(dataset, effects)


def _build_pairs(split: DataSplitConfig, stage: int, what: str) -> Dataset:
    options = dict(split.options)
    if split.source == "synthetic_flow":
        if stage != 1:
            raise ConfigError(f"{what}.source: synthetic_flow has no images; stage 2 needs synthetic_sequences or "
                              "tartanair")
        if split.pairs is None:
            raise ConfigError(f"{what}.pairs: the synthetic flow sampler needs a number of pairs")
        from cuvo.synthetic.flow_sampler import FlowSampler

        motion = "tartanair" if split.motion == "default" else split.motion
        return FlowSampler(size=tuple(split.size), length=int(split.pairs), seed=split.seed, motion=motion, **options)
    if split.source == "synthetic_sequences":
        per = split.sequence_length - split.frame_gap
        count = int(options.pop("sequences", 0)) or (
            -(-int(split.pairs) // per) if split.pairs else 1)
        ds = SyntheticSequencePairs(count, split.sequence_length, tuple(split.size), split.seed, split.motion,
                                    split.frame_gap, load_images=stage == 2, image_dtype=TRAIN_IMAGE_DTYPE,
                                    **options).prerender()
        if split.pairs is not None and split.pairs < len(ds):
            return Subset(ds, int(split.pairs), seed=split.seed)
        return ds
    if split.source == "tartanair":
        from cuvo.data.preprocess import RandomResizeCrop, ToNetwork
        from cuvo.data.tartanair import TartanAirPairs

        random_crop = bool(options.pop("random_crop", False))
        load = ("flow",) if stage == 1 else ("image",)
        if options.pop("depth", False):
            load = load + ("depth",)
        root = _root(split, what)
        ds = TartanAirPairs(root, trajectories=select_sequences(root, split, what), gaps=(split.frame_gap,),
                            load=load, size=split.pairs, subset_seed=split.seed,
                            transform=None if random_crop else ToNetwork(tuple(split.size)),
                            image_dtype=TRAIN_IMAGE_DTYPE, **options)
        if random_crop:  # drawn per sample from its seeded generator (see KeyedViews), so resume stays exact
            return RandomTransformed(ds, RandomResizeCrop(tuple(split.size)))
        return ds
    raise ConfigError(f"{what}.source: unknown source {split.source!r}")


def build_val_sequences(split: DataSplitConfig, count: int, prepare: Callable, stage: int) -> list[HeldOutSequence]:
    """Held-out sequences for ATE: prepared consecutive pairs + ground truth."""
    if split.source == "synthetic_flow":
        raise ConfigError("data.val_sequences.source: the flow sampler has no sequences; use synthetic_sequences")
    out = []
    if split.source == "synthetic_sequences":
        options = dict(split.options)
        ds = SyntheticSequencePairs(count, split.sequence_length, tuple(split.size), split.seed, split.motion, 1,
                                    load_images=stage == 2, **options)
        for k in range(count):
            seq = ds.sequence(k)
            pairs = [prepare(ds[k * ds.pairs_per_sequence + i]) for i in range(ds.pairs_per_sequence)]
            out.append(HeldOutSequence(f"synthetic_seed{split.seed + k}", pairs, torch.from_numpy(seq.T_w_c.copy())))
        return out
    if split.source == "tartanair":
        from cuvo.data.preprocess import ToNetwork
        from cuvo.data.tartanair import TartanAirPairs

        root = _root(split, "data.val_sequences")
        from cuvo.data.tartanair import list_sequences

        names = select_sequences(root, split, "data.val_sequences") or list_sequences(root)
        load = ("flow",) if stage == 1 else ("image",)
        for name in names[:count]:
            ds = TartanAirPairs(root, trajectories=[name], gaps=(1,), load=load, transform=ToNetwork(tuple(split.size)),
                                **dict(split.options))
            traj = ds.trajectories[0]
            pairs = [prepare(ds[i]) for i in range(len(ds))]
            out.append(HeldOutSequence(traj.id.replace("/", "_"), pairs, torch.from_numpy(np.array(traj.poses))))
        return out
    raise ConfigError(f"data.val_sequences.source: unknown source {split.source!r}")


class ViewsBuilder:
    """`(sample, generator) -> [original, augmented views...]` for an `AugmentConfig` (picklable for workers).

    `resize_to` (H, W): resize the sample first (stage 1 with `augment.resolution="pose"`: the flow-level
    transforms then run on the pose-network resolution); a preprocessed K^c layer of that size is kept.
    """

    def __init__(self, cfg: AugmentConfig, resize_to: tuple[int, int] | None = None):
        from cuvo.augment import Strategy

        options = {"reversal_mode": cfg.reversal_mode}
        if cfg.rotation_angles:
            options["rotation_angles"] = list(cfg.rotation_angles)
        self.strategy = Strategy(cfg.strategy, **options)
        self.resize_to = tuple(resize_to) if resize_to else None

    def __call__(self, sample, generator: torch.Generator):
        if self.resize_to is not None and tuple(sample.size) != self.resize_to:
            from cuvo.data.preprocess import resize_sample

            layer = sample.intrinsics_layer
            sample = resize_sample(sample, size=self.resize_to)
            if layer is not None and tuple(layer.shape[-2:]) == self.resize_to:
                sample = sample.replace(intrinsics_layer=layer)
        return self.strategy.views(sample, generator)


def make_views_fn(cfg: AugmentConfig, resize_to: tuple[int, int] | None = None) -> ViewsBuilder | None:
    """The views builder of `cfg` (None for strategy "none")."""
    if cfg.strategy == "none":
        return None
    return ViewsBuilder(cfg, resize_to)
