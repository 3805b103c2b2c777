"""SEA-RAFT's refinement (`cuvo.models.flow.update`, `convnext`, `upsample`) for inference, on the modules'
own parameters.

- The context is the same in every iteration of a pair: `constant_context` does each ConvNeXt block's
  work on it once (its depthwise convolution and its term of `final`), and `update` runs the blocks on
  the hidden state and the motion features with it; the concatenated input is never formed.
- In a ConvNeXt block `final` is linear and the residual sum is read by nothing else, so
      final(x + gamma*(e W2^T + b2)) = x Wf^T + e (Wf diag(gamma) W2)^T + (bf + Wf (gamma*b2)):
  the dim-wide sum is never formed and the expanded activations e meet an (output_dim x 4*output_dim)
  weight instead of a (dim x 4*output_dim) one (3x fewer multiply-adds in that GEMM).
- The motion encoder's last convolution is padded by two zero filters to all `dim` output channels
  (oneDNN runs 128 output channels faster than 126) and the flow is written into the last two.
- The flow head's 6-channel output convolution runs as one GEMM and nine shifted sums in float32
  (`gemm_conv`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from cuvo.models.flow.accelerate.derived import derived_tensor
from cuvo.models.flow.accelerate.gemm_conv import conv3x3_by_gemm
from cuvo.models.flow.accelerate.kernels import cast_parameter, conv, conv_weight, convolution, linear_gelu, onednn_applies
from cuvo.models.flow.accelerate.precision import Precision
from cuvo.models.flow.convnext import ConvNextBlock
from cuvo.models.flow.update import FlowHead, MotionEncoder, UpdateBlock
from cuvo.models.flow.upsample import UpsampleWeightHead


@dataclass(frozen=True)
class ConstantChannels:
    """A `ConvNextBlock`'s work on input channels that stay the same across calls, done once."""

    start: int
    """Index of the first of these channels in the block's input."""
    dwconv: torch.Tensor
    """(B, n, H, W) channels-last: their depthwise-convolution output, bias included."""
    final: torch.Tensor
    """(B*H*W, output_dim): their term of `final`, plus the block's whole output bias."""


def _composed(block: ConvNextBlock, precision: Precision) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """`final`'s weight (output_dim, dim), `final` composed with the layer-scaled pwconv2 (output_dim,
    4*output_dim) and the whole output bias (output_dim,), in `precision` (composed in float32); cached."""
    sources = (block.final.weight, block.final.bias, block.pwconv2.weight, block.pwconv2.bias, block.gamma)

    def build():
        final_weight = block.final.weight.flatten(1)
        composed = final_weight @ (block.pwconv2.weight * block.gamma[:, None])
        bias = torch.addmv(block.final.bias, final_weight, block.gamma * block.pwconv2.bias)
        return precision.cast(final_weight), precision.cast(composed), precision.cast(bias)

    return derived_tensor(block, f"composed/{precision.key}", sources, build)


def _depthwise(block: ConvNextBlock, x: torch.Tensor, start: int, precision: Precision) -> torch.Tensor:
    """`dwconv` on the input channels `start : start + x.shape[1]`, given as x (B, n, H, W)."""
    channels = x.shape[1]
    weight = cast_parameter(block.dwconv, "weight", block.dwconv.weight, precision)[start:start + channels]
    bias = cast_parameter(block.dwconv, "bias", block.dwconv.bias, precision)[start:start + channels]
    return precision.round_(F.conv2d(x, weight, bias, padding=block.dwconv.padding, groups=channels))


def constant_channels(block: ConvNextBlock, constant: torch.Tensor, start: int, precision: Precision) -> ConstantChannels:
    """Precompute the block's work on input channels `start : start + n` that are `constant` (B, n, H, W)."""
    channels = constant.shape[1]
    if not (0 <= start and start + channels <= block.dwconv.in_channels):
        raise ValueError(f"constant_channels: channels {start}..{start + channels} are not within the block's "
                         f"{block.dwconv.in_channels}")
    constant = constant.contiguous(memory_format=torch.channels_last)
    final_weight, _, bias = _composed(block, precision)
    term = torch.addmm(bias, constant.permute(0, 2, 3, 1).reshape(-1, channels), final_weight[:, start:start + channels].t())
    # kept in float32 where it is emulated; natively the sum below accumulates into this bf16 term
    return ConstantChannels(start, _depthwise(block, constant, start, precision), precision.round_(term))


def block_split(block: ConvNextBlock, before: torch.Tensor, constant: ConstantChannels, after: torch.Tensor,
                precision: Precision) -> torch.Tensor:
    """`block(cat([before, constant channels, after], dim=1))` (B, output_dim, H, W), channels-last, with
    the constant channels' work taken from `constant`.

    The depthwise convolution runs per slice: besides skipping the constant one, oneDNN's kernel is about
    2x faster per channel on 128 channels than on SEA-RAFT's 384."""
    split = before.shape[1]
    if split != constant.start or split + constant.dwconv.shape[1] + after.shape[1] != block.dwconv.in_channels:
        raise ValueError(f"block_split: {split} + {constant.dwconv.shape[1]} + {after.shape[1]} channels do not "
                         f"match the block's {block.dwconv.in_channels} with the constant slice at {constant.start}")
    before = before.contiguous(memory_format=torch.channels_last)
    after = after.contiguous(memory_format=torch.channels_last)
    batch, _, height, width = before.shape
    start_after = split + constant.dwconv.shape[1]
    depthwise = torch.cat([_depthwise(block, before, 0, precision), constant.dwconv,
                           _depthwise(block, after, start_after, precision)], dim=1)
    norm_weight = cast_parameter(block.norm, "weight", block.norm.weight, precision)
    norm_bias = cast_parameter(block.norm, "bias", block.norm.bias, precision)
    normed = precision.round_(F.layer_norm(depthwise.permute(0, 2, 3, 1), block.norm.normalized_shape, norm_weight,
                                           norm_bias, block.norm.eps))
    pw1_weight = cast_parameter(block.pwconv1, "weight", block.pwconv1.weight, precision)
    pw1_bias = cast_parameter(block.pwconv1, "bias", block.pwconv1.bias, precision)
    expanded = linear_gelu(normed, pw1_weight, pw1_bias, precision)
    final_weight, composed, _ = _composed(block, precision)
    out = torch.addmm(constant.final, expanded.reshape(-1, expanded.shape[-1]), composed.t())
    out.addmm_(before.permute(0, 2, 3, 1).reshape(-1, split), final_weight[:, :split].t())
    out.addmm_(after.permute(0, 2, 3, 1).reshape(-1, after.shape[1]), final_weight[:, start_after:].t())
    return precision.round_(out).view(batch, height, width, -1).permute(0, 3, 1, 2)


def motion_features(encoder: MotionEncoder, flow: torch.Tensor, corr: torch.Tensor, precision: Precision) -> torch.Tensor:
    """`encoder(flow, corr)`: flow (B, 2, h, w), corr (B, corr_channels, h, w) in float32 -> (B, dim, h, w)
    in `precision`, channels-last."""
    flow = precision.cast(flow).contiguous(memory_format=torch.channels_last)
    corr = precision.cast(corr).contiguous(memory_format=torch.channels_last)
    corr_features = conv(encoder.convc2, conv(encoder.convc1, corr, precision, "relu"), precision, "relu")
    flow_features = conv(encoder.convf2, conv(encoder.convf1, flow, precision, "relu"), precision, "relu")
    features = torch.cat([corr_features, flow_features], dim=1)
    weight, bias = conv_weight(encoder.conv, precision, pad_outputs=flow.shape[1])
    motion = convolution(features, weight, bias, encoder.conv, precision, "relu")
    motion[:, -flow.shape[1]:] = flow
    return motion


def constant_context(update_block: UpdateBlock, context: torch.Tensor, precision: Precision) -> list[ConstantChannels]:
    """Each ConvNeXt block's precomputed work on `context` (B, dim, h, w) (in `precision`) for `update`."""
    dim = context.shape[1]  # the context follows the hidden state's dim channels in each block's input
    return [constant_channels(block, context, dim, precision) for block in update_block.refine]


def update(update_block: UpdateBlock, hidden: torch.Tensor, constant: list[ConstantChannels], corr: torch.Tensor,
           flow: torch.Tensor, precision: Precision) -> torch.Tensor:
    """`update_block(hidden, context, corr, flow)` with `constant = constant_context(update_block, context)`:
    hidden (B, dim, h, w) in `precision`, corr and flow in float32 -> new hidden in `precision`."""
    motion = motion_features(update_block.encoder, flow, corr, precision)
    for block, context_part in zip(update_block.refine, constant):
        hidden = block_split(block, hidden, context_part, motion, precision)
    return hidden


def flow_head(head: FlowHead, hidden: torch.Tensor, precision: Precision) -> torch.Tensor:
    """`head(hidden)`: (B, dim, h, w) -> (B, 6, h, w) float32; the matrix work in `precision`."""
    hidden = precision.cast(hidden).contiguous(memory_format=torch.channels_last)
    features = conv(head[0], hidden, precision, "relu")
    output = head[2]
    if not precision.reduced and onednn_applies(features):  # 6 output channels: faster as one GEMM
        return conv3x3_by_gemm(features, output.weight, output.bias)
    return conv(output, features, precision).float()


def upsample_logits(head: UpsampleWeightHead, hidden: torch.Tensor, precision: Precision) -> torch.Tensor:
    """`head(hidden)`: (B, dim, h, w) -> (B, 576, h, w) float32; the matrix work in `precision`."""
    hidden = precision.cast(hidden).contiguous(memory_format=torch.channels_last)
    return conv(head[2], conv(head[0], hidden, precision, "relu"), precision).float()
