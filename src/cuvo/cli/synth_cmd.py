"""`cuvo synth`: generate a synthetic sequence with exact ground truth (TartanAir layout by default).

    cuvo synth --out DIR [--frames N] [--seed S] [--style driving|handheld|rotation|hover]
               [--scene auto|room|corridor|street|open] [--size HxW] [--intrinsics FX,FY,CX,CY]
               [--moving-objects K] [--layout tartanair|kitti|tum] [--overwrite] [--contact-sheet PNG]

The logic lives in `cuvo.synthetic` (`SynthConfig`, `generate_sequence`, `make_contact_sheet`); this
module parses options. Everything is deterministic from the seed.
"""

from __future__ import annotations

import time
from pathlib import Path

from cuvo.cli.argtypes import parse_size
from cuvo.errors import UserError


def _parse_intrinsics(text: str | None):
    if text is None:
        return None
    try:
        values = [float(v) for v in text.replace(" ", "").split(",")]
    except ValueError:
        raise UserError(f"--intrinsics must be four numbers FX,FY,CX,CY, got {text!r}") from None
    if len(values) != 4:
        raise UserError(f"--intrinsics must be four numbers FX,FY,CX,CY, got {len(values)} values")
    if values[0] <= 0 or values[1] <= 0:
        raise UserError(f"--intrinsics focal lengths must be positive, got fx={values[0]}, fy={values[1]}")
    return values


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "synth",
        help="generate a synthetic sequence with exact ground truth (images, depth, flow, masks, poses)",
        description=(
            "Render a synthetic sequence of textured 3D scenes (CPU ray casting) with exact depth, optical flow, "
            "occlusion masks and camera poses, written in TartanAir's layout (or KITTI / TUM). Deterministic from "
            "--seed. See docs/synthetic.md."
        ),
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created; must be empty unless "
                                                               "--overwrite)")
    p.add_argument("--frames", type=int, default=100, metavar="N", help="number of frames (default 100)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument("--style", default="handheld", metavar="STYLE",
                   help="camera motion: driving | handheld | rotation | hover (default handheld)")
    p.add_argument("--scene", default="auto", metavar="SCENE",
                   help="scene preset: auto | room | corridor | street | open (default auto: drawn from the seed "
                        "among the presets that suit the style)")
    p.add_argument("--size", type=parse_size, default=(480, 640), metavar="HxW",
                   help="image size, height x width as in every cuvo command (default 480x640)")
    p.add_argument("--intrinsics", default=None, metavar="FX,FY,CX,CY",
                   help="pinhole intrinsics (default TartanAir's: fx = fy = W/2, cx = W/2, cy = H/2)")
    p.add_argument("--moving-objects", type=int, default=0, metavar="K",
                   help="number of independently moving boxes (default 0)")
    p.add_argument("--layout", default="tartanair", metavar="LAYOUT",
                   help="on-disk layout: tartanair | kitti | tum (default tartanair)")
    p.add_argument("--sequence", default="00", metavar="NAME", help="KITTI sequence name (default 00)")
    p.add_argument("--fps", type=float, default=10.0, help="frame rate for timestamps (default 10)")
    p.add_argument("--noise", type=float, default=0.0, metavar="SIGMA",
                   help="Gaussian sensor noise, grey levels (default 0)")
    p.add_argument("--overwrite", action="store_true", help="replace the output of an earlier run in --out")
    p.add_argument("--contact-sheet", default=None, metavar="PNG",
                   help="also write a contact sheet (frames, flow, depth, mask) of the sequence (TartanAir layout)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from cuvo.synthetic import SynthConfig, generate_sequence, make_contact_sheet
    from cuvo.synthetic.writer import LAYOUTS

    height, width = args.size
    intr = _parse_intrinsics(args.intrinsics)
    if args.layout not in LAYOUTS:
        raise UserError(f"unknown layout {args.layout!r}; expected one of {', '.join(LAYOUTS)}")
    if args.contact_sheet and args.layout != "tartanair":
        raise UserError("--contact-sheet needs --layout tartanair (it reads the flow and mask files)")
    config = SynthConfig(frames=args.frames, seed=args.seed, style=args.style, scene=args.scene, width=width,
                         height=height, moving_objects=args.moving_objects, fps=args.fps, noise_sigma=args.noise)
    if intr is not None:
        config.fx, config.fy, config.cx, config.cy = intr
    config.validate()
    from cuvo.output_folder import refuse_non_empty

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: output path exists and is not a folder")
    if not args.overwrite:
        refuse_non_empty(out, "cuvo synth")  # before the world is built
    start = time.perf_counter()
    seq_dir = generate_sequence(out, config, layout=args.layout, overwrite=args.overwrite, sequence=args.sequence,
                                progress=not args.quiet)
    elapsed = time.perf_counter() - start
    print(f"wrote {config.frames} frames ({width}x{height}, {args.layout} layout) to {seq_dir} "
          f"in {elapsed:.1f} s ({config.frames / max(elapsed, 1e-9):.1f} frames/s)")
    if args.contact_sheet:
        print(f"contact sheet: {make_contact_sheet(seq_dir, args.contact_sheet)}")
    return 0
