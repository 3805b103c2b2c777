"""Configuration of CUVO's pose network and its ablation variants (paper Table VI)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Literal

from cuvo.errors import UserError
from cuvo.models.pose.encoder import (
    STAGES,
    TARTANVO_FIRSTCONV_CHANNELS,
    TARTANVO_STAGE_BLOCKS,
    TARTANVO_STAGE_CHANNELS,
    check_widths,
)
from cuvo.models.pose.init import WEIGHT_INITS
from cuvo.schema import checked_fields, from_dict, to_dict

SWITCHES = {"baseline": (False, False), "context": (True, False), "uncertainty": (False, True), "full": (True, True)}
"""Table VI variant -> (use_context, use_uncertainty): Baseline (TartanVO pose network), +C (context attention),
+U (uncertainty selection), full. The one table of the variants; everything else derives from it."""

VARIANTS = tuple(SWITCHES)
"""The Table VI variant names, in the table's order."""


def variant_of(use_context: bool, use_uncertainty: bool) -> str:
    """The Table VI name of a +C/+U switch combination."""
    return next(name for name, switches in SWITCHES.items() if switches == (bool(use_context), bool(use_uncertainty)))

DEFAULT_DECODER_CHANNELS = (288, 288, 128, 64, 32)
"""The decoder widths of the paper-size model. The paper gives only the pose network's total (19.92 M, Table V);
these widths give 19,923,545 parameters for the full variant. Checkpoints store their widths, so models trained
with other widths (e.g. the earlier guess 256, 256, 128, 64, 32) still load."""

def _scale(channels: int, multiplier: float, divisor: int) -> int:
    return max(divisor, int(round(channels * multiplier / divisor)) * divisor)


def scaled_widths(multiplier: float, divisor: int = 8) -> dict[str, object]:
    """TartanVO's encoder widths and the default decoder widths times `multiplier`, each rounded to a multiple
    of `divisor` (at least `divisor`): the `firstconv_channels`, `stage_channels` and `decoder_channels`
    fields of a `PoseNetConfig`. `scaled_widths(1.0)` gives the defaults; `scaled_widths(0.5)` gives
    16, (32, 64, 64, 128, 128) and (144, 144, 64, 32, 16). Block counts are not changed."""
    if isinstance(multiplier, bool) or not isinstance(multiplier, (int, float)) or not multiplier > 0:
        raise UserError(f"width_multiplier must be a positive number, got {multiplier!r}")
    if isinstance(divisor, bool) or not isinstance(divisor, int) or divisor < 1:
        raise UserError(f"divisor must be a positive integer, got {divisor!r}")
    return {
        "firstconv_channels": _scale(TARTANVO_FIRSTCONV_CHANNELS, multiplier, divisor),
        "stage_channels": tuple(_scale(c, multiplier, divisor) for c in TARTANVO_STAGE_CHANNELS),
        "decoder_channels": tuple(_scale(c, multiplier, divisor) for c in DEFAULT_DECODER_CHANNELS),
    }


@dataclass(frozen=True)
class PoseNetConfig:
    """CUVO pose network. The defaults are the full model of the paper."""

    use_context: bool = True
    """Context attention on the encoder (the +C switch)."""
    use_uncertainty: bool = True
    """Local pose branch: U-Net decoder, U -> U^T/U^R convs, uncertainty selection and fusion (the +U switch)."""
    context_stage: Literal[STAGES] = "layer1"
    """Encoder stage whose output the context attention refines ("the encoder's second layer")."""
    context_channels: int = 128
    """Channels of the context features C (SEA-RAFT's hidden state)."""
    firstconv_channels: int = TARTANVO_FIRSTCONV_CHANNELS
    """Width of the encoder's `firstconv` (TartanVO: 32). Other widths do not take TartanVO's weights."""
    stage_channels: tuple[int, ...] = TARTANVO_STAGE_CHANNELS
    """Widths of the encoder stages `layer1..layer5` (TartanVO: 64, 128, 128, 256, 256); the FC heads take
    `stage_channels[-1] x 2 x 3` features. See `scaled_widths` / `for_variant(..., width_multiplier=)`."""
    stage_blocks: tuple[int, ...] = TARTANVO_STAGE_BLOCKS
    """Residual blocks of `layer1..layer5` (TartanVO: 3, 4, 6, 7, 3)."""
    attention_reduction: int = 8
    """Channel reduction inside CA and PA (FFA-Net uses 8)."""
    decoder_channels: tuple[int, ...] = DEFAULT_DECODER_CHANNELS
    """Decoder widths at the layer4, layer3, layer2, layer1 and firstconv resolutions (deep to shallow)."""
    patch_size: int = 8
    """k of the k x k selection patches (the pose input's H and W must be multiples of it)."""
    weighting: Literal["negated", "paper"] = "negated"
    """Patch weights: "negated" = softmax(-U_n) (low uncertainty weighs more), "paper" = softmax(U_n) (Eq. 4)."""
    uncertainty_kernel_size: int = 3
    """Kernel of each of the two U -> U^T / U^R convolutions."""
    uncertainty_init: Literal["identity", "default"] = "identity"
    """Init of those convolutions: "identity" (each output channel = U) or "default" (PyTorch init)."""
    weight_init: Literal[WEIGHT_INITS] = "he"
    """Init of the encoder, global heads and decoder when trained from scratch: "he" (Kaiming-normal, zero
    biases, zero-init residual branches) or "pytorch" (the defaults, which make a fresh network nearly blind
    to its input; see `cuvo.models.pose.init`). Irrelevant when weights are loaded."""
    alpha_global: float = 0.5
    """α_g of Eq. 6."""
    alpha_local: float = 0.5
    """α_l of Eq. 6."""
    missing_context: Literal["skip", "error"] = "skip"
    """Context attention when `context=None` (stage 1 on ground-truth flow has no C): "skip" = F_PACA = F,
    "error" = raise."""
    missing_uncertainty: Literal["constant", "error"] = "constant"
    """Uncertainty selection when `uncertainty=None` (stage 1): "constant" = a map of `uncertainty_value`,
    "error" = raise."""
    uncertainty_value: float = 1.0
    """The constant U fed when uncertainty is missing (1.0 = SEA-RAFT's U for a certain pixel, β2 = 0)."""

    def __post_init__(self):
        for name, value in checked_fields(self).items():  # types and choices, as for a config file
            object.__setattr__(self, name, value)
        check_widths(self.firstconv_channels, self.stage_channels, self.stage_blocks)
        if len(self.decoder_channels) != 5 or min(self.decoder_channels) < 1:
            raise UserError(f"decoder_channels needs 5 positive widths, got {self.decoder_channels!r}")
        for name in ("context_channels", "attention_reduction", "patch_size"):
            if getattr(self, name) < 1:
                raise UserError(f"{name} must be a positive integer, got {getattr(self, name)!r}")

    @property
    def variant(self) -> str:
        """The Table VI name of this switch combination."""
        return variant_of(self.use_context, self.use_uncertainty)

    @property
    def is_tartanvo_layout(self) -> bool:
        """True when the encoder widths and block counts are TartanVO's (its weights fit the encoder/heads)."""
        return (self.firstconv_channels == TARTANVO_FIRSTCONV_CHANNELS
                and self.stage_channels == TARTANVO_STAGE_CHANNELS and self.stage_blocks == TARTANVO_STAGE_BLOCKS)

    def encoder_layout(self) -> dict:
        """The `TartanVOEncoder` arguments: `firstconv_channels`, `stage_channels`, `stage_blocks`."""
        return {"firstconv_channels": self.firstconv_channels, "stage_channels": self.stage_channels,
                "stage_blocks": self.stage_blocks}

    @classmethod
    def for_variant(cls, variant: str, width_multiplier: float = 1.0, **overrides) -> PoseNetConfig:
        """The config of a Table VI variant (`baseline`, `context`, `uncertainty`, `full`), other fields from
        `overrides`.

        `width_multiplier` scales the encoder and decoder widths (`scaled_widths`; 1.0 = the paper's);
        explicit `firstconv_channels` / `stage_channels` / `decoder_channels` overrides win over it.
        """
        if variant not in SWITCHES:
            raise UserError(f"unknown CUVO variant {variant!r}; choose one of {VARIANTS}")
        if width_multiplier != 1.0:
            overrides = {**scaled_widths(width_multiplier), **overrides}
        use_context, use_uncertainty = SWITCHES[variant]
        return replace(cls(**overrides), use_context=use_context, use_uncertainty=use_uncertainty)

    def to_dict(self) -> dict:
        """A plain (JSON/YAML-able) dict of every field; tuples become lists. `from_dict` reverses it."""
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping, prefix: str = "") -> PoseNetConfig:
        """The config from a dict of its fields (missing ones take their defaults; lists are accepted for the
        tuple fields), checked by `cuvo.schema`: an unknown key or a wrong type is a `ConfigError` naming it."""
        return from_dict(cls, data, prefix)
