"""Optical-flow file formats.

Every reader returns flow as a float32 numpy array of shape (2, H, W) (u along W first, docs/design.md §2) and every
writer takes that shape (numpy array or tensor). Formats:

- Middlebury `.flo`: float32 tag 202021.25, int32 width, int32 height, then H x W x 2 float32 (u, v)
  row-major, little-endian. Unknown flow is stored as values above 1e9 (`flo_valid_mask`).
- KITTI 2015 flow `.png`: 16-bit, 3 channels R = u*64 + 2^15, G = v*64 + 2^15, B = valid (0/1); OpenCV
  reads them as B, G, R. Invalid pixels read as flow 0 (the devkit's convention). Writing rounds to the
  nearest 1/64 px (the devkit truncates) and clips to the 16-bit range (|flow| <= 512 px).
- `.pfm` (FlyingThings3D and friends): text header "PF" (3 channels) or "Pf" (1 channel), "W H", scale
  (negative = little-endian), then float32 rows from bottom to top. `read_pfm`/`write_pfm` handle any
  (H, W) or (H, W, 3) array; as flow, the first two channels are (u, v).
- TartanAir `.npy`: an (H, W, 2) float array of (u, v) in pixels (loaded without pickle).

`read_flow(path)` picks the reader from the extension and returns `(flow, valid)`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cuvo.errors import DataFormatError, UserError

FLO_TAG = 202021.25
FLO_UNKNOWN_THRESHOLD = 1e9
KITTI_OFFSET = 2.0**15
KITTI_SCALE = 64.0


def _existing(path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: flow file not found")
    return path


def _as_chw_flow(flow, what: str) -> np.ndarray:
    if hasattr(flow, "detach"):
        flow = flow.detach().cpu().numpy()
    flow = np.asarray(flow)
    if flow.ndim != 3 or flow.shape[0] != 2:
        raise UserError(f"{what}: flow must be (2,H,W) (u, v first), got {flow.shape}")
    return flow.astype(np.float32, copy=False)


# -- Middlebury .flo ---------------------------------------------------------------------------------


def read_flo(path) -> np.ndarray:
    """Read a Middlebury `.flo` file -> (2, H, W) float32 (unknown pixels keep their stored values > 1e9)."""
    path = _existing(path)
    raw = path.read_bytes()
    if len(raw) < 12:
        raise DataFormatError(path, "too short for a .flo header")
    tag = np.frombuffer(raw, "<f4", count=1)[0]
    if tag != np.float32(FLO_TAG):
        raise DataFormatError(path, f"not a .flo file (tag {tag!r}, expected {FLO_TAG})")
    width, height = (int(v) for v in np.frombuffer(raw, "<i4", count=2, offset=4))
    if width <= 0 or height <= 0 or width > 100000 or height > 100000:
        raise DataFormatError(path, f"implausible size {width}x{height}")
    expected = 12 + 8 * width * height
    if len(raw) != expected:
        raise DataFormatError(path, f"{len(raw)} bytes, expected {expected} for {width}x{height}")
    data = np.frombuffer(raw, "<f4", count=2 * width * height, offset=12).reshape(height, width, 2)
    return np.ascontiguousarray(data.transpose(2, 0, 1)).astype(np.float32)


def flo_valid_mask(flow: np.ndarray) -> np.ndarray:
    """(2, H, W) -> (H, W) bool: finite and not marked unknown (|value| < 1e9)."""
    flow = np.asarray(flow)
    return np.all(np.isfinite(flow) & (np.abs(flow) < FLO_UNKNOWN_THRESHOLD), axis=0)


def write_flo(path, flow) -> Path:
    """Write (2, H, W) flow as a Middlebury `.flo` file."""
    flow = _as_chw_flow(flow, str(path))
    height, width = flow.shape[1:]
    path = Path(path)
    with open(path, "wb") as handle:
        handle.write(np.array([FLO_TAG], "<f4").tobytes())
        handle.write(np.array([width, height], "<i4").tobytes())
        handle.write(np.ascontiguousarray(flow.transpose(1, 2, 0), dtype="<f4").tobytes())
    return path


# -- KITTI 16-bit PNG ----------------------------------------------------------------------------------


def read_kitti_flow(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI flow PNG -> (flow (2, H, W) float32, valid (H, W) bool); invalid pixels have flow 0."""
    import cv2

    path = _existing(path)
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DataFormatError(path, "not a readable image")
    if image.dtype != np.uint16 or image.ndim != 3 or image.shape[2] != 3:
        raise DataFormatError(path, f"a KITTI flow PNG is 16-bit with 3 channels, got {image.dtype} {image.shape}")
    valid = image[:, :, 0] > 0
    flow = (np.stack([image[:, :, 2], image[:, :, 1]]).astype(np.float64) - KITTI_OFFSET) / KITTI_SCALE
    flow[:, ~valid] = 0.0
    return flow.astype(np.float32), valid


def write_kitti_flow(path, flow, valid=None) -> Path:
    """Write (2, H, W) flow and an optional (H, W) valid mask (default: finite pixels) as a KITTI flow PNG.

    Invalid pixels are written as all zeros. Values are rounded to 1/64 px and clipped to 16 bit."""
    import cv2

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise UserError(f"{path}: a KITTI flow file must end in .png")
    flow = _as_chw_flow(flow, str(path)).astype(np.float64)
    if valid is None:
        valid = np.all(np.isfinite(flow), axis=0)
    valid = np.asarray(valid).astype(bool)
    if valid.shape != flow.shape[1:]:
        raise UserError(f"{path}: valid mask must be {flow.shape[1:]}, got {valid.shape}")
    encoded = np.clip(np.rint(np.nan_to_num(flow) * KITTI_SCALE + KITTI_OFFSET), 0, 65535)
    encoded[:, ~valid] = 0
    image = np.stack([valid.astype(np.float64), encoded[1], encoded[0]], axis=-1).astype(np.uint16)
    if not cv2.imwrite(str(path), image):
        raise UserError(f"{path}: cannot write the PNG")
    return path


# -- PFM ----------------------------------------------------------------------------------------------


def _pfm_header(raw: bytes, path: Path) -> tuple[list[bytes], int]:
    """The four whitespace-separated header tokens and the offset of the pixel data."""
    tokens, position = [], 0
    while len(tokens) < 4:
        while position < len(raw) and raw[position : position + 1].isspace():
            position += 1
        if raw[position : position + 1] == b"#":  # comment line
            position = raw.find(b"\n", position) + 1 or len(raw)
            continue
        start = position
        while position < len(raw) and not raw[position : position + 1].isspace():
            position += 1
        if start == position:
            raise DataFormatError(path, "truncated PFM header")
        tokens.append(raw[start:position])
    return tokens, position + 1  # exactly one whitespace byte ends the header


def read_pfm(path) -> np.ndarray:
    """Read a `.pfm` -> (H, W) or (H, W, 3) float32, top row first."""
    path = _existing(path)
    raw = path.read_bytes()
    tokens, offset = _pfm_header(raw, path)
    kind = tokens[0]
    if kind not in (b"PF", b"Pf"):
        raise DataFormatError(path, f"not a PFM file (magic {kind!r})")
    try:
        width, height, scale = int(tokens[1]), int(tokens[2]), float(tokens[3])
    except ValueError:
        raise DataFormatError(path, f"bad PFM header {b' '.join(tokens)!r}") from None
    channels = 3 if kind == b"PF" else 1
    count = width * height * channels
    if width <= 0 or height <= 0 or len(raw) - offset < 4 * count:
        raise DataFormatError(path, f"PFM data too short for {width}x{height}x{channels}")
    dtype = "<f4" if scale < 0 else ">f4"
    data = np.frombuffer(raw, dtype, count=count, offset=offset)
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.flipud(data.reshape(shape)).astype(np.float32)


def write_pfm(path, array) -> Path:
    """Write an (H, W) or (H, W, 3) array as little-endian `.pfm` (an (H, W, 2) array gets a zero third
    channel, the FlyingThings3D flow layout)."""
    array = np.asarray(array, dtype=np.float32)
    if array.ndim == 3 and array.shape[2] == 2:
        array = np.concatenate([array, np.zeros_like(array[:, :, :1])], axis=2)
    if not (array.ndim == 2 or (array.ndim == 3 and array.shape[2] == 3)):
        raise UserError(f"{path}: PFM holds (H,W) or (H,W,3) arrays, got {array.shape}")
    height, width = array.shape[:2]
    path = Path(path)
    with open(path, "wb") as handle:
        handle.write(b"PF\n" if array.ndim == 3 else b"Pf\n")
        handle.write(f"{width} {height}\n-1.0\n".encode("ascii"))
        handle.write(np.ascontiguousarray(np.flipud(array), dtype="<f4").tobytes())
    return path


def read_pfm_flow(path) -> np.ndarray:
    """Read a flow `.pfm` (channels u, v[, 0]) -> (2, H, W) float32."""
    data = read_pfm(path)
    if data.ndim != 3:
        raise DataFormatError(Path(path), f"a flow PFM has 3 channels, got shape {data.shape}")
    return np.ascontiguousarray(data[:, :, :2].transpose(2, 0, 1))


def write_pfm_flow(path, flow) -> Path:
    """Write (2, H, W) flow as a 3-channel `.pfm` (u, v, 0)."""
    return write_pfm(path, _as_chw_flow(flow, str(path)).transpose(1, 2, 0))


# -- TartanAir .npy ------------------------------------------------------------------------------------


def read_tartanair_flow(path) -> np.ndarray:
    """Read a TartanAir flow `.npy` ((H, W, 2) u, v in px) -> (2, H, W) float32 (no pickle allowed)."""
    path = _existing(path)
    try:
        data = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise DataFormatError(path, f"not a plain .npy array ({exc})") from None
    if data.ndim != 3 or data.shape[2] != 2 or not np.issubdtype(data.dtype, np.floating):
        raise DataFormatError(path, f"TartanAir flow is a float (H,W,2) array, got {data.dtype} {data.shape}")
    return np.ascontiguousarray(data.transpose(2, 0, 1)).astype(np.float32)


def write_tartanair_flow(path, flow) -> Path:
    """Write (2, H, W) flow as a TartanAir-style float32 (H, W, 2) `.npy`."""
    path = Path(path)
    np.save(path, np.ascontiguousarray(_as_chw_flow(flow, str(path)).transpose(1, 2, 0)))
    return path


# -- dispatch -------------------------------------------------------------------------------------------


def read_flow(path) -> tuple[np.ndarray, np.ndarray]:
    """Read any supported flow file by extension -> (flow (2, H, W) float32, valid (H, W) bool)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".flo":
        flow = read_flo(path)
        return flow, flo_valid_mask(flow)
    if suffix == ".png":
        return read_kitti_flow(path)
    if suffix == ".pfm":
        flow = read_pfm_flow(path)
    elif suffix == ".npy":
        flow = read_tartanair_flow(path)
    else:
        raise UserError(f"{path}: unknown flow format {suffix!r} (expected .flo, .png, .pfm or .npy)")
    return flow, np.all(np.isfinite(flow), axis=0)


def write_flow(path, flow, valid=None) -> Path:
    """Write (2, H, W) flow in the format of the extension (.flo, .png (KITTI), .pfm, .npy)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".flo":
        return write_flo(path, flow)
    if suffix == ".png":
        return write_kitti_flow(path, flow, valid)
    if suffix == ".pfm":
        return write_pfm_flow(path, flow)
    if suffix == ".npy":
        return write_tartanair_flow(path, flow)
    raise UserError(f"{path}: unknown flow format {suffix!r} (expected .flo, .png, .pfm or .npy)")
