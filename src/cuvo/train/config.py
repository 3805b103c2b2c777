"""Training configuration: dataclasses with a docstring per field, loaded from plain YAML.

    cfg = load_config("configs/stage1.yaml", ["trainer.batch_size=32", "optim.lr=3e-4"])
    save_config(cfg, run_dir / "config.yaml")

A YAML file holds a (partial) `TrainConfig` tree; missing fields take the defaults below. A file may start from
other files with `extends: <path or list of paths>` (relative to the file; the later and the file itself
win, key by key) — the presets in `configs/` use this. Overrides `key=value` use dotted keys and YAML values
(`trainer.epochs=3`, `optim.milestones=[2,4]`, `augment.strategy=full`). An unknown key or a value of the
wrong type raises `ConfigError` naming the key and the file. The saved config (`save_config`, written into
every run folder and checkpoint) is fully resolved plain YAML with `schema_version`, no `extends`, no Python
objects; loading it again gives the same config.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from cuvo.augment.strategies import STRATEGY_NAMES, STRATEGY_TRANSFORMS, TRANSFORM_NAMES
from cuvo.errors import UserError
from cuvo.models.cuvo import CUVOConfig
from cuvo.models.pose.config import PoseNetConfig
from cuvo.schema import (
    ConfigError,
    commented_yaml,
    field_docs,
    from_dict,
    merge,
    resolve_dotted_key,
    set_dotted,
    to_dict,
)
from cuvo.train.checkpoint import atomic_write_text

SCHEMA_VERSION = 1
"""Version of the config schema; files with another version are refused with a clear message."""

DATA_SOURCES = ("synthetic_flow", "synthetic_sequences", "tartanair")


@dataclass
class DataSplitConfig:
    """One split of the training data (train, or held-out validation)."""

    source: Literal["synthetic_flow", "synthetic_sequences", "tartanair"] = "synthetic_flow"
    """Where pairs come from: "synthetic_flow" (stage 1: ground-truth flow from the synthetic flow sampler),
    "synthetic_sequences" (rendered synthetic image sequences, with flow; stage 2 or stage 1), "tartanair"
    (TartanAir training layout under `root`)."""
    root: str | None = None
    """Dataset root folder (null = the CUVO_DATA_ROOT environment variable); unused for synthetic sources."""
    sequences: list[str] = field(default_factory=list)
    """Sequence names or glob patterns to use (empty = all); TartanAir: "ENV/Easy|Hard/P###", e.g.
    "abandonedfactory/Easy/P000" or "*/Hard/*"."""
    exclude: list[str] = field(default_factory=list)
    """Sequence names or glob patterns to leave out (e.g. the held-out trajectories of `data.val`)."""
    pairs: int | None = None
    """Number of pairs to use (the paper's 27000 / 90000 / 270000); the first `pairs` of a fixed seeded
    shuffle of all pairs. null = all (synthetic_flow: required)."""
    size: tuple[int, int] = (448, 640)
    """(H, W) of the generated flow / images. 448x640 is the network size; a smaller size is declared as a
    downscaled 448x640 camera (see docs/training.md: flow and intrinsics are rescaled to the network size)."""
    seed: int = 0
    """Seed of the synthetic generator (the held-out split must use another seed than the training split)."""
    motion: str = "default"
    """Motion profile of the synthetic generator: synthetic_flow "tartanair" | "kitti" | "driving" | "highway"
    | "handheld" | "mixed" (default tartanair), synthetic_sequences "handheld" | "driving" | "rotation" |
    "hover" | "mixed" (default handheld)."""
    sequence_length: int = 8
    """synthetic_sequences: frames per generated sequence."""
    frame_gap: int = 1
    """Pairs (i, i + gap) of consecutive frames."""
    camera_effects: bool = False
    """Image sources (stage 2): real-camera photometric effects on each pair (grayscale, vignetting, exposure
    and gamma drift, blur, sensor noise; `cuvo.augment.photometric`), drawn from the sample's seeded
    generator. Pixels do not move, so poses and flow stay exact."""
    options: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments for the dataset adapter / generator (plain values)."""


@dataclass
class DataConfig:
    """Training and held-out data, and the loader."""

    train: DataSplitConfig = field(default_factory=DataSplitConfig)
    """The training pairs."""
    val: DataSplitConfig = field(default_factory=lambda: DataSplitConfig(pairs=256, seed=1_000_003))
    """Held-out pairs for the validation loss and the direction/rotation errors."""
    val_sequences: DataSplitConfig | None = None
    """Held-out sequences for validation ATE (null: no ATE). For stage 1 the sequences need ground-truth flow."""
    val_sequence_count: int = 2
    """How many held-out sequences the ATE uses (synthetic sources)."""
    num_workers: int = 2
    """DataLoader worker processes per rank (0 = load in the main process)."""
    prefetch_factor: int = 4
    """Batches each worker prepares ahead."""
    pin_memory: bool | None = None
    """Pin host memory for faster copies to the GPU (null = when CUDA is used)."""
    zero_invalid_flow: bool = True
    """Set the flow to 0 where `valid` is false (occlusions, regions a rotation left empty) before the network."""
    max_bad_fraction: float = 0.05
    """Abort with an error when more than this share of the samples seen so far were bad (unreadable file,
    non-finite flow or pose); single bad samples are skipped, counted and reported with their file."""


@dataclass
class ModelConfig:
    """The network being trained."""

    pose: PoseNetConfig = field(default_factory=lambda: PoseNetConfig.for_variant("baseline"))
    """Stage 1: the pose network (stage 1 of the paper trains the baseline = TartanVO's pose network)."""
    cuvo: CUVOConfig = field(default_factory=CUVOConfig)
    """Stage 2: the full model (frozen SEA-RAFT + pose network); its `variant` picks the Table VI row."""
    flow_weights: str | None = None
    """Stage 2: SEA-RAFT weights file (official `.pth` or HF `model.safetensors`), or a bundled model's name
    (`cuvo_synthetic`: its flow network); null = random SEA-RAFT (only for smoke tests: a real run needs
    trained weights)."""
    network_size: tuple[int, int] = (448, 640)
    """Stage 1: (H, W) of the flow-network input the flow is declared at; the pose input is the 112x160 that
    divides it (448x640 / 4, the paper; 112x160 / 1 for a 112x160 network). Stage 2 uses `cuvo.image_size`."""

    @property
    def stage2_size(self) -> tuple[int, int]:
        """Stage 2: (H, W) of the images CUVO sees, `cuvo.image_size`. The pose input is 112x160, so the size is
        112x160 times an integer d (448x640: d = 4; smoke runs use 224x320, d = 2)."""
        return self.cuvo.image_size

    @classmethod
    def implied(cls, data: dict) -> dict:
        """`data` without the `stage2_size` key of older configs (it is derived), after checking that it
        agrees with `cuvo.image_size` (`cuvo.schema` calls this before checking the mapping)."""
        if "stage2_size" not in data:
            return data
        data = dict(data)
        stored = data.pop("stage2_size")
        cuvo = data.get("cuvo")
        size = cuvo.get("image_size", CUVOConfig.image_size) if isinstance(cuvo, dict) else CUVOConfig.image_size
        if stored is not None and list(stored) != list(size):
            raise ConfigError(f"model.stage2_size {list(stored)} differs from model.cuvo.image_size "
                              f"{list(size)}: CUVO runs at the size it is built for; set model.cuvo.image_size")
        return data


@dataclass
class InitConfig:
    """Initial weights."""

    checkpoint: str | None = None
    """Stage 2: a stage-1 checkpoint (run folder, checkpoint folder or .safetensors) or TartanVO's released
    `tartanvo_1914.pkl`, whose encoder + global heads initialise the pose network. Stage 1: optional weights
    to start from. null = random initialisation (Table VII's single-stage row)."""
    source: Literal["auto", "cuvo", "tartanvo"] = "auto"
    """What `checkpoint` is: "auto" (by its content), "cuvo" (our checkpoint) or "tartanvo" (official)."""


@dataclass
class AugmentConfig:
    """Analogy augmentation (paper §III-B) and how its views enter the loss (§III-C)."""

    strategy: Literal[STRATEGY_NAMES] = "none"  # the names of cuvo.augment.strategies.STRATEGY_TRANSFORMS
    """Augmentations: "none", one of "reversal" / "hmirror" / "vmirror" / "rotation", or "full" = reversal +
    hmirror + rotation (the paper's analogy augmentation; vertical mirroring excluded)."""
    loss_mode: Literal["analogous", "separate", "random"] = "analogous"
    """How the views are used: "analogous" = one step on λ0·L0 + Σ λn·L'_n over the original batch and each
    augmented version of it (Eq. 24); "separate" = one optimizer step per view on its own loss (the paper's
    "separate gradients", Table VIII rows without the analogous loss); "random" = classic augmentation, every
    sample replaced by one randomly chosen view (original included)."""
    weights: dict[str, float] = field(default_factory=dict)
    """λ of each view by name: "original" (λ0), "reversal", "hmirror", "vmirror", "rotation" (λn); a view not
    named gets 1, a named view the strategy does not use is ignored."""
    reversal_mode: Literal["exact", "paper"] = "exact"
    """Temporal reversal: "exact" motion inverse and backward flow, or the paper's negation (-I_6, -I_2)."""
    rotation_angles: list[float] = field(default_factory=list)
    """Random rotation: angles in degrees to choose from (empty = uniform in [0°, 360°) as in the paper)."""
    resolution: Literal["pose", "full"] = "pose"
    """Stage 1: where the flow-level transforms run. "pose" = on the flow already resized to the pose-network
    input (1/4 of the network size, 16x fewer pixels: what the network sees anyway, up to interpolation
    order); "full" = on the flow at the network size, then resized. Stage 2 always augments the images at
    the flow network's size."""
    batched_forward: bool = True
    """Run the original and augmented views through the network as one batched forward (same result as
    separate passes, fewer kernel launches); false = one forward per view."""
    max_forward_batch: int | None = None
    """Upper bound on the samples in one forward (memory); the views are chunked to fit. null = no bound."""


@dataclass
class LossConfig:
    """The base loss (Eq. 19–20)."""

    eps: float = 1e-6
    """ε of the translation normalisation T / max(|T|, ε)."""
    trans_weight: float = 1.0
    """Weight of |T̂_norm − T_norm|_1 (the paper: 1; TartanVO averages: 0.5)."""
    rot_weight: float = 1.0
    """Weight of |R̂ − R|_1."""
    trans_distance: Literal["l1", "l2"] = "l1"
    """Distance of the normalised translations: "l1" (Eq. 20, the paper) or "l2" (Euclidean). L1 on the unit
    sphere has a local minimum at the antipode, which traps training on single-direction data (driving) from a
    random start; see `cuvo.losses`."""


@dataclass
class OptimConfig:
    """AdamW + MultiStepLR (paper §IV-A)."""

    lr: float = 1e-4
    """Learning rate (stage 1: 1e-4, stage 2: 1e-5)."""
    betas: tuple[float, float] = (0.9, 0.999)
    """AdamW β1, β2."""
    weight_decay: float = 0.01
    """AdamW weight decay (the paper does not state it; PyTorch's default)."""
    eps: float = 1e-8
    """AdamW ε."""
    milestones: list[int] = field(default_factory=lambda: [60, 100])
    """MultiStepLR milestones, in `milestone_unit`s (stage 1: epochs 60, 100; stage 2: 30, 50)."""
    gamma: float = 0.2
    """Learning-rate factor at each milestone."""
    milestone_unit: Literal["epoch", "step"] = "epoch"
    """Whether milestones count epochs or optimizer steps."""
    grad_clip: float | None = 10.0
    """Clip the global gradient norm to this (null = no clipping)."""


@dataclass
class TrainerConfig:
    """The training loop."""

    epochs: int = 200
    """Epochs over the training pairs."""
    max_steps: int | None = None
    """Stop after this many optimizer steps (null = run all epochs)."""
    batch_size: int = 200
    """Global batch size (split evenly over the DDP processes)."""
    device: str = "auto"
    """"auto" (CUDA when available), "cpu", "cuda" or "cuda:N" (torchrun uses cuda:LOCAL_RANK)."""
    amp: Literal["auto", "bf16", "off"] = "auto"
    """Mixed precision: "bf16" = bf16 autocast on the run's device (CUDA, or a CPU; fast on CPUs with AMX /
    AVX-512-BF16), "auto" = bf16 on CUDA and float32 on a CPU, "off" = float32. Weights, optimizer state, the loss
    and the geometry stay float32 (bf16 has float32's exponent range, so no loss scaling is needed)."""
    threads: int | None = None
    """torch CPU threads (null = PyTorch's default)."""
    log_every: int = 20
    """Log training metrics every N steps."""
    val_every: int = 1000
    """Validate every N steps (and at the end); 0 = only at the end of each epoch."""
    ckpt_every: int = 1000
    """Write a checkpoint every N steps (0 = none by step count); the run's end always writes one."""
    ckpt_epochs: int = 1
    """Also write a checkpoint at the end of every N-th epoch (0 = never at epoch ends)."""
    keep_checkpoints: int = 2
    """Checkpoints kept (the newest and the previous good one by default); 0 keeps all."""
    max_bad_steps: int = 20
    """Abort with an error after this many consecutive steps with a non-finite loss or gradient (each such
    step is skipped and counted)."""
    progress: Literal["auto", "on", "off"] = "auto"
    """Progress bar: "auto" = when stderr is a terminal."""
    tensorboard: bool = True
    """Write TensorBoard event files (when the tensorboard package is installed)."""
    channels_last: bool = False
    """Use the channels-last memory format for the network (faster convolutions on GPU)."""
    compile: bool = False
    """torch.compile the pose network."""
    deterministic: bool = False
    """torch.use_deterministic_algorithms (slower on GPU; CPU runs are deterministic anyway)."""


@dataclass
class ValidationConfig:
    """Held-out evaluation during training."""

    batch_size: int = 64
    """Batch size of the validation forward passes."""
    max_pairs: int | None = None
    """Use at most this many held-out pairs (null = all of `data.val`)."""
    ate: bool = True
    """Compute ATE on `data.val_sequences` (monocular: per-frame ground-truth scale, then Sim(3) alignment)."""


@dataclass
class DistributedConfig:
    """torchrun / DDP."""

    backend: Literal["auto", "nccl", "gloo"] = "auto"
    """Process-group backend: "auto" = nccl on CUDA, gloo on CPU."""
    timeout_s: float = 1800.0
    """Process-group timeout in seconds."""


@dataclass
class TrainConfig:
    """One training run (`cuvo train --config FILE`)."""

    schema_version: int = SCHEMA_VERSION
    """Version of this schema (1)."""
    name: str = "run"
    """Run name: the run folder is `<output_dir>/<name>`."""
    description: str = ""
    """One line about the run (the presets say which experiment of the paper they are)."""
    stage: Literal[1, 2] = 1
    """1 = pose network on ground-truth flow; 2 = CUVO on images with a frozen SEA-RAFT."""
    seed: int = 0
    """Base seed: data order, augmentation draws and initialisation derive from it (and epoch, rank, index)."""
    output_dir: str = "runs"
    """Folder under which the run folder is created."""
    data: DataConfig = field(default_factory=DataConfig)
    """Data."""
    model: ModelConfig = field(default_factory=ModelConfig)
    """Network."""
    init: InitConfig = field(default_factory=InitConfig)
    """Initial weights."""
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    """Analogy augmentation and the analogous loss."""
    loss: LossConfig = field(default_factory=LossConfig)
    """Base loss."""
    optim: OptimConfig = field(default_factory=OptimConfig)
    """Optimizer and schedule."""
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    """Training loop."""
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    """Validation."""
    distributed: DistributedConfig = field(default_factory=DistributedConfig)
    """Multi-process training."""

    def __post_init__(self):
        if self.schema_version != SCHEMA_VERSION:
            raise ConfigError(f"schema_version: this cuvo reads config schema {SCHEMA_VERSION}, the file has "
                              f"{self.schema_version}")
        problems = []
        if self.trainer.batch_size < 1:
            problems.append(f"trainer.batch_size must be >= 1, got {self.trainer.batch_size}")
        if self.trainer.epochs < 1:
            problems.append(f"trainer.epochs must be >= 1, got {self.trainer.epochs}")
        if not (math.isfinite(self.optim.lr) and self.optim.lr > 0):
            problems.append(f"optim.lr must be a finite positive number, got {self.optim.lr}")
        clip = self.optim.grad_clip
        if clip is not None and not (math.isfinite(clip) and clip > 0):
            problems.append(f"optim.grad_clip must be a finite positive norm or null (no clipping), got {clip}")
        if self.trainer.threads is not None and self.trainer.threads < 1:
            problems.append(f"trainer.threads must be >= 1 or null (PyTorch's default), got {self.trainer.threads}")
        unknown = sorted(set(self.augment.weights) - set(VIEW_NAMES))
        if unknown:
            problems.append(f"augment.weights: unknown view {unknown[0]!r}; the views are {', '.join(VIEW_NAMES)}")
        if any(s < 1 for s in self.data.train.size) or any(s < 1 for s in self.data.val.size):
            problems.append("data sizes must be positive")
        if problems:
            raise ConfigError("; ".join(problems))

    def to_dict(self) -> dict:
        return to_dict(self)

    def to_yaml(self) -> str:
        return dump_yaml(self)


def augment_names(strategy: str) -> tuple[str, ...]:
    """The augmented views of a strategy (without the original)."""
    try:
        return STRATEGY_TRANSFORMS[strategy]
    except KeyError:
        raise ConfigError(f"augment.strategy: unknown strategy {strategy!r}; choose one of "
                          f"{', '.join(STRATEGY_TRANSFORMS)}") from None


VIEW_NAMES = ("original",) + TRANSFORM_NAMES
"""Names of the views in `augment.weights`."""


def view_weights(cfg: AugmentConfig) -> tuple[float, ...]:
    """λ0, λ1, ..., λn in view order (original first; 1 where `cfg.weights` does not name the view)."""
    return tuple(float(cfg.weights.get(name, 1.0)) for name in ("original",) + augment_names(cfg.strategy))


# ----------------------------------------------------------------------------------------------- YAML


def _read_yaml(path: Path) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a config file must hold a mapping at the top level, got {type(data).__name__}")
    return data


def _resolve_extends(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    path = path.resolve()
    if path in seen:
        raise ConfigError(f"{path}: 'extends' loop: {' -> '.join(str(p) for p in seen + (path,))}")
    data = _read_yaml(path)
    parents = data.pop("extends", None)
    if parents is None:
        return data
    if isinstance(parents, str):
        parents = [parents]
    if not isinstance(parents, list) or not all(isinstance(p, str) for p in parents):
        raise ConfigError(f"{path}: 'extends' must be a path or a list of paths")
    merged: dict = {}
    for parent in parents:
        merged = merge(merged, _resolve_extends((path.parent / parent), seen + (path,)))
    return merge(merged, data)


def parse_override(text: str) -> tuple[str, object]:
    """`"a.b=value"` -> ("a.b", YAML-parsed value)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} is not key=value (e.g. trainer.batch_size=32)")
    key, raw = text.split("=", 1)
    key = key.strip()
    try:
        value = yaml.safe_load(raw) if raw.strip() != "" else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {text!r}: the value is not valid YAML ({exc})") from None
    return key, value


def config_from_dict(data: dict, where: str = "config", overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """A `TrainConfig` from a plain mapping (+ overrides); errors name `where` (the file) and the key."""
    data = dict(data)
    data.pop("extends", None)
    keys = {}
    for text in overrides:
        key, value = parse_override(text)
        try:
            resolve_dotted_key(TrainConfig, key)
        except ConfigError as exc:
            raise ConfigError(f"{exc}") from None  # it names the override
        set_dotted(data, key, value)
        keys[key] = text
    try:
        return from_dict(TrainConfig, data)
    except ConfigError as exc:
        # the error names its key: an override's value is the override's fault, anything else the file's
        culprit = next((text for key, text in reversed(keys.items()) if str(exc).startswith(key)
                        or f" {key} " in f" {exc} "), None)
        raise ConfigError(f"override {culprit!r}: {exc}" if culprit else f"{where}: {exc}") from None


_SWITCHES = ("use_context", "use_uncertainty")


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """Load a YAML config (resolving `extends`) and apply `key=value` overrides; None = the defaults. `path` is
    a file, or the name of a shipped preset (`stage1`, `exact/table8/none_27k`; see `list_presets`)."""
    if path is None:
        return config_from_dict({}, "defaults", overrides)
    path = resolve_preset(path)
    return config_from_dict(_resolve_extends(path), str(path), overrides)


# ----------------------------------------------------------------------------------------------- presets

PRESETS_DIR = Path(__file__).resolve().parents[1] / "configs"
"""The shipped presets (package data; `configs/` in the repository links here)."""

OURS_PREFIX = "exact/"
"""Our variant of paper preset NAME is OURS_PREFIX + NAME (exact reversal and additions, docs/training.md)."""


def preset_names() -> list[str]:
    """Every shipped preset, as the name `--config` takes (path under `PRESETS_DIR` without `.yaml`)."""
    return sorted(str(p.relative_to(PRESETS_DIR).with_suffix("")) for p in PRESETS_DIR.rglob("*.yaml"))


def resolve_preset(name: str | Path) -> Path:
    """A config argument -> its file: an existing file as it is, else the shipped preset of that name
    (`stage1`, `stage1.yaml`, `configs/stage1.yaml`, `exact/table9/full_27k`); unknown names raise
    `ConfigError` with the closest preset names."""
    path = Path(name)
    if path.is_file() or path.is_absolute():
        return path
    text = str(name).replace("\\", "/").removeprefix("./").removeprefix("configs/").removesuffix(".yaml")
    candidate = PRESETS_DIR / f"{text}.yaml"
    if text and candidate.is_file():
        return candidate
    close = difflib.get_close_matches(text, preset_names(), n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else " (`cuvo train --list-presets` lists the presets)"
    raise ConfigError(f"{name}: config file not found, and not a preset name{hint}")


def list_presets() -> list[tuple[str, str | None, str]]:
    """(paper preset, our variant or None, description) for every shipped preset: a paper preset NAME pairs
    with OURS_PREFIX + NAME; presets without a paper twin (bundled, smoke, experiments) come with None."""
    names = preset_names()
    ours = {n for n in names if n.startswith(OURS_PREFIX)}
    rows = []
    for name in names:
        if name in ours:
            continue
        twin = OURS_PREFIX + name
        rows.append((name, twin if twin in ours else None, _preset_description(name)))
    paired = {twin for _, twin, _ in rows if twin}
    rows += [(None, n, _preset_description(n)) for n in sorted(ours - paired)]
    return rows


def _preset_description(name: str) -> str:
    try:
        data = yaml.safe_load((PRESETS_DIR / f"{name}.yaml").read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return ""
    return str(data.get("description", "")) if isinstance(data, dict) else ""


def dump_yaml(cfg: TrainConfig) -> str:
    """The resolved config as plain YAML (what every run saves). `model.cuvo.pose` leaves out the +C/+U
    switches, which `model.cuvo.variant` implies (`CUVOConfig.implied` fills them in again on loading), so a
    `model.cuvo.variant=...` override of a saved config just works."""
    data = to_dict(cfg)
    pose = data["model"]["cuvo"].get("pose")
    if isinstance(pose, dict):
        for name in _SWITCHES:
            pose.pop(name, None)
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120)


def save_config(cfg: TrainConfig, path: str | Path) -> None:
    """Write the resolved config as plain YAML (atomically)."""
    atomic_write_text(path, dump_yaml(cfg))


def config_from_yaml_text(text: str, where: str = "config") -> TrainConfig:
    """Parse a saved config (e.g. the one inside a checkpoint)."""
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML ({exc})") from None
    return config_from_dict(data, where)


def explain(cfg: TrainConfig | None = None) -> str:
    """The config as YAML with every field's docstring as a comment (`cuvo train --print-config`)."""
    return commented_yaml(cfg or TrainConfig())


def undocumented_fields(cls=TrainConfig, prefix: str = "") -> list[str]:
    """Dotted names of fields without a docstring (tests keep this empty)."""
    missing = []
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        name = f"{prefix}{f.name}"
        if not docs.get(f.name):
            missing.append(name)
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        if dataclasses.is_dataclass(default):
            missing += undocumented_fields(type(default), name + ".")
    return missing


__all__ = [
    "SCHEMA_VERSION", "ConfigError", "TrainConfig", "DataConfig", "DataSplitConfig", "ModelConfig", "InitConfig",
    "AugmentConfig", "LossConfig", "OptimConfig", "TrainerConfig", "ValidationConfig", "DistributedConfig",
    "STRATEGY_TRANSFORMS", "VIEW_NAMES", "augment_names", "view_weights", "load_config", "save_config", "dump_yaml",
    "config_from_dict", "config_from_yaml_text", "parse_override", "explain", "undocumented_fields", "UserError",
    "PRESETS_DIR", "OURS_PREFIX", "preset_names", "resolve_preset", "list_presets",
]
