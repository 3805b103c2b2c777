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
import torch.nn.functional as F

TEX_SIZE = 256
"""Edge length of every texture at mip level 0 (texels)."""

RGB_PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "hubble_deep_field", "immunohistochemistry", "motorcycle")
GREY_PHOTOS = ("brick", "grass", "gravel", "camera", "coins", "moon", "page", "text", "cell")

# which photos suit which surface kind (procedural kinds are mixed into every kind)
_KIND_PHOTOS = {
    "ground": ("gravel", "grass", "gravel", "grass", "brick"),
    "floor": ("gravel", "brick", "grass", "page"),
    "wall": ("brick", "gravel", "page", "text", "cell", "coffee", "moon"),
    "ceiling": ("moon", "gravel", "cell", "page"),
    "object": RGB_PHOTOS + ("brick", "grass", "gravel", "camera", "coins", "page", "text"),
    "poster": RGB_PHOTOS + ("camera", "page", "text", "coins"),
    "facade": ("brick", "gravel", "page", "text", "moon", "coffee", "rocket"),
}
_KIND_PROCEDURAL = {
    "ground": ("noise", "noise", "tiles"),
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


# natural base hues (degrees) and how often they are drawn: greys/concrete, beige/brown, brick red, olive and
# foliage green, slate blue; saturation stays low except for the occasional painted object
_HUES = np.array([30.0, 15.0, 5.0, 75.0, 100.0, 210.0, 45.0])
_HUE_P = np.array([0.25, 0.2, 0.12, 0.12, 0.1, 0.11, 0.1])


def natural_colour(rng: np.random.Generator, saturation: tuple[float, float] = (0.05, 0.4),
                   value: tuple[float, float] = (0.3, 0.9)) -> np.ndarray:
    """One RGB colour (3,) in [0,255] with a natural hue, low saturation (10 % of draws: strong colours)."""
    if rng.random() < 0.1:
        h, sat = rng.uniform(0, 360), rng.uniform(0.4, 0.75)
    else:
        h, sat = rng.choice(_HUES, p=_HUE_P) + rng.normal(0, 8), rng.uniform(*saturation)
    val = rng.uniform(*value)
    hsv = np.array([[[h / 2 % 180, sat * 255, val * 255]]], np.float32)
    return cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)[0, 0].astype(np.float32)


def _palette(rng: np.random.Generator, n: int = 3) -> np.ndarray:
    """n related natural colours (n,3) in [0,255]: one base colour and variations in value/saturation."""
    base = natural_colour(rng)
    cols = [np.clip(base * rng.uniform(0.6, 1.4) + rng.normal(0, 10, 3), 5, 250) for _ in range(n)]
    return np.array(cols, np.float32)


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
    t = fractal_noise(rng, size, octaves=6, base=int(rng.integers(3, 12)), persistence=rng.uniform(0.55, 0.75))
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
        img = img * (natural_colour(rng, value=(0.5, 0.9)) / 160.0)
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
    contrast = {"poster": (35.0, 60.0), "object": (25.0, 50.0), "ground": (15.0, 35.0), "floor": (18.0, 40.0),
                "facade": (20.0, 42.0)}.get(kind, (20.0, 45.0))
    return _normalise(img, rng, contrast), recipe


def make_cloud_texture(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """(size,size,3) cloud layer: white blobs (values ~255) over 0, as a coverage-weighted colour."""
    t = fractal_noise(rng, size, base=3, octaves=5, persistence=0.55)
    cover = rng.uniform(-0.6, 0.9)
    alpha = np.clip((t - cover) * 1.2, 0, 1)
    return np.repeat((alpha * 255)[..., None], 3, axis=2).astype(np.float32)


def make_detail_bank(rng: np.random.Generator, size: int = TEX_SIZE) -> "TextureBank":
    """A one-channel bank with a fine-grain texture (values around 128, std ~40): high-frequency fractal
    noise multiplied onto surfaces at several times their texture's density, so close-up surfaces keep
    detail instead of showing magnified texels. Its coarse mip levels average to 128 (no effect) where the
    grain is too fine to resolve."""
    grain = fractal_noise(rng, size, octaves=5, base=16, persistence=0.7)
    img = np.clip(128 + 40 * grain, 0, 255).astype(np.float32)[..., None]
    return TextureBank.from_images([img], ["detail:grain"])


def mip_pyramid(img: np.ndarray) -> list[np.ndarray]:
    """Mip levels of a square power-of-two (S,S,3) image: 2x2 box averages down to 1x1."""
    channels = img.shape[2]
    levels = [np.ascontiguousarray(img, dtype=np.float32)]
    while levels[-1].shape[0] > 1:
        s = levels[-1].shape[0] // 2
        level = cv2.resize(levels[-1], (s, s), interpolation=cv2.INTER_AREA)  # exact 2x2 box average
        levels.append(level.reshape(s, s, channels))
    return levels


_SLOT_W, _SLOT_H = TEX_SIZE * 3 // 2, TEX_SIZE  # one texture's slot: level 0 on the left, levels 1.. stacked


def _level_origins(size: int) -> list[tuple[int, int]]:
    """(x, y) of each mip level inside a texture's slot: level 0 at (0, 0), levels 1, 2, ... stacked in a
    column of halving squares to the right of level 0 (at x = size)."""
    origins, y = [(0, 0)], 0
    s = size // 2
    while s >= 1:
        origins.append((size, y))
        y += s
        s //= 2
    return origins


@dataclass
class TextureBank:
    """Mip-mapped textures packed in one 2D atlas, sampled with trilinear filtering and mirrored repeat.

    Mirrored repeat is applied to the continuous coordinate (a triangle wave of period 2S) followed by
    clamp-to-edge bilinear filtering, which equals OpenGL's MIRRORED_REPEAT; the bilinear taps of both mip
    levels are taken by one `grid_sample` call on the atlas, so no tap ever crosses into a neighbouring
    slot.
    """

    atlas: torch.Tensor
    """(1,C,AH,AW) float32 all levels of all textures (C = 3, or 1 for grey banks), one 1.5S x S slot each."""
    origin: torch.Tensor
    """(T*L, 2) float32 atlas pixel (x, y) of level l of texture t at row t*L + l."""
    size: int
    levels: int
    recipes: list[str]

    def __post_init__(self):
        self._level_size = torch.tensor([float(self.size >> l) for l in range(self.levels)], dtype=torch.float32)
        self._level_scale = torch.tensor([2.0 ** -l for l in range(self.levels)], dtype=torch.float32)
        self._ox = self.origin[:, 0].contiguous()
        self._oy = self.origin[:, 1].contiguous()

    @property
    def count(self) -> int:
        return len(self.origin) // self.levels

    @classmethod
    def from_images(cls, images: list[np.ndarray], recipes: list[str] | None = None) -> "TextureBank":
        size, C = images[0].shape[0], images[0].shape[2]
        if any(im.shape != (size, size, C) for im in images) or size & (size - 1) or C not in (1, 3):
            raise ValueError("textures must all be (S,S,C) with S a power of two and C = 1 or 3")
        T = len(images)
        cols = int(np.ceil(np.sqrt(T * 2 / 3)))
        rows = int(np.ceil(T / cols))
        slot_w, slot_h = size * 3 // 2, size
        atlas = np.zeros((C, rows * slot_h, cols * slot_w), np.float32)
        local = _level_origins(size)
        origin = []
        for t, im in enumerate(images):
            sx, sy = (t % cols) * slot_w, (t // cols) * slot_h
            for (lx, ly), level in zip(local, mip_pyramid(im)):
                s = level.shape[0]
                atlas[:, sy + ly:sy + ly + s, sx + lx:sx + lx + s] = level.reshape(s, s, C).transpose(2, 0, 1)
                origin.append((sx + lx, sy + ly))
        levels = len(local)
        return cls(torch.from_numpy(atlas)[None],
                   torch.tensor(origin, dtype=torch.float32), size, levels, list(recipes or [""] * T))

    def _coords(self, row: torch.Tensor, t: torch.Tensor, scale: torch.Tensor, S: torch.Tensor,
                axis: int) -> torch.Tensor:
        """Normalised atlas coordinate (P,) of level-0 texel coordinate t at a mip level of size S (P,)."""
        x = t * scale
        S2 = S * 2
        x.sub_(torch.floor_(x / S2).mul_(S2))  # [0, 2S)
        x.sub_(S).abs_().neg_().add_(S)  # triangle wave into [0, S]
        x = torch.minimum(x.clamp_min_(0.5), S - 0.5)  # clamp to the edge texel centres
        extent = self.atlas.shape[3] if axis == 0 else self.atlas.shape[2]
        o = torch.index_select(self._ox if axis == 0 else self._oy, 0, row)
        return x.add_(o).mul_(2.0 / extent).sub_(1.0)

    def sample(self, tex: torch.Tensor, tu: torch.Tensor, tv: torch.Tensor, lod: torch.Tensor) -> torch.Tensor:
        """Colours (C,P) float32 (channel first) of textures `tex` (P,) int64 at level-0 texel coordinates
        (tu, tv) (P,), level of detail `lod` (P,) (0 = full resolution; fractional levels blend two levels)."""
        P = tex.shape[0]
        lod = lod.clamp(0, self.levels - 1)
        l0 = lod.floor().long()
        l1 = (l0 + 1).clamp_max_(self.levels - 1)
        w = lod.sub_(l0)
        texL = tex * self.levels
        grid = torch.empty(1, 1, 2 * P, 2, dtype=torch.float32)
        for k, level in enumerate((l0, l1)):
            row = texL + level
            scale = torch.exp2(level.to(torch.float32).neg_())
            S = scale * float(self.size)
            grid[0, 0, k * P:(k + 1) * P, 0] = self._coords(row, tu, scale, S, 0)
            grid[0, 0, k * P:(k + 1) * P, 1] = self._coords(row, tv, scale, S, 1)
        out = F.grid_sample(self.atlas, grid, mode="bilinear", padding_mode="border", align_corners=False)[0, :, 0]
        c0, c1 = out[:, :P], out[:, P:]
        return c0.add_((c1 - c0).mul_(w))
