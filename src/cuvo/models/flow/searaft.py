"""SEA-RAFT (Wang, Lipson & Deng, ECCV 2024): the flow network of CUVO, numerically the official model.

    image1, image2 (B,3,H,W) in [0,255]
      -> x = 2*img/255 - 1, padded (replicate, centred) to a multiple of 8
      -> context encoder on cat(x1, x2) -> init_conv -> split: hidden (initial state), context
      -> flow head on hidden: initial flow (directly regressed) + MoL info               [flows[0]]
      -> feature encoder on x1 and x2 -> all-pairs correlation pyramid
      -> iters x: lookup around coords0 + flow, update block (ConvNeXt), flow head: flow += delta  [flows[i]]
      -> every prediction convex-upsampled x8 and unpadded

The parameter names are the official ones (`cnet`, `init_conv`, `upsample_weight`, `flow_head`, `fnet`,
`update_block`), so the official state dicts load directly (see `cuvo.weights.load_searaft`).
"""

from __future__ import annotations

import operator
from dataclasses import dataclass

import torch
from torch import nn

from cuvo.errors import UserError
from cuvo.models.flow.config import SEARAFTConfig, searaft_config
from cuvo.models.flow.corr import CorrelationPyramid, min_grid_size
from cuvo.models.flow.extractor import ResNetEncoder
from cuvo.models.flow.padder import InputPadder
from cuvo.models.flow.update import FlowHead, UpdateBlock
from cuvo.models.flow.upsample import UpsampleWeightHead, convex_upsample


@dataclass
class FlowOutput:
    """What `SEARAFT.forward` returns.

    Attributes:
        flow: (B, 2, H, W) final flow in pixels (u along W, v along H), `flows[-1]`.
        flows: iters + 1 flows (B, 2, H, W); index 0 is the directly regressed initial flow.
        infos: iters + 1 MoL heads (B, 4, H, W): ch 0-1 mixture-weight logits, ch 2-3 raw log-scales.
        hidden: (B, dim, h, w) recurrent state after the last update, on the padded 1/8 grid
            (h, w = padded H/8, W/8); CUVO's context features C.
        context: (B, dim, h, w) second half of the context encoder output (after `init_conv`).
        pads: (left, right, top, bottom) padding applied to the input before the 1/8 grid was formed.
    """

    flow: torch.Tensor
    flows: list[torch.Tensor]
    infos: list[torch.Tensor]
    hidden: torch.Tensor
    context: torch.Tensor
    pads: tuple[int, int, int, int] = (0, 0, 0, 0)

    @property
    def info(self) -> torch.Tensor:
        """(B, 4, H, W) MoL head of the final prediction."""
        return self.infos[-1]

    def uncertainty(self, mode: str = "paper", var_max: float = 10.0) -> torch.Tensor:
        """(B, 1, H, W) MoL uncertainty of the final prediction; see `mol_uncertainty`."""
        from cuvo.models.flow.uncertainty import mol_uncertainty

        return mol_uncertainty(self.infos[-1], mode=mode, var_max=var_max)


def normalize_image(image: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) in [0, 255] -> (B, 3, H, W) in [-1, 1] (`2 * image / 255 - 1`)."""
    return 2 * (image / 255.0) - 1.0


def coords_grid(batch: int, height: int, width: int, device=None, dtype=torch.float32) -> torch.Tensor:
    """(B, 2, h, w) pixel coordinates: channel 0 = x (column), channel 1 = y (row)."""
    ys, xs = torch.meshgrid(
        torch.arange(height, device=device), torch.arange(width, device=device), indexing="ij"
    )
    return torch.stack([xs, ys], dim=0).to(dtype)[None].repeat(batch, 1, 1, 1)


class SEARAFT(nn.Module):
    """SEA-RAFT optical flow network.

    Args:
        config: a `SEARAFTConfig` or a variant name ("S", "M").
    """

    def __init__(self, config: SEARAFTConfig | str = "S"):
        super().__init__()
        self.config = config = searaft_config(config)
        encoder_args = dict(
            output_dim=config.feature_dim,
            blocks_per_stage=config.blocks_per_stage,
            initial_dim=config.initial_dim,
            block_dims=config.block_dims,
        )
        self.cnet = ResNetEncoder(input_dim=6, **encoder_args)
        self.init_conv = nn.Conv2d(config.feature_dim, config.feature_dim, 3, padding=1)
        self.upsample_weight = UpsampleWeightHead(config.dim)
        self.flow_head = FlowHead(config.dim)
        self.fnet = ResNetEncoder(input_dim=3, **encoder_args)
        self.update_block = UpdateBlock(config.corr_channels, config.dim, config.num_blocks)

    # -- entry points -------------------------------------------------------------------------------

    def forward(self, image1: torch.Tensor, image2: torch.Tensor, iters: int | None = None,
                intermediate: bool = True) -> FlowOutput:
        """Flow from image1 to image2.

        Args:
            image1, image2: (B, 3, H, W) RGB, float (or uint8) values in [0, 255].
            iters: refinement iterations (default `config.iters`, 4); 0 gives the initial flow only.
            intermediate: upsample every iteration's flow and MoL head (True, the official outputs, what the
                fine-tuning loss needs) or only the last one (False: `flows`/`infos` hold one entry each; the
                final flow, info, hidden and context are identical, and the upsampling head is skipped for
                the other iterations — about 6 % of the time at 448x640, what CUVO and the runner use).

        Returns:
            `FlowOutput` with `flow` (B,2,H,W), `flows`/`infos` (iters+1 each, or 1 with
            `intermediate=False`; full resolution, unpadded), `hidden` and `context` (B,128,h,w) on the
            padded 1/8 grid.
        """
        iters = self.check_iters(iters)
        padder = self.check_pair(image1, image2)
        image1, image2 = self.prepare_image(image1, padder), self.prepare_image(image2, padder)
        features1 = self.fnet(image1) if iters > 0 else None
        features2 = self.fnet(image2) if iters > 0 else None
        return self.estimate(image1, image2, features1, features2, padder, iters, intermediate)

    def prepare_image(self, image: torch.Tensor, padder: InputPadder) -> torch.Tensor:
        """(B, 3, H, W) in [0,255] -> normalised, padded (B, 3, H', W') in the model's dtype."""
        dtype = next(self.parameters()).dtype
        return padder.pad(normalize_image(image.to(dtype)).contiguous())

    def encode_features(self, prepared_image: torch.Tensor) -> torch.Tensor:
        """Feature encoder on a prepared image (B, 3, H', W') -> (B, 256, H'/8, W'/8)."""
        return self.fnet(prepared_image)

    def estimate(
        self,
        image1: torch.Tensor,
        image2: torch.Tensor,
        features1: torch.Tensor | None,
        features2: torch.Tensor | None,
        padder: InputPadder,
        iters: int,
        intermediate: bool = True,
    ) -> FlowOutput:
        """The network after the feature encoder (used by `forward` and by sequence mode).

        Args:
            image1, image2: prepared images (B, 3, H', W') (see `prepare_image`).
            features1, features2: their feature-encoder outputs (B, 256, H'/8, W'/8) (None when iters == 0).
            padder: the `InputPadder` of the original size.
            iters: refinement iterations.
            intermediate: upsample every iteration (True) or only the last (see `forward`).
        """
        dim = self.config.dim
        context_features = self.init_conv(self.cnet(torch.cat([image1, image2], dim=1)))
        hidden, context = torch.split(context_features, [dim, dim], dim=1)

        flows, infos = [], []
        flow_8x, info_8x, upsample_mask = self.predict(hidden, upsample=intermediate or iters == 0)
        if upsample_mask is not None:
            self._append_upsampled(flows, infos, flow_8x, info_8x, upsample_mask, padder)

        if iters > 0:
            pyramid = CorrelationPyramid(features1, features2, self.config.corr_levels, self.config.radius)
            batch, _, height, width = flow_8x.shape
            coords0 = coords_grid(batch, height, width, device=flow_8x.device, dtype=flow_8x.dtype)
        for iteration in range(iters):
            flow_8x = flow_8x.detach()
            corr = pyramid.lookup(coords0 + flow_8x)
            hidden = self.update_block(hidden, context, corr, flow_8x)
            delta_flow, info_8x, upsample_mask = self.predict(hidden, upsample=intermediate or iteration == iters - 1)
            flow_8x = flow_8x + delta_flow
            if upsample_mask is not None:
                self._append_upsampled(flows, infos, flow_8x, info_8x, upsample_mask, padder)

        return FlowOutput(flow=flows[-1], flows=flows, infos=infos, hidden=hidden.contiguous(),
                          context=context.contiguous(), pads=padder.pads)

    def predict(self, hidden: torch.Tensor, upsample: bool = True) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """hidden (B, dim, h, w) -> flow (update) (B,2,h,w), info (B,4,h,w), upsampling mask (B,576,h,w)
        (None with `upsample=False`), all in float32 (float64 in a float64 model) also under half-precision
        autocast."""
        head = self.flow_head(hidden)
        # geometry stays in (at least) float32 under half-precision autocast
        dtype = torch.promote_types(head.dtype, torch.float32)
        upsample_mask = None
        if upsample:
            upsample_mask = (0.25 * self.upsample_weight(hidden)).to(dtype)
        return head[:, :2].to(dtype), head[:, 2:].to(dtype), upsample_mask

    # -- helpers --------------------------------------------------------------------------------------

    @staticmethod
    def _append_upsampled(flows, infos, flow_8x, info_8x, upsample_mask, padder) -> None:
        flow_up, info_up = convex_upsample(flow_8x, info_8x, upsample_mask)
        flows.append(padder.unpad(flow_up))
        infos.append(padder.unpad(info_up))

    def check_iters(self, iters: int | None) -> int:
        iters = self.config.iters if iters is None else iters
        try:
            count = operator.index(iters)
        except TypeError:
            count = -1
        if isinstance(iters, bool) or count < 0:
            raise UserError(f"SEA-RAFT: iters must be an integer >= 0, got {iters!r}")
        return count

    def check_pair(self, image1: torch.Tensor, image2: torch.Tensor) -> InputPadder:
        for name, image in (("image1", image1), ("image2", image2)):
            if not isinstance(image, torch.Tensor) or image.dim() != 4 or image.shape[1] != 3:
                shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
                raise UserError(f"SEA-RAFT: {name} must be a (B,3,H,W) RGB tensor, got {shape}")
        if image1.shape != image2.shape:
            raise UserError(f"SEA-RAFT: image1 {tuple(image1.shape)} and image2 {tuple(image2.shape)} differ in shape")
        return self.padder_for(image1.shape[-2:])

    def padder_for(self, size) -> InputPadder:
        """The `InputPadder` for an (H, W) input; raises `UserError` when the input is too small."""
        padder = InputPadder(size)
        smallest = 8 * min_grid_size(self.config.corr_levels)
        height, width = padder.padded_size
        if height < smallest or width < smallest:
            raise UserError(
                f"SEA-RAFT: input {int(size[0])}x{int(size[1])} (padded {height}x{width}) is too small: the "
                f"{self.config.corr_levels}-level correlation pyramid needs at least {smallest}x{smallest} px"
            )
        return padder


def build_searaft(variant: str | SEARAFTConfig = "S") -> SEARAFT:
    """A SEA-RAFT with the official initialisation (no pretrained weights), in train mode."""
    return SEARAFT(variant)
