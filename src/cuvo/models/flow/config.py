"""SEA-RAFT configurations: the S and M variants of the official release.

The values are those of the official `config/eval/spring-{S,M}.json` (architecture fields are identical in
every `*-S.json` / `*-M.json`), plus the three fields the official `RAFT.__init__` derives:
`corr_levels = 4`, `corr_radius = radius`, `corr_channel = corr_levels * (2 * radius + 1) ** 2`.

| variant | residual blocks per stage | parameters |
|---|---|---|
| S | (2, 2, 2)  (official `pretrain = "resnet18"`) | 8,883,460 |
| M | (3, 4, 6)  (official `pretrain = "resnet34"`) | 19,663,876 |
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from cuvo.errors import UserError
from cuvo.schema import checked_fields, from_dict, to_dict

BLOCKS_BY_PRETRAIN = {"resnet18": (2, 2, 2), "resnet34": (3, 4, 6)}


@dataclass(frozen=True)
class SEARAFTConfig:
    """Architecture and loss hyper-parameters of one SEA-RAFT variant."""

    name: str
    """Variant name ("S", "M")."""
    blocks_per_stage: tuple[int, int, int]
    """Residual blocks in `layer1..layer3` of both encoders."""
    initial_dim: int = 64
    """Channels of the 7x7 stem convolution."""
    block_dims: tuple[int, int, int] = (64, 128, 256)
    """Channels of `layer1..layer3`."""
    dim: int = 128
    """Recurrent-state (`hidden`) and context channels; the encoders output `2 * dim`."""
    radius: int = 4
    """Correlation lookup radius (a (2r+1)^2 window per level)."""
    corr_levels: int = 4
    """Levels of the correlation pyramid."""
    num_blocks: int = 2
    """ConvNeXt blocks in the update block."""
    iters: int = 4
    """Default number of refinement iterations."""
    var_min: float = 0.0
    """Lower clamp of the MoL log-scale of component 1 (in [var_min, 0]); used by the loss and the uncertainty."""
    var_max: float = 10.0
    """Upper clamp of the MoL log-scale of component 0 (in [0, var_max])."""
    gamma: float = 0.85
    """Per-iteration loss weight decay of the official training configs."""

    def __post_init__(self):
        for name, value in checked_fields(self).items():  # types, as for a config file
            object.__setattr__(self, name, value)

    @property
    def corr_channels(self) -> int:
        """Channels of one correlation lookup: `corr_levels * (2 * radius + 1) ** 2` (324 for S and M)."""
        return self.corr_levels * (2 * self.radius + 1) ** 2

    @property
    def feature_dim(self) -> int:
        """Channels of the feature and context encoder outputs (`2 * dim`)."""
        return 2 * self.dim

    def to_dict(self) -> dict:
        """Plain-container form (lists, no tuples) for checkpoints and YAML."""
        return to_dict(self)

    @classmethod
    def from_dict(cls, values: Mapping, prefix: str = "") -> SEARAFTConfig:
        """Inverse of `to_dict`, checked by `cuvo.schema`; an unknown key or a wrong type is a `ConfigError`."""
        return from_dict(cls, values, prefix)


SEARAFT_S = SEARAFTConfig(name="S", blocks_per_stage=(2, 2, 2))
SEARAFT_M = SEARAFTConfig(name="M", blocks_per_stage=(3, 4, 6))

VARIANTS = {"S": SEARAFT_S, "M": SEARAFT_M}


def searaft_config(variant: str | SEARAFTConfig = "S") -> SEARAFTConfig:
    """The configuration of a variant name ("S" or "M", case-insensitive) or a config passed through."""
    if isinstance(variant, SEARAFTConfig):
        return variant
    key = str(variant).upper()
    if key not in VARIANTS:
        raise UserError(f"SEA-RAFT variant {variant!r}: expected one of {sorted(VARIANTS)}")
    return VARIANTS[key]


def config_from_official_args(args: Mapping, name: str | None = None) -> SEARAFTConfig:
    """A config from the official JSON/argparse fields (`pretrain`, `initial_dim`, `block_dims`, `radius`,
    `dim`, `num_blocks`, `iters`, `var_min`, `var_max`, `gamma`, optional `corr_levels`)."""
    pretrain = args.get("pretrain", "resnet18")
    if pretrain not in BLOCKS_BY_PRETRAIN:
        raise UserError(f"SEA-RAFT config: pretrain={pretrain!r}, expected one of {sorted(BLOCKS_BY_PRETRAIN)}")
    blocks = BLOCKS_BY_PRETRAIN[pretrain]
    if name is None:
        name = "S" if blocks == (2, 2, 2) else "M"
    use_var = bool(args.get("use_var", True))
    return SEARAFTConfig(
        name=name,
        blocks_per_stage=blocks,
        initial_dim=int(args.get("initial_dim", 64)),
        block_dims=tuple(int(d) for d in args.get("block_dims", (64, 128, 256))),
        dim=int(args.get("dim", 128)),
        radius=int(args.get("radius", 4)),
        corr_levels=int(args.get("corr_levels", 4)),
        num_blocks=int(args.get("num_blocks", 2)),
        iters=int(args.get("iters", 4)),
        var_min=float(args.get("var_min", 0.0)) if use_var else 0.0,
        var_max=float(args.get("var_max", 10.0)) if use_var else 0.0,
        gamma=float(args.get("gamma", 0.85)),
    )
