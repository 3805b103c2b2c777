"""Image and array decoding for the dataset adapters (OpenCV), with errors that name the file.

Every image comes back as an (H,W,3) uint8 RGB array: grayscale sources (KITTI `image_0`, EuRoC) are
repeated to 3 channels, an alpha channel is dropped, and 16-bit images are mapped to 8 bits (÷257, rounded).
`image_to_tensor` turns one into the (3,H,W) float32 (or uint8) tensor in [0,255] that `PairSample` holds.

A missing file raises `UserError`, a file that does not decode (truncated, corrupt, not an image) raises
`DataFormatError`; nothing is replaced by a blank image. `DecodedCache` optionally keeps decoded images as
`.npy` files (or in memory) so later epochs skip the PNG decoding.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections import OrderedDict
from pathlib import Path

import cv2
import numpy as np
import torch

from cuvo.errors import DataFormatError, UserError

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")


def _read_bytes(path: Path) -> np.ndarray:
    try:
        return np.fromfile(str(path), dtype=np.uint8)
    except FileNotFoundError:
        raise UserError(f"{path}: image file not found") from None
    except IsADirectoryError:
        raise UserError(f"{path}: expected an image file, found a directory") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read image file ({exc.strerror or exc})") from None


def to_rgb(array: np.ndarray, path: str | os.PathLike = "<array>") -> np.ndarray:
    """A decoded OpenCV array (gray (H,W) / (H,W,1), BGR, BGRA; uint8 or uint16) -> (H,W,3) uint8 RGB."""
    if array.dtype == np.uint16:
        array = np.round(array.astype(np.float32) / 257.0).astype(np.uint8)
    elif array.dtype != np.uint8:
        raise DataFormatError(path, f"unsupported image sample type {array.dtype} (need 8 or 16 bit)")
    if array.ndim == 2:
        return np.repeat(array[:, :, None], 3, axis=2)
    if array.ndim == 3 and array.shape[2] == 1:
        return np.repeat(array, 3, axis=2)
    if array.ndim == 3 and array.shape[2] == 3:
        return cv2.cvtColor(array, cv2.COLOR_BGR2RGB)
    if array.ndim == 3 and array.shape[2] == 4:
        return cv2.cvtColor(array, cv2.COLOR_BGRA2RGB)
    raise DataFormatError(path, f"unsupported image layout {array.shape}")


def decode_image(path: str | os.PathLike) -> np.ndarray:
    """Read and decode one image file -> (H,W,3) uint8 RGB (grayscale repeated to 3 channels)."""
    path = Path(path)
    data = _read_bytes(path)
    if data.size == 0:
        raise DataFormatError(path, "image file is empty")
    array = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if array is None:
        raise DataFormatError(path, "cannot decode image (truncated, corrupt or not an image file)")
    return to_rgb(array, path)


class DecodedCache:
    """A cache of decoded images, so a dataset decodes each PNG once.

    `directory` given: decoded arrays are written as `.npy` files there (named by a hash of the absolute
    source path, its size and mtime, so a changed source is decoded again) and read back memory-mapped;
    the files are shared by all DataLoader workers and survive between runs. Without a directory, an
    in-process LRU keeps up to `max_bytes` of decoded images (each worker has its own).
    """

    def __init__(self, directory: str | os.PathLike | None = None, max_bytes: int = 2 << 30):
        self.directory = Path(directory) if directory is not None else None
        if self.directory is not None:
            self.directory.mkdir(parents=True, exist_ok=True)
        self.max_bytes = int(max_bytes)
        self._memory: OrderedDict[str, np.ndarray] = OrderedDict()
        self._bytes = 0
        self.hits = 0
        self.misses = 0

    def _key(self, path: Path) -> str:
        stat = path.stat()
        text = f"{path.resolve()}|{stat.st_size}|{stat.st_mtime_ns}"
        return hashlib.sha1(text.encode()).hexdigest()

    def get(self, path: str | os.PathLike) -> np.ndarray:
        path = Path(path)
        if not path.is_file():
            raise UserError(f"{path}: image file not found")
        key = self._key(path)
        if self.directory is None:
            if key in self._memory:
                self._memory.move_to_end(key)
                self.hits += 1
                return self._memory[key]
            image = decode_image(path)
            self.misses += 1
            self._memory[key] = image
            self._bytes += image.nbytes
            while self._bytes > self.max_bytes and len(self._memory) > 1:
                _, old = self._memory.popitem(last=False)
                self._bytes -= old.nbytes
            return image
        cached = self.directory / f"{key}.npy"
        if cached.is_file():
            try:
                image = np.load(cached, mmap_mode="r")
                self.hits += 1
                return image
            except (ValueError, OSError):
                pass  # a partial write by a killed process: decode again below
        image = decode_image(path)
        self.misses += 1
        tmp = cached.with_name(f"{key}.{os.getpid()}.tmp.npy")
        np.save(tmp, image)
        os.replace(tmp, cached)
        return image


def read_image(path: str | os.PathLike, cache: DecodedCache | None = None) -> np.ndarray:
    """(H,W,3) uint8 RGB from an image file, through `cache` when one is given."""
    if cache is not None:
        return cache.get(path)
    return decode_image(path)


def image_to_tensor(image: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """(H,W,3) uint8 RGB -> (3,H,W) tensor with values in [0,255]: float32 (the default) or, with
    `dtype=torch.uint8`, the decoded bytes (the stage-2 training loader keeps them until after augmentation)."""
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be (H,W,3), got shape {image.shape}")
    if dtype not in (torch.float32, torch.uint8):
        raise ValueError(f"image dtype must be float32 or uint8, got {dtype}")
    # a C-contiguous (3,H,W) copy: later crops are row slices and batching them is a fast memcpy
    np_dtype = np.float32 if dtype == torch.float32 else np.uint8
    return torch.from_numpy(image.transpose(2, 0, 1).astype(np_dtype, order="C"))


def read_npy(path: str | os.PathLike, what: str, shape: tuple | None = None, ndim: int | None = None) -> np.ndarray:
    """Load a `.npy` file (no pickles), checking its shape; errors name the file and say what it should hold."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: {what} file not found")
    try:
        array = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise DataFormatError(path, f"cannot read {what} .npy ({exc})") from None
    if ndim is not None and array.ndim != ndim:
        raise DataFormatError(path, f"{what} must have {ndim} dimensions, got shape {array.shape}")
    if shape is not None:
        for want, got in zip(shape, array.shape):
            if want is not None and want != got:
                raise DataFormatError(path, f"{what} has shape {array.shape}, expected {shape} (None = any)")
    return array


def list_images(directory: str | os.PathLike, extensions: tuple[str, ...] = IMAGE_EXTENSIONS) -> list[Path]:
    """Image files directly inside `directory`, in natural order (`2.png` before `10.png`)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise UserError(f"{directory}: image directory not found")
    files = [p for p in directory.iterdir() if p.is_file() and p.suffix.lower() in extensions]
    return sorted(files, key=natural_key)


def natural_key(path: Path) -> tuple:
    """Sort key comparing the digit runs of a file name as numbers."""
    parts = re.split(r"(\d+)", path.name)
    return tuple(int(p) if p.isdigit() else p for p in parts)
