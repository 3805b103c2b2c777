"""Real-camera photometric effects for image pairs: the look of real frames on rendered ones.

Rendered frames are clean colour images under constant light. Real odometry frames are often grayscale
(KITTI's `image_0`), noisy, slightly blurred, darker at the corners, and their exposure changes between two
frames. `CameraEffects.apply(image1, image2, generator)` draws one set of effects per pair from a seeded
`torch.Generator` and applies it to both frames. No effect moves a pixel, so ground-truth flow, masks and
poses stay exact; the pair is returned as new tensors and the inputs are left untouched.

Effects, in the order a camera applies them:
- vignetting, the same for both frames (it belongs to the lens): gain `1 - k r^2`, r = 1 at the corners;
- exposure and gamma per frame around a shared level (auto-exposure drifting between frames);
- colour balance (shared per-channel gains), or grayscale for the whole pair;
- Gaussian blur per frame (defocus / small motion blur);
- sensor noise per frame: signal-dependent shot noise plus read noise, then rounding to 8 bits.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class CameraEffects:
    """Ranges of the per-pair photometric effects (images in [0, 255])."""

    grayscale_p: float = 0.4
    """Probability that the pair becomes grayscale (luminance copied to the three channels)."""
    vignetting_max: float = 0.4
    """Largest corner darkening k of the gain `1 - k r^2` (drawn uniformly in [0, k])."""
    exposure_log_std: float = 0.25
    """Std of the shared log exposure gain."""
    exposure_log_delta: float = 0.08
    """Std of each frame's log gain around the shared one (exposure change between the frames)."""
    gamma_range: tuple[float, float] = (0.8, 1.25)
    """Range of the shared gamma; each frame adds a change of std `gamma_delta`."""
    gamma_delta: float = 0.03
    """Std of each frame's gamma change."""
    colour_log_std: float = 0.08
    """Std of the shared per-channel log gains (white balance) of colour pairs."""
    blur_p: float = 0.3
    """Probability per frame of a Gaussian blur."""
    blur_sigma: tuple[float, float] = (0.3, 1.2)
    """Range of the blur's sigma (pixels)."""
    read_noise: tuple[float, float] = (0.0, 3.0)
    """Range of the read-noise std (grey levels), drawn per pair."""
    shot_noise: tuple[float, float] = (0.0, 0.08)
    """Range of the shot-noise factor a: variance a * intensity (grey levels), drawn per pair."""

    def apply(self, image1: torch.Tensor, image2: torch.Tensor,
              generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """Apply one draw of effects to a pair.

        Args:
            image1, image2: (3, H, W) or (B, 3, H, W) float in [0, 255]; a batch gets one draw per pair.
            generator: the source of every random choice.

        Returns:
            The transformed pair, same shapes, float32 in [0, 255] (new tensors).
        """
        if image1.shape != image2.shape or image1.dim() not in (3, 4) or image1.shape[-3] != 3:
            raise ValueError(f"expected two (3,H,W) or (B,3,H,W) images of one shape, got "
                             f"{tuple(image1.shape)} and {tuple(image2.shape)}")
        if image1.dim() == 3:
            out1, out2 = self.apply(image1[None], image2[None], generator)
            return out1[0], out2[0]
        pairs = [self._apply_pair(image1[b].float(), image2[b].float(), generator) for b in range(image1.shape[0])]
        return torch.stack([p[0] for p in pairs]), torch.stack([p[1] for p in pairs])

    def _apply_pair(self, image1: torch.Tensor, image2: torch.Tensor, g: torch.Generator):
        _, H, W = image1.shape
        grey = _uniform(g) < self.grayscale_p
        k = _uniform(g) * self.vignetting_max
        ys = torch.linspace(-1.0, 1.0, H).view(H, 1)
        xs = torch.linspace(-1.0, 1.0, W).view(1, W)
        vignette = 1.0 - k * (xs**2 + ys**2) / 2.0
        log_gain = _normal(g) * self.exposure_log_std
        gamma = self.gamma_range[0] + _uniform(g) * (self.gamma_range[1] - self.gamma_range[0])
        colour = torch.exp(torch.randn(3, generator=g) * self.colour_log_std).view(3, 1, 1)
        read_std = _between(g, self.read_noise)
        shot_a = _between(g, self.shot_noise)
        out = []
        for image in (image1, image2):
            x = image / 255.0
            if grey:
                x = (0.299 * x[0] + 0.587 * x[1] + 0.114 * x[2]).expand(3, H, W)
            else:
                x = x * colour
            frame_gain = torch.exp(torch.tensor(log_gain + _normal(g) * self.exposure_log_delta))
            frame_gamma = gamma + _normal(g) * self.gamma_delta
            x = (x * vignette * frame_gain).clamp(0.0, 1.0) ** frame_gamma * 255.0
            if _uniform(g) < self.blur_p:
                x = _gaussian_blur(x, _between(g, self.blur_sigma))
            std = torch.sqrt(read_std**2 + shot_a * x.clamp(min=0.0))
            noise = torch.randn(x.shape if not grey else (1, H, W), generator=g)
            x = x + std * noise  # a grey camera has one sensor value per pixel
            out.append(x.round().clamp(0.0, 255.0))
        return out[0], out[1]


def _uniform(g: torch.Generator) -> float:
    return float(torch.rand((), generator=g))


def _normal(g: torch.Generator) -> float:
    return float(torch.randn((), generator=g))


def _between(g: torch.Generator, bounds: tuple[float, float]) -> float:
    return bounds[0] + _uniform(g) * (bounds[1] - bounds[0])


def _gaussian_blur(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """Separable Gaussian blur of a (C, H, W) image, edges replicated."""
    radius = max(1, int(3.0 * sigma + 0.5))
    t = torch.arange(-radius, radius + 1, dtype=x.dtype)
    kernel = torch.exp(-0.5 * (t / sigma) ** 2)
    kernel = kernel / kernel.sum()
    C = x.shape[0]
    y = F.pad(x[None], (radius, radius, 0, 0), mode="replicate")
    y = F.conv2d(y, kernel.view(1, 1, 1, -1).expand(C, 1, 1, -1), groups=C)
    y = F.pad(y, (0, 0, radius, radius), mode="replicate")
    y = F.conv2d(y, kernel.view(1, 1, -1, 1).expand(C, 1, -1, 1), groups=C)
    return y[0]
