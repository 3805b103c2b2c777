"""SEA-RAFT's recurrent refinement: motion encoder, ConvNeXt update block and the flow/MoL head.

One iteration (see `SEARAFT.forward`):

    corr    = pyramid.lookup(coords0 + flow)                      (B, 324, h, w)
    motion  = MotionEncoder(flow, corr)                            (B, 128, h, w)  (126 features + flow)
    hidden  = UpdateBlock(hidden, context, motion)                 (B, 128, h, w)
    delta, info = FlowHead(hidden)                                 (B, 2, h, w), (B, 4, h, w)
    flow    = flow + delta
"""

from __future__ import annotations

import torch
from torch import nn

from cuvo.models.flow.conv import Conv2d, convolution, fast_path_applies
from cuvo.models.flow.convnext import ConstantChannels, ConvNextBlock
from cuvo.models.flow.derived import derived_tensor
from cuvo.models.flow.fast_path import fused_inference
from cuvo.models.flow.gemm_conv import conv3x3_by_gemm


class MotionEncoder(nn.Module):
    """Encodes the correlation windows and the current flow (official `BasicMotionEncoder`).

    corr (B, corr_channels, h, w), flow (B, 2, h, w) -> (B, dim, h, w): `dim - 2` features, then the flow.
    """

    def __init__(self, corr_channels: int = 324, dim: int = 128):
        super().__init__()
        self.convc1 = Conv2d(corr_channels, 2 * dim, 1)
        self.convc2 = Conv2d(2 * dim, dim + dim // 2, 3, padding=1)
        self.convf1 = Conv2d(2, dim, 7, padding=3)
        self.convf2 = Conv2d(dim, dim // 2, 3, padding=1)
        self.conv = Conv2d(2 * dim, dim - 2, 3, padding=1)

    def forward(self, flow: torch.Tensor, corr: torch.Tensor) -> torch.Tensor:
        """flow (B, 2, h, w), corr (B, corr_channels, h, w) -> (B, dim, h, w)."""
        # channels-last like the correlation windows, so the concatenations keep one layout
        flow = flow.contiguous(memory_format=torch.channels_last)
        corr = corr.contiguous(memory_format=torch.channels_last)
        corr_features = self.convc2(self.convc1(corr, "relu"), "relu")
        flow_features = self.convf2(self.convf1(flow, "relu"), "relu")
        features = torch.cat([corr_features, flow_features], dim=1)
        if fast_path_applies(features, self.conv):
            # inference: `conv` padded by two zero filters to all `dim` output channels (oneDNN runs 128 output
            # channels faster than 126), then the flow written into the last two: no concatenation
            motion = convolution(features, *self._padded_conv(), self.conv, "relu")
            motion[:, -2:] = flow
            return motion
        return torch.cat([self.conv(features, "relu"), flow], dim=1)

    def _padded_conv(self) -> tuple[torch.Tensor, torch.Tensor]:
        """`conv`'s weight (channels-last) and bias with two zero output channels appended."""
        def build():
            weight = torch.cat([self.conv.weight, self.conv.weight.new_zeros(2, *self.conv.weight.shape[1:])])
            return weight.contiguous(memory_format=torch.channels_last), torch.cat([self.conv.bias, self.conv.bias.new_zeros(2)])
        return derived_tensor(self.conv, "padded_to_dim", (self.conv.weight, self.conv.bias), build)


class UpdateBlock(nn.Module):
    """The recurrent cell: motion features + context refine the hidden state through ConvNeXt blocks
    (official `BasicUpdateBlock`). Each block sees `cat(hidden, context, motion)` (dim * 3 channels).

    The context is the same in every iteration of a pair: in inference, `constant_context(context)` does
    the blocks' work on it once, and `forward(..., constant=...)` reuses it (`ConvNextBlock.forward_split`).
    """

    def __init__(self, corr_channels: int = 324, dim: int = 128, num_blocks: int = 2):
        super().__init__()
        self.encoder = MotionEncoder(corr_channels, dim)
        self.refine = nn.ModuleList(ConvNextBlock(3 * dim, dim) for _ in range(num_blocks))

    def constant_context(self, context: torch.Tensor) -> list[ConstantChannels] | None:
        """Each ConvNeXt block's precomputed work on `context` (B, dim, h, w) for `forward`; None where the
        inference fast paths do not apply (autograd, autocast, another dtype or device)."""
        if not fused_inference(context, self.refine[0].final.weight):
            return None
        dim = context.shape[1]  # the context follows the hidden state's dim channels in each block's input
        return [block.constant_channels(context, start=dim) for block in self.refine]

    def forward(self, hidden: torch.Tensor, context: torch.Tensor, corr: torch.Tensor, flow: torch.Tensor,
                constant: list[ConstantChannels] | None = None) -> torch.Tensor:
        """hidden, context (B, dim, h, w), corr (B, corr_channels, h, w), flow (B, 2, h, w) -> new hidden.

        `constant`: `constant_context(context)` of this same context, or None (the blocks then run on the
        concatenated input, as in training)."""
        dim = hidden.shape[1]
        motion = self.encoder(flow, corr)
        if constant is not None and fused_inference(hidden, self.refine[0].final.weight):
            for block, context_part in zip(self.refine, constant):
                hidden = block.forward_split(hidden, context_part, motion)
            return hidden
        x = torch.cat([hidden, context, motion], dim=1)
        for k, block in enumerate(self.refine):
            if k > 0:
                if torch.is_grad_enabled():  # autograd keeps the previous block's input: a new tensor
                    x = torch.cat([hidden, x[:, dim:]], dim=1)
                else:  # inference: overwrite the hidden-state channels of the same buffer
                    x[:, :dim] = hidden
            hidden = block(x)
        return hidden


class FlowHead(nn.Sequential):
    """hidden (B, dim, h, w) -> (B, 6, h, w): flow (update) 2 channels, MoL weight logits 2, raw log-scales 2.

    A `Sequential` of conv3x3 -> ReLU -> conv3x3 so the parameter names are the official `flow_head.0/2`.
    """

    def __init__(self, dim: int = 128):
        super().__init__(
            Conv2d(dim, 2 * dim, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(2 * dim, 6, 3, padding=1),
        )

    def forward(self, hidden: torch.Tensor) -> torch.Tensor:
        """(B, dim, h, w) -> (B, 6, h, w)."""
        features = self[0](hidden, "relu")  # the ReLU (self[1]) applied inside the convolution
        output = self[2]
        if fused_inference(features, output.weight):  # 6 output channels: faster as one GEMM (gemm_conv)
            return conv3x3_by_gemm(features, output.weight, output.bias)
        return output(features)
