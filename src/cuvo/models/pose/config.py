"""Configuration of CUVO's pose network and its ablation variants (paper Table VI)."""

from __future__ import annotations

from dataclasses import dataclass, replace

from cuvo.errors import UserError
from cuvo.models.pose.encoder import STAGES

VARIANTS = ("baseline", "context", "uncertainty", "full")
"""Table VI: Baseline (TartanVO pose network), +C (context attention), +U (uncertainty selection), full."""


@dataclass(frozen=True)
class PoseNetConfig:
    """CUVO pose network. The defaults are the full model of the paper."""

    use_context: bool = True
    """Context attention on the encoder (the +C switch)."""
    use_uncertainty: bool = True
    """Local pose branch: U-Net decoder, U -> U^T/U^R convs, uncertainty selection and fusion (the +U switch)."""
    context_stage: str = "layer1"
    """Encoder stage whose output the context attention refines ("the encoder's second layer")."""
    context_channels: int = 128
    """Channels of the context features C (SEA-RAFT's hidden state)."""
    attention_reduction: int = 8
    """Channel reduction inside CA and PA (FFA-Net uses 8)."""
    decoder_channels: tuple[int, ...] = (256, 256, 128, 64, 32)
    """Decoder widths at the layer4, layer3, layer2, layer1 and firstconv resolutions (deep to shallow)."""
    patch_size: int = 8
    """k of the k x k selection patches (the pose input's H and W must be multiples of it)."""
    weighting: str = "negated"
    """Patch weights: "negated" = softmax(-U_n) (low uncertainty weighs more), "paper" = softmax(U_n) (Eq. 4)."""
    uncertainty_kernel_size: int = 3
    """Kernel of each of the two U -> U^T / U^R convolutions."""
    uncertainty_init: str = "identity"
    """Init of those convolutions: "identity" (each output channel = U) or "default" (PyTorch init)."""
    alpha_global: float = 0.5
    """α_g of Eq. 6."""
    alpha_local: float = 0.5
    """α_l of Eq. 6."""
    missing_context: str = "skip"
    """Context attention when `context=None` (stage 1 on ground-truth flow has no C): "skip" = F_PACA = F,
    "error" = raise."""
    missing_uncertainty: str = "constant"
    """Uncertainty selection when `uncertainty=None` (stage 1): "constant" = a map of `uncertainty_value`,
    "error" = raise."""
    uncertainty_value: float = 1.0
    """The constant U fed when uncertainty is missing (1.0 = SEA-RAFT's U for a certain pixel, β2 = 0)."""

    def __post_init__(self):
        if self.context_stage not in STAGES:
            raise UserError(f"context_stage must be one of {STAGES}, got {self.context_stage!r}")
        if self.weighting not in ("negated", "paper"):
            raise UserError(f"weighting must be 'negated' or 'paper', got {self.weighting!r}")
        if self.uncertainty_init not in ("identity", "default"):
            raise UserError(f"uncertainty_init must be 'identity' or 'default', got {self.uncertainty_init!r}")
        if self.missing_context not in ("skip", "error"):
            raise UserError(f"missing_context must be 'skip' or 'error', got {self.missing_context!r}")
        if self.missing_uncertainty not in ("constant", "error"):
            raise UserError(f"missing_uncertainty must be 'constant' or 'error', got {self.missing_uncertainty!r}")
        if len(self.decoder_channels) != 5:
            raise UserError(f"decoder_channels needs 5 widths, got {self.decoder_channels!r}")
        if self.patch_size < 1:
            raise UserError(f"patch_size must be positive, got {self.patch_size}")
        object.__setattr__(self, "decoder_channels", tuple(int(c) for c in self.decoder_channels))

    @property
    def variant(self) -> str:
        """The Table VI name of this switch combination."""
        return {(False, False): "baseline", (True, False): "context", (False, True): "uncertainty",
                (True, True): "full"}[(self.use_context, self.use_uncertainty)]

    @classmethod
    def for_variant(cls, variant: str, **overrides) -> PoseNetConfig:
        """The config of a Table VI variant (`baseline`, `context`, `uncertainty`, `full`), other fields from
        `overrides`."""
        switches = {"baseline": (False, False), "context": (True, False), "uncertainty": (False, True),
                    "full": (True, True)}
        if variant not in switches:
            raise UserError(f"unknown CUVO variant {variant!r}; choose one of {VARIANTS}")
        use_context, use_uncertainty = switches[variant]
        return replace(cls(**overrides), use_context=use_context, use_uncertainty=use_uncertainty)


