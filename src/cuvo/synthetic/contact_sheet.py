"""Contact sheet of a TartanAir-layout sequence: frames, flow (standard colour wheel), depth and flow mask.

    python -m cuvo.synthetic.contact_sheet SEQ_DIR OUT.png [--rows 4]
    cuvo synth --out SEQ_DIR ... --contact-sheet OUT.png

Reads the sequence from disk (`image_left/`, `depth_left/`, `flow/`), so it works for any TartanAir-format
folder, synthetic or real. One row per selected frame i (evenly spaced): image i | flow i -> i+1 (Baker et
al. colour wheel, one saturation scale for the whole sheet, invalid pixels black) | depth i (inverse depth,
"magma", near = bright; sky dark) | mask i -> i+1 (white valid, red cross-occlusion, orange
self-occlusion, blue out of view; moving-object pixels tinted green).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import cv2
import numpy as np

from cuvo.errors import UserError
from cuvo.flow_viz import flow_to_rgb

_MASK_COLOURS = {0: (235, 235, 235), 1: (220, 40, 40), 10: (255, 160, 0), 100: (40, 90, 220)}


def mask_to_rgb(mask: np.ndarray) -> np.ndarray:
    """(H,W) uint8 TartanAir mask (+128 moving flag) -> (H,W,3) uint8 colours."""
    code = mask & 127
    out = np.zeros(mask.shape + (3,), np.uint8)
    for value, colour in _MASK_COLOURS.items():
        out[code == value] = colour
    moving = (mask & 128) != 0
    out[moving] = (0.45 * out[moving] + 0.55 * np.array([40, 200, 60])).astype(np.uint8)
    return out


def depth_to_rgb(depth: np.ndarray, sky_depth: float = 1000.0) -> np.ndarray:
    """(H,W) metres -> (H,W,3) uint8: inverse depth on the magma colour map, normalised per image."""
    inv = 1.0 / np.maximum(depth, 1e-3)
    ground = depth < sky_depth * 0.999
    lo, hi = (np.percentile(inv[ground], [1, 99]) if ground.any() else (0.0, 1.0))
    x = np.clip((inv - lo) / max(hi - lo, 1e-9), 0, 1)
    x[~ground] = 0.0
    bgr = cv2.applyColorMap((x * 255).astype(np.uint8), cv2.COLORMAP_MAGMA)
    return bgr[..., ::-1].copy()


def _label(image: np.ndarray, text: str) -> np.ndarray:
    out = image.copy()
    cv2.putText(out, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def make_contact_sheet(seq_dir, out_png, rows: int = 4, tile_width: int = 320) -> Path:
    """Write the contact sheet PNG of a TartanAir-layout folder; returns its path."""
    seq_dir = Path(seq_dir)
    image_dir = seq_dir / "image_left"
    if not image_dir.is_dir():
        raise UserError(f"{image_dir}: not a TartanAir-layout sequence (no image_left folder)")
    names = (re.match(r"(\d{6})_left\.png$", p.name) for p in image_dir.iterdir())
    frames = sorted(int(m.group(1)) for m in names if m)
    with_flow = [i for i in frames if (seq_dir / "flow" / f"{i:06d}_{i + 1:06d}_flow.npy").is_file()]
    pool = with_flow or frames
    if not pool:
        raise UserError(f"{image_dir}: no frames")
    rows = max(1, min(rows, len(pool)))
    picks = [pool[int(round(k))] for k in np.linspace(0, len(pool) - 1, rows)]
    flows, masks = {}, {}
    for i in picks:
        f = seq_dir / "flow" / f"{i:06d}_{i + 1:06d}_flow.npy"
        if f.is_file():
            flows[i] = np.load(f)
            m = f.with_name(f"{i:06d}_{i + 1:06d}_mask.npy")
            masks[i] = np.load(m) if m.is_file() else np.zeros(flows[i].shape[:2], np.uint8)
    mags = [np.linalg.norm(flows[i], axis=2)[(masks[i] & 127) == 0] for i in flows]
    mags = [m for m in mags if m.size]
    max_flow = float(np.percentile(np.concatenate(mags), 99)) if mags else 1.0
    sheet_rows = []
    for i in picks:
        image = cv2.imread(str(image_dir / f"{i:06d}_left.png"), cv2.IMREAD_COLOR)[..., ::-1]
        H, W = image.shape[:2]
        tiles = [_label(image, f"frame {i}")]
        if i in flows:
            valid = (masks[i] & 127) == 0
            tiles.append(_label(flow_to_rgb(flows[i].transpose(2, 0, 1), max_flow=max(max_flow, 1e-3), valid=valid),
                                f"flow {i}->{i + 1}"))
        else:
            tiles.append(np.zeros_like(image))
        d = seq_dir / "depth_left" / f"{i:06d}_left_depth.npy"
        tiles.append(_label(depth_to_rgb(np.load(d)), "depth") if d.is_file() else np.zeros_like(image))
        tiles.append(_label(mask_to_rgb(masks[i]), "mask") if i in masks else np.zeros_like(image))
        scale = tile_width / W
        tiles = [cv2.resize(t, (tile_width, int(round(H * scale))), interpolation=cv2.INTER_AREA) for t in tiles]
        sheet_rows.append(np.concatenate(tiles, axis=1))
    legend = np.full((28, sheet_rows[0].shape[1], 3), 255, np.uint8)
    x = 8
    for text, colour in (("valid", _MASK_COLOURS[0]), ("cross-occl.", _MASK_COLOURS[1]),
                         ("self-occl.", _MASK_COLOURS[10]), ("out of view", _MASK_COLOURS[100]),
                         ("moving", (40, 200, 60))):
        cv2.rectangle(legend, (x, 6), (x + 16, 22), tuple(int(c) for c in colour), -1)
        cv2.rectangle(legend, (x, 6), (x + 16, 22), (0, 0, 0), 1)
        cv2.putText(legend, text, (x + 22, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        x += 30 + 9 * len(text)
    cv2.putText(legend, f"{seq_dir.name}  |  flow saturation at {max_flow:.1f} px", (x + 10, 20),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    sheet = np.concatenate(sheet_rows + [legend], axis=0)
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out_png), sheet[..., ::-1]):
        raise UserError(f"{out_png}: cannot write image")
    return out_png


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seq_dir")
    parser.add_argument("out_png")
    parser.add_argument("--rows", type=int, default=4)
    args = parser.parse_args(argv)
    try:
        print(make_contact_sheet(args.seq_dir, args.out_png, args.rows))
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
