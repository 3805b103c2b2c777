"""Weight initialisation of the pose network trained from scratch.

TartanVO's network has no normalisation layers. With PyTorch's default init (Kaiming-uniform with a = √5,
a variance gain of 1/3 per layer) the input's contribution shrinks about threefold per convolution, so after
the ~40 convolutions of the encoder the pose output hardly depends on the flow: measured at init on 112x160
synthetic flow, the batch spread of the layer5 features is 1e-3 of their mean, and the rotation loss does not
move in 300 steps. "he" keeps the signal: Kaiming-normal weights for ReLU (gain 2, fan-in), zero biases, and
the second convolution of each residual block set to zero, so every block starts as its shortcut (the
zero-init residual of Goyal et al. 2017). Loading trained weights replaces all of this.
"""

from __future__ import annotations

from torch import nn

from cuvo.models.pose.blocks import ResidualBlock

WEIGHT_INITS = ("he", "pytorch")
"""`PoseNetConfig.weight_init` choices: "he" (above) or "pytorch" (the defaults, as the official code)."""


def init_pose_weights(modules, scheme: str = "he") -> None:
    """Initialise the convolutions and linear layers of `modules` (an iterable of nn.Module) in place."""
    if scheme not in WEIGHT_INITS:
        raise ValueError(f"weight_init must be one of {WEIGHT_INITS}, got {scheme!r}")
    if scheme == "pytorch":
        return
    for module in modules:
        for m in module.modules():
            if isinstance(m, (nn.Conv2d, nn.Linear)):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        for m in module.modules():
            if isinstance(m, ResidualBlock):
                nn.init.zeros_(m.conv2.weight)
