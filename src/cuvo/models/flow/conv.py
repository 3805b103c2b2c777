"""`Conv2d`: `nn.Conv2d` with an optional fused ReLU, run by oneDNN's fused kernel in CPU float32 inference.

The refinement's convolutions (motion encoder, flow and upsampling heads, `init_conv`) read channels-last
activations. Through `F.conv2d` each call then copies its NCHW weight to channels-last and the ReLU after it
is another pass over the output. In inference this class keeps a channels-last copy of the weight
(`cuvo.models.flow.derived`: made again whenever the parameter changes) and calls
`mkldnn._convolution_pointwise` with the ReLU applied as the output is written — about 1 ms per call at
448x640 (docs/searaft.md, Speed). Same parameters and names as `nn.Conv2d`; with autograd, autocast, another
dtype or device, or NCHW input it is `nn.Conv2d` followed by `F.relu`. Equal up to float rounding (tested).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from cuvo.models.flow.convnext import fused_inference
from cuvo.models.flow.derived import derived_tensor

ACTIVATIONS = ("none", "relu")


class Conv2d(nn.Conv2d):
    """`nn.Conv2d`; `forward(x, activation="relu")` gives `relu(conv(x))`."""

    def forward(self, x: torch.Tensor, activation: str = "none") -> torch.Tensor:
        """(B, in, H, W) -> (B, out, H', W'); `activation` "none" or "relu"."""
        if activation not in ACTIVATIONS:
            raise ValueError(f"Conv2d: activation must be one of {ACTIVATIONS}, got {activation!r}")
        if (fused_inference(x, self.weight) and x.is_contiguous(memory_format=torch.channels_last)
                and self.padding_mode == "zeros" and not isinstance(self.padding, str)):
            return torch.ops.mkldnn._convolution_pointwise(
                x, self._channels_last_weight(), self.bias, list(self.padding), list(self.stride),
                list(self.dilation), self.groups, activation, [], "")
        y = super().forward(x)
        return F.relu(y) if activation == "relu" else y

    def _channels_last_weight(self) -> torch.Tensor:
        return derived_tensor(self, "channels_last_weight", (self.weight,),
                              lambda: self.weight.detach().contiguous(memory_format=torch.channels_last))
