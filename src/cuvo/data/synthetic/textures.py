"""Surface textures for the synthetic world: real photographs mixed with procedural noise, mip-mapped.

A `TextureBank` holds a few square RGB textures (values in [0,255], float32) drawn for one sequence from a
seeded numpy Generator, each with its full mip pyramid (2x2 box filter down to 1x1) packed into one flat
atlas, and samples them with trilinear filtering and mirrored repeat (so photo crops tile without seams).

Photographs come from scikit-image's bundled data (no download): astronaut, coffee, chelsea, rocket, the
Hubble deep field, an immunohistochemistry slide, the Middlebury motorcycle (RGB) and brick, grass, gravel,
camera, coins, moon, page, text, cell (grey, tinted here). Procedural kinds: fractal value noise coloured
with a small palette, bricks, tiles, wood-like stripes. Every texture is normalised to a mean near 128 and a
contrast typical of real images.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np
import torch

TEX_SIZE = 256
"""Edge length of every texture at mip level 0 (texels)."""

RGB_PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "hubble_deep_field", "immunohistochemistry", "motorcycle")
GREY_PHOTOS = ("brick", "grass", "gravel", "camera", "coins", "moon", "page", "text", "cell")

# which photos suit which surface kind (procedural kinds are mixed into every kind)
_KIND_PHOTOS = {
    "ground": ("gravel", "grass", "brick", "moon", "coins"),
    "floor": ("gravel", "brick", "grass", "coins", "moon"),
    "wall": ("brick", "gravel", "page", "text", "cell", "coffee", "moon"),
    "ceiling": ("moon", "gravel", "cell", "page"),
    "object": RGB_PHOTOS + ("brick", "grass", "gravel", "camera", "coins", "page", "text"),
    "poster": RGB_PHOTOS + ("camera", "page", "text", "coins"),
    "facade": ("brick", "gravel", "page", "text", "moon", "coffee", "rocket"),
}
_KIND_PROCEDURAL = {
    "ground": ("noise", "tiles", "noise"),
    "floor": ("wood", "tiles", "noise"),
    "wall": ("bricks", "noise", "tiles"),
    "ceiling": ("noise", "tiles"),
    "object": ("noise", "bricks", "tiles", "wood"),
    "poster": (),
    "facade": ("bricks", "tiles", "noise"),
}
TEXTURE_KINDS = tuple(_KIND_PHOTOS)


@functools.lru_cache(maxsize=None)
def load_photo(name: str) -> np.ndarray:
    """A bundled scikit-image photograph as (H,W,3) uint8 RGB (grey images are replicated to 3 channels)."""
    import skimage.data

    if name == "motorcycle":
        image = skimage.data.stereo_motorcycle()[0]
    else:
        image = getattr(skimage.data, name)()
    image = np.asarray(image)
    if image.dtype == bool:
        image = image.astype(np.uint8) * 255
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    return np.ascontiguousarray(image[..., :3].astype(np.uint8))


def fractal_noise(rng: np.random.Generator, size: int = TEX_SIZE, octaves: int = 5, base: int = 4,
                  persistence: float = 0.55) -> np.ndarray:
    """(size,size) float32 multi-octave value noise with zero mean and unit standard deviation."""
    out = np.zeros((size, size), np.float32)
    amp, cells = 1.0, base
    for _ in range(octaves):
        grid = rng.standard_normal((cells + 1, cells + 1)).astype(np.float32)
        out += amp * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
        amp *= persistence
        cells *= 2
        if cells > size:
            break
    out -= out.mean()
    return out / max(float(out.std()), 1e-6)


def _palette(rng: np.random.Generator, n: int = 3) -> np.ndarray:
    """n random RGB colours (n,3) in [0,255], around a random hue with muted saturation."""
    base = rng.uniform(40, 220, size=3)
    cols = [base + rng.normal(0, 35, size=3) for _ in range(n)]
    return np.clip(np.array(cols), 5, 250).astype(np.float32)


def _colourise(t: np.ndarray, colours: np.ndarray) -> np.ndarray:
    """Map a scalar field (any range) through a palette of colours by its rank-normalised value."""
    lo, hi = np.percentile(t, [2, 98])
    x = np.clip((t - lo) / max(hi - lo, 1e-6), 0, 1) * (len(colours) - 1)
    i = np.minimum(x.astype(int), len(colours) - 2)
    f = (x - i)[..., None]
    return colours[i] * (1 - f) + colours[i + 1] * f


def _bricks(rng: np.random.Generator, size: int) -> np.ndarray:
    rows = int(rng.integers(4, 12))
    per_row = int(rng.integers(2, 6))
    h = size / rows
    w = size / per_row
    mortar = rng.uniform(0.04, 0.12)
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    row = np.floor(y / h)
    xs = x + (row % 2) * w / 2
    col = np.floor(xs / w)
    fy, fx = (y / h) % 1.0, (xs / w) % 1.0
    is_mortar = (fy < mortar) | (fx < mortar * h / w)
    base = _palette(rng, 1)[0]
    ids = (row * 31 + col * 17).astype(np.int64) % 97
    jitter = rng.normal(0, 18, size=(97, 3)).astype(np.float32)
    img = base + jitter[ids]
    mortar_col = np.clip(base * rng.uniform(0.4, 1.4) + 40, 0, 255)
    img[is_mortar] = mortar_col
    img *= (1 + 0.18 * fractal_noise(rng, size, base=8))[..., None]
    return img


def _tiles(rng: np.random.Generator, size: int) -> np.ndarray:
    n = int(rng.integers(2, 9))
    cell = size / n
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    gy, gx = np.floor(y / cell), np.floor(x / cell)
    grout = ((y / cell) % 1.0 < 0.05) | ((x / cell) % 1.0 < 0.05)
    a, b = _palette(rng, 2)
    checker = ((gy + gx) % 2)[..., None]
    img = a * checker + b * (1 - checker) if rng.random() < 0.5 else np.broadcast_to(a, (size, size, 3)).copy()
    ids = (gy * 13 + gx * 7).astype(np.int64) % 61
    img = img + rng.normal(0, 10, size=(61, 3)).astype(np.float32)[ids]
    img[grout] = np.clip(a * 0.5 + 30, 0, 255)
    img *= (1 + 0.12 * fractal_noise(rng, size, base=6))[..., None]
    return img


def _wood(rng: np.random.Generator, size: int) -> np.ndarray:
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    warp = fractal_noise(rng, size, base=3, octaves=3)
    freq = rng.uniform(6, 20)
    t = np.sin(2 * np.pi * (freq * y + 0.6 * warp)) + 0.35 * fractal_noise(rng, size, base=16, octaves=3)
    return _colourise(t, _palette(rng, 3))


def _noise_texture(rng: np.random.Generator, size: int) -> np.ndarray:
    t = fractal_noise(rng, size, base=int(rng.integers(2, 9)), persistence=rng.uniform(0.45, 0.7))
    return _colourise(t, _palette(rng, int(rng.integers(2, 5))))


_PROCEDURAL = {"bricks": _bricks, "tiles": _tiles, "wood": _wood, "noise": _noise_texture}


def _photo_texture(rng: np.random.Generator, name: str, size: int, crop_fraction: tuple[float, float]) -> np.ndarray:
    photo = load_photo(name).astype(np.float32)
    H, W = photo.shape[:2]
    side = int(min(H, W) * rng.uniform(*crop_fraction))
    side = max(side, 16)
    y0 = int(rng.integers(0, H - side + 1))
    x0 = int(rng.integers(0, W - side + 1))
    crop = photo[y0:y0 + side, x0:x0 + side]
    interp = cv2.INTER_AREA if side > size else cv2.INTER_CUBIC
    img = cv2.resize(crop, (size, size), interpolation=interp)
    if name in GREY_PHOTOS:  # tint grey photographs
        img = img * (_palette(rng, 1)[0] / 128.0)
    else:  # mild colour jitter of colour photographs
        img = img * rng.uniform(0.8, 1.2, size=3).astype(np.float32)
    if rng.random() < 0.5:
        img = img[:, ::-1]
    if rng.random() < 0.5:
        img = np.rot90(img, int(rng.integers(1, 4)))
    return np.ascontiguousarray(img)


def _normalise(img: np.ndarray, rng: np.random.Generator, contrast: tuple[float, float] = (28.0, 55.0)) -> np.ndarray:
    """Rescale to a mean near 128 and a luminance standard deviation drawn from `contrast`."""
    lum = img.mean(axis=2)
    std = max(float(lum.std()), 1e-3)
    target = rng.uniform(*contrast)
    scale = min(target / std, 3.0)
    mean = img.reshape(-1, 3).mean(0)
    out = (img - mean) * scale + mean * (rng.uniform(105, 150) / max(float(mean.mean()), 1.0))
    return np.clip(out, 0, 255).astype(np.float32)


def make_texture(rng: np.random.Generator, kind: str = "object", size: int = TEX_SIZE) -> tuple[np.ndarray, str]:
    """One (size,size,3) float32 texture for a surface `kind` and a short description of its recipe."""
    if kind not in _KIND_PHOTOS:
        raise ValueError(f"unknown texture kind {kind!r}; expected one of {TEXTURE_KINDS}")
    procedural = _KIND_PROCEDURAL[kind]
    use_photo = not procedural or rng.random() < 0.65
    if use_photo:
        name = str(rng.choice(_KIND_PHOTOS[kind]))
        crop = (0.85, 1.0) if kind == "poster" else (0.3, 0.9)
        img = _photo_texture(rng, name, size, crop)
        recipe = f"photo:{name}"
        mix = 0.0 if kind == "poster" else rng.uniform(0.0, 0.45)
        if mix > 0:  # mix with procedural noise, multiplicatively (keeps the photo's structure)
            img = img * (1 + mix * 0.5 * fractal_noise(rng, size, base=int(rng.integers(2, 8))))[..., None]
            recipe += f"+noise{mix:.2f}"
    else:
        name = str(rng.choice(procedural))
        img = _PROCEDURAL[name](rng, size)
        recipe = f"procedural:{name}"
    return _normalise(img, rng, (35.0, 60.0) if kind == "poster" else (25.0, 55.0)), recipe


def make_cloud_texture(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """(size,size,3) cloud layer: white blobs (values ~255) over 0, as a coverage-weighted colour."""
    t = fractal_noise(rng, size, base=3, octaves=5, persistence=0.55)
    cover = rng.uniform(-0.6, 0.9)
    alpha = np.clip((t - cover) * 1.2, 0, 1)
    return np.repeat((alpha * 255)[..., None], 3, axis=2).astype(np.float32)


def mip_pyramid(img: np.ndarray) -> list[np.ndarray]:
    """Mip levels of a square power-of-two (S,S,3) image: 2x2 box averages down to 1x1."""
    levels = [img.astype(np.float32)]
    while levels[-1].shape[0] > 1:
        p = levels[-1]
        s = p.shape[0] // 2
        levels.append(p.reshape(s, 2, s, 2, 3).mean(axis=(1, 3)))
    return levels


def _mirror(i: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
    """Mirrored-repeat index: ... 1 0 | 0 1 ... S-1 | S-1 ... 0 | 0 ... (period 2S)."""
    m = torch.remainder(i, 2 * size)
    return torch.where(m >= size, 2 * size - 1 - m, m)


@dataclass
class TextureBank:
    """Mip-mapped textures packed in one atlas, sampled with trilinear filtering and mirrored repeat."""

    atlas: torch.Tensor
    """(M,3) float32 texels of all levels of all textures."""
    base: torch.Tensor
    """(T,L) int64 offset of level l of texture t in `atlas`."""
    size: int
    recipes: list[str]

    def __post_init__(self):
        levels = self.base.shape[1]
        self._level_size = torch.tensor([self.size >> l for l in range(levels)], dtype=torch.int64)
        self._level_scale = torch.tensor([2.0 ** -l for l in range(levels)], dtype=torch.float32)

    @property
    def levels(self) -> int:
        return self.base.shape[1]

    @classmethod
    def from_images(cls, images: list[np.ndarray], recipes: list[str] | None = None) -> "TextureBank":
        size = images[0].shape[0]
        if any(im.shape != (size, size, 3) for im in images) or size & (size - 1):
            raise ValueError("textures must all be (S,S,3) with S a power of two")
        chunks, base, offset = [], [], 0
        for im in images:
            row = []
            for level in mip_pyramid(im):
                row.append(offset)
                chunks.append(level.reshape(-1, 3))
                offset += level.shape[0] * level.shape[1]
            base.append(row)
        atlas = torch.from_numpy(np.concatenate(chunks).astype(np.float32))
        return cls(atlas, torch.tensor(base, dtype=torch.int64), size, list(recipes or [""] * len(images)))

    def _bilinear(self, tex: torch.Tensor, tu: torch.Tensor, tv: torch.Tensor, level: torch.Tensor) -> torch.Tensor:
        S = self._level_size[level]
        scale = self._level_scale[level]
        x = tu * scale - 0.5
        y = tv * scale - 0.5
        x0f, y0f = torch.floor(x), torch.floor(y)
        fx, fy = (x - x0f).unsqueeze(1), (y - y0f).unsqueeze(1)
        x0, y0 = x0f.long(), y0f.long()
        xa, xb = _mirror(x0, S), _mirror(x0 + 1, S)
        ya, yb = _mirror(y0, S) * S, _mirror(y0 + 1, S) * S
        b = self.base[tex, level]
        atlas = self.atlas
        c00, c01 = atlas[b + ya + xa], atlas[b + ya + xb]
        c10, c11 = atlas[b + yb + xa], atlas[b + yb + xb]
        top = c00 + (c01 - c00) * fx
        bottom = c10 + (c11 - c10) * fx
        return top + (bottom - top) * fy

    def sample(self, tex: torch.Tensor, tu: torch.Tensor, tv: torch.Tensor, lod: torch.Tensor) -> torch.Tensor:
        """Colours (P,3) of textures `tex` (P,) at level-0 texel coordinates (tu, tv) (P,), level of detail
        `lod` (P,) (0 = full resolution; fractional levels blend two mip levels)."""
        lod = lod.clamp(0, self.levels - 1)
        l0 = lod.floor().long()
        l1 = (l0 + 1).clamp(max=self.levels - 1)
        w = (lod - l0).unsqueeze(1)
        c0 = self._bilinear(tex, tu, tv, l0)
        c1 = self._bilinear(tex, tu, tv, l1)
        return c0 + (c1 - c0) * w
