"""CUVO's pose network (paper §III-A-2, Fig. 1; docs/design.md §3.2), with the Table VI ablation switches.

    x        = [flow·0.05 @1/4, K^c @1/4]                      (B,4,112,160)
    F^1..F^6 = encoder(x), F_PACA at `context_stage` if +C       (TartanVO firstconv, layer1..layer5)
    T_g, R_g = voflow_trans(F^6), voflow_rot(F^6)               global pose
    T_P, R_P = decoder(F^1..F^6, x)                             pixel-wise pose (+U)
    U^T, U^R = conv_T(U), conv_R(U)
    T_l, R_l = uncertainty selection over k x k patches
    T, R     = α_g (T_g, R_g) + α_l (T_l, R_l)

The encoder and global heads keep TartanVO's parameter names at the top level of the state dict, so a
TartanVO checkpoint loads into the `baseline` variant unchanged and stage 2 copies them from stage 1. The
widths are config fields (`firstconv_channels`, `stage_channels`, `stage_blocks`, `decoder_channels`;
`PoseNetConfig.for_variant(v, width_multiplier=0.5)` for a small model); TartanVO's weights fit only its own.

C may come from any flow-network input that is an integer multiple d of the pose input (d = 4 in the paper:
C at 1/8 of 448x640 = 56x80 for a 112x160 pose input; d = 2: 28x40): the context attention derives its
convolution stride (or a resize) from the actual sizes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch

from cuvo.errors import UserError, WeightsError
from cuvo.models.pose.attention import ContextAttention
from cuvo.models.pose.config import PoseNetConfig
from cuvo.models.pose.decoder import UNetDecoder
from cuvo.models.pose.encoder import STAGES, stage_size
from cuvo.models.pose.fusion import fuse_poses
from cuvo.models.pose.heads import global_pose
from cuvo.models.pose.init import init_pose_weights
from cuvo.models.pose.selection import select_by_uncertainty
from cuvo.models.pose.tartanvo import GLOBAL_PREFIXES, TartanVOPoseNet, check_pose_input
from cuvo.models.pose.uncertainty import UncertaintyMaps
from cuvo.models.state_dict import load_strict


@dataclass
class PoseNetOutput:
    """Outputs of `PoseNet.forward` (B = batch, H x W = pose input, h x w = patch grid H/k x W/k)."""

    pose: torch.Tensor
    """(B,6) final pose `[T, R]` in the network encoding (= `pose_global` without the local branch)."""
    pose_global: torch.Tensor
    """(B,6) `[T_g, R_g]` from the FC heads."""
    pose_local: torch.Tensor | None = None
    """(B,6) `[T_l, R_l]` from the uncertainty selection; None without the +U branch."""
    pixel_pose: torch.Tensor | None = None
    """(B,6,H,W) `[T_P, R_P]` from the decoder; None without +U."""
    uncertainty_T: torch.Tensor | None = None
    """(B,3,H,W) `U^T`; None without +U."""
    uncertainty_R: torch.Tensor | None = None
    """(B,3,H,W) `U^R`; None without +U."""
    patch_weights: torch.Tensor | None = None
    """(B,6,h,w) softmax patch weights, channels 0–2 translation, 3–5 rotation; None without +U."""
    selected_pose: torch.Tensor | None = None
    """(B,6,h,w) the selected `t_n`, `r_n` of each patch; None without +U."""


class PoseNet(TartanVOPoseNet):
    """CUVO's pose network: TartanVO encoder + global heads, with optional context attention (+C) and local
    pose through a U-Net decoder and uncertainty selection (+U)."""

    def __init__(self, config: PoseNetConfig | None = None):
        config = config or PoseNetConfig()
        super().__init__(**config.encoder_layout())
        self.config = config
        if config.use_context:
            # the stride at the paper's layout (C at 1/2 of the pose input); other sizes derive it per call
            stride = 2 ** STAGES.index(config.context_stage)
            self.context_attention = ContextAttention(
                self.stage_widths[config.context_stage], config.context_channels, stride, config.attention_reduction,
                adaptive=True,
            )
        else:
            self.context_attention = None
        if config.use_uncertainty:
            self.decoder = UNetDecoder(tuple(self.stage_widths[s] for s in STAGES), config.decoder_channels)
            self.uncertainty_maps = UncertaintyMaps(config.uncertainty_kernel_size, config.uncertainty_init)
        else:
            self.decoder = None
            self.uncertainty_maps = None
        init_pose_weights([self.firstconv, self.layer1, self.layer2, self.layer3, self.layer4, self.layer5,
                           self.voflow_trans, self.voflow_rot] + ([self.decoder] if self.decoder is not None else []),
                          config.weight_init)

    @property
    def variant(self) -> str:
        """`baseline`, `context`, `uncertainty` or `full`."""
        return self.config.variant

    def forward(self, flow_input: torch.Tensor, intrinsics_layer: torch.Tensor, context: torch.Tensor | None = None,
                uncertainty: torch.Tensor | None = None) -> PoseNetOutput:
        """Pose from flow (and context features and uncertainty when the variant uses them).

        flow_input (B,2,H,W): flow at 1/4 resolution, full-resolution pixels × 0.05 (paper: H, W = 112, 160);
        intrinsics_layer (B,2,H,W): K^c at the same resolution;
        context (B,128,ceil(d·H/8),ceil(d·W/8)) or None: SEA-RAFT features C at 1/8 of a flow input d times
            the pose input (paper: d = 4, 56x80; d = 2: 28x40);
        uncertainty (B,1,H,W) or None: SEA-RAFT's U average-pooled to the pose input.
        Inputs a variant does not use are ignored; a missing one it uses follows `missing_context` /
        `missing_uncertainty`. Returns a `PoseNetOutput`.
        """
        head_channels = self.stage_widths["layer5"]
        check_pose_input(flow_input, 2, "flow_input", head_channels)
        check_pose_input(intrinsics_layer, 2, "intrinsics_layer", head_channels)
        if intrinsics_layer.shape != flow_input.shape:
            raise UserError(f"intrinsics_layer {tuple(intrinsics_layer.shape)} must match flow_input "
                            f"{tuple(flow_input.shape)}")
        B, _, H, W = flow_input.shape
        x = torch.cat([flow_input, intrinsics_layer], dim=1)

        fuse = None
        if self.context_attention is not None:
            context = self._check_context(context, B, H, W)
            if context is not None:
                fuse = {self.config.context_stage: lambda feature: self.context_attention(feature, context)}
        if self.decoder is not None:
            uncertainty = self._check_uncertainty(uncertainty, flow_input)

        features = self.encode(x, fuse)
        pose_global = global_pose(self.voflow_trans, self.voflow_rot, features[-1])
        if self.decoder is None:
            return PoseNetOutput(pose=pose_global, pose_global=pose_global)

        pixel_pose = self.decoder(features, x)
        u_T, u_R = self.uncertainty_maps(uncertainty)
        k, weighting = self.config.patch_size, self.config.weighting
        sel_T = select_by_uncertainty(pixel_pose[:, :3], u_T, k, weighting)
        sel_R = select_by_uncertainty(pixel_pose[:, 3:], u_R, k, weighting)
        pose_local = torch.cat([sel_T.local, sel_R.local], dim=1)
        pose = fuse_poses(pose_global, pose_local, self.config.alpha_global, self.config.alpha_local)
        return PoseNetOutput(
            pose=pose, pose_global=pose_global, pose_local=pose_local, pixel_pose=pixel_pose,
            uncertainty_T=u_T, uncertainty_R=u_R,
            patch_weights=torch.cat([sel_T.weights, sel_R.weights], dim=1),
            selected_pose=torch.cat([sel_T.values, sel_R.values], dim=1),
        )

    def _check_context(self, context, B: int, H: int, W: int):
        if context is None:
            if self.config.missing_context == "error":
                raise UserError(f"the {self.variant} pose network needs context features C (missing_context='error')")
            return None
        paper = (B, self.config.context_channels, stage_size(H, "firstconv"), stage_size(W, "firstconv"))
        ok = isinstance(context, torch.Tensor) and context.ndim == 4 and tuple(context.shape[:2]) == paper[:2]
        if ok:
            # C at 1/8 of a flow input d times the pose input, for an integer d >= 1
            d = max(1, round(8 * int(context.shape[2]) / H))
            ok = tuple(context.shape[2:]) == (-(-d * H // 8), -(-d * W // 8))
        if not ok:
            shape = tuple(context.shape) if isinstance(context, torch.Tensor) else type(context).__name__
            raise UserError(
                f"context must be {paper} (1/8 of a {4 * H}x{4 * W} flow input) for a {H}x{W} pose input, or the "
                f"1/8 grid of another integer multiple d of it (ceil(d*{H}/8), ceil(d*{W}/8)); got {shape}"
            )
        return context

    def _check_uncertainty(self, uncertainty, flow_input: torch.Tensor) -> torch.Tensor:
        B, _, H, W = flow_input.shape
        k = self.config.patch_size
        if H % k or W % k:
            raise UserError(f"a {H}x{W} pose input does not split into {k}x{k} selection patches")
        if uncertainty is None:
            if self.config.missing_uncertainty == "error":
                raise UserError(
                    f"the {self.variant} pose network needs an uncertainty map (missing_uncertainty='error')"
                )
            return flow_input.new_full((B, 1, H, W), self.config.uncertainty_value)
        if not isinstance(uncertainty, torch.Tensor) or tuple(uncertainty.shape) != (B, 1, H, W):
            shape = tuple(uncertainty.shape) if isinstance(uncertainty, torch.Tensor) else type(uncertainty).__name__
            raise UserError(f"uncertainty must be {(B, 1, H, W)} (U pooled to the pose input), got {shape}")
        return uncertainty.to(flow_input.dtype)

    def global_state_dict(self) -> dict[str, torch.Tensor]:
        """The encoder + global-head entries of the state dict (TartanVO's names)."""
        return {k: v for k, v in self.state_dict().items() if k.startswith(GLOBAL_PREFIXES)}

    def load_global_from(self, state_dict: Mapping[str, torch.Tensor]) -> None:
        """Stage-2 initialisation: copy the encoder and global heads from `state_dict`, a pose-network state
        dict with TartanVO's names (a stage-1 `PoseNet`, or TartanVO's `VOFlowRes`; entries outside the encoder
        and global heads are ignored). Files and prefixed checkpoints go through
        `cuvo.weights.tartanvo.posenet_state_dict` first. Every encoder/head entry must be present (strict,
        `WeightsError` otherwise); the context attention, decoder and uncertainty convolutions keep their
        current (initial) values.
        """
        if not isinstance(state_dict, Mapping):
            raise WeightsError(f"load_global_from takes a state dict (a mapping of names to tensors), got "
                               f"{type(state_dict).__name__}; read files with cuvo.weights.tartanvo.posenet_state_dict")
        donor = TartanVOPoseNet(**self.encoder_layout())
        entries = {k: v for k, v in state_dict.items() if k.startswith(GLOBAL_PREFIXES)}
        try:
            load_strict(donor, entries, what="encoder and global pose heads")
        except WeightsError as exc:
            if self.is_tartanvo_layout:
                raise
            layout = self.encoder_layout()
            raise WeightsError(
                f"{exc} (this pose network has firstconv_channels={layout['firstconv_channels']}, "
                f"stage_channels={layout['stage_channels']}, stage_blocks={layout['stage_blocks']}; TartanVO's "
                "weights fit only TartanVO's widths 32, (64, 128, 128, 256, 256), (3, 4, 6, 7, 3), and a stage-1 "
                "checkpoint only the widths it was trained with)"
            ) from None
        own = self.state_dict()
        with torch.no_grad():
            for name, value in donor.state_dict().items():
                own[name].copy_(value)
