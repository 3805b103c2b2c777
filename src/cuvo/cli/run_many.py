"""`cuvo run` over many inputs: repeated `--input`, a glob, a dataset split, or a paper table's preset.

    cuvo run --input seqA/ --input seqB/ --out runs/mine          # runs/mine/seqA, runs/mine/seqB
    cuvo run --input 'recordings/*.mp4' --intrinsics 500,500,320,240
    cuvo run --dataset kitti --root data/kitti --sequences 00-10 --out runs/kitti   # runs/kitti/00 ... /10
    cuvo run --preset table1 --root data                          # cuvo-out/table1/00 ... /10

The model is loaded once. Every input is opened and every output folder checked before it loads, so a typo
in the tenth input fails at once. Each sequence writes `OUT/<sequence>/` as a single run does (see
`cuvo.service.inputs.sequence_folder_name`: KITTI's `image_0` is never the name); two inputs with the same name are refused.
At the end a table gives frames and ATE (sim3) for every sequence with ground truth.
"""

from __future__ import annotations

import argparse
import copy
import glob
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from cuvo.errors import UserError

GLOB_CHARS = re.compile(r"[*?\[]")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--dataset / --sequences / --preset (with `--root` of `cuvo run`)."""
    p.add_argument("--dataset", default=None, metavar="NAME",
                   help="run every sequence of a dataset under --root (or those of --sequences)")
    p.add_argument("--sequences", default=None, metavar="A,B|00-10",
                   help="with --dataset: sequence names and ranges, e.g. 00-10 or 06,07,09,10 or ME000-ME007")
    p.add_argument("--preset", default=None, metavar="tableN",
                   help="run every sequence of a paper table (table1 ... table4; then `cuvo report tables "
                        "--preset tableN`); --root holds one folder per dataset (kitti/, tum/, ...)")


def is_multi(args) -> bool:
    """More than one input, a glob, --dataset or --preset."""
    inputs = args.input or []
    return bool(getattr(args, "dataset", None) or getattr(args, "preset", None) or len(inputs) > 1
                or any(GLOB_CHARS.search(str(s)) and not Path(s).exists() for s in inputs))


def single_input(args) -> str:
    """The one --input of a single run (argparse gives a list); its absence or stray options are errors."""
    if getattr(args, "sequences", None):
        raise UserError("--sequences needs --dataset NAME")
    if not args.input:
        raise UserError("give --input DIR|VIDEO|DATASET:SEQUENCE (repeatable), --dataset NAME, or --preset tableN")
    return str(args.input[0])


def expand_sequences(spec: str) -> list[str]:
    """"00-10" -> 00 ... 10 (zero padding kept), "ME000-ME002" -> ME000, ME001, ME002, "a,b" -> a, b."""
    out: list[str] = []
    for item in (s.strip() for s in str(spec).split(",")):
        if not item:
            continue
        m = re.fullmatch(r"([A-Za-z_]*)(\d+)-\1?(\d+)", item)
        if m:
            prefix, lo, hi = m.group(1), m.group(2), m.group(3)
            if int(hi) < int(lo):
                raise UserError(f"--sequences {item}: the range runs backwards")
            out += [f"{prefix}{i:0{len(lo)}d}" for i in range(int(lo), int(hi) + 1)]
        else:
            out.append(item)
    if not out:
        raise UserError(f"--sequences {spec!r}: no sequence named")
    return out


def plan(args) -> tuple[list[tuple[str, str | None]], Path, list[str]]:
    """([(input spec, dataset root or None)], parent output folder, [notes about sequences not found])."""
    from cuvo.cli.run_args import DEFAULT_OUT

    chosen = [name for name, value in (("--input", args.input), ("--dataset", args.dataset),
                                        ("--preset", args.preset)) if value]
    if len(chosen) > 1:
        raise UserError(f"give one of --input, --dataset, --preset (got {' and '.join(chosen)})")
    if args.sequences and not args.dataset:
        raise UserError("--sequences needs --dataset NAME")
    notes: list[str] = []
    if args.preset:
        from cuvo.report.presets import get_preset, run_inputs

        preset = get_preset(args.preset)
        found, missing = run_inputs(preset, args.root)
        if missing:
            notes.append(f"{preset.name}: not under the root, left out: {', '.join(missing)}")
        if not found:
            raise UserError(f"--preset {preset.name}: none of its sequences found under {args.root or 'the data root'}")
        specs = [(f"{dataset}:{name}", str(root)) for dataset, name, root in found]
        parent = Path(args.out) if args.out else Path(DEFAULT_OUT) / preset.name
    elif args.dataset:
        from cuvo.data import registry
        from cuvo.data.roots import dataset_root

        adapter = registry.get_adapter(args.dataset)
        root = dataset_root(adapter.NAME, args.root)
        names = expand_sequences(args.sequences) if args.sequences else adapter.list_sequences(root)
        if not names:
            raise UserError(f"{root}: no {adapter.NAME} sequences found")
        specs = [(f"{adapter.NAME}:{name}", str(root)) for name in names]
        parent = Path(args.out) if args.out else Path(DEFAULT_OUT)
    else:
        specs = []
        for item in args.input:
            if GLOB_CHARS.search(str(item)) and not Path(item).exists():
                matches = sorted(glob.glob(str(item)))
                if not matches:
                    raise UserError(f"--input {item}: the pattern matches nothing")
                specs += [(m, args.root) for m in matches]
            else:
                specs.append((str(item), args.root))
        parent = Path(args.out) if args.out else Path(DEFAULT_OUT)
    return specs, parent, notes


def run_many(args, run_single) -> int:
    """Open every input, check every output folder, load the model once, run each (`run_single(args, spec,
    out, model)`), print the summary."""
    from cuvo.cli.model_args import build_model
    from cuvo.cli.run_args import run_options
    from cuvo.output_folder import prepare_output_dir
    from cuvo.service.inputs import open_input, sequence_folder_name
    from cuvo.service.run import run_owned

    if args.gt is not None or args.timestamps is not None:
        raise UserError("--gt and --timestamps apply to one input; with many inputs each sequence brings its own")
    specs, parent, notes = plan(args)
    for line in notes:
        print(line, file=sys.stderr)
    jobs = []
    seen: dict[str, str] = {}
    for spec, root in specs:
        one = copy.copy(args)
        one.root = root
        sequence = open_input(run_options(one, spec))
        name = sequence_folder_name(sequence, spec)
        if name in seen:
            raise UserError(f"--input {spec} and {seen[name]} are both named {name!r}: their output folders would "
                            "collide; run them separately with --out")
        seen[name] = spec
        out = str(parent / name)
        prepare_output_dir(out, run_owned(), args.overwrite, "cuvo run")  # every folder before the model loads
        jobs.append(Job(one, spec, out, sequence))
    print(f"{len(jobs)} sequences -> {parent}/<sequence>/", file=sys.stderr)
    model = build_model(args)
    for i, job in enumerate(jobs, start=1):
        print(f"[{i}/{len(jobs)}] {job.spec} -> {job.out}", file=sys.stderr)
        run_single(job.args, job.spec, job.out, model)
    rows = summary_rows(jobs)
    if rows:
        print()
        print(summary_markdown(rows))
    return 0


@dataclass(frozen=True)
class Job:
    """One input of a multi-input run."""

    args: argparse.Namespace
    """The arguments, with this input's dataset root."""
    spec: str
    """The input (`--input` value or DATASET:SEQUENCE)."""
    out: str
    """Its output folder."""
    sequence: object
    """The opened `FrameSequence`."""


def summary_rows(jobs) -> list[dict]:
    """One row per sequence with ground truth: name, poses, ATE (sim3) or the reason there is none."""
    from cuvo.report.tables import evaluate_sequence

    rows = []
    for job in jobs:
        if not job.sequence.has_ground_truth:
            continue
        path = Path(job.out) / "trajectory.txt"
        result = evaluate_sequence(path, job.sequence.ground_truth, method="CUVO", column=str(job.sequence.name),
                                   protocol="sim3", est_format=job.args.format)
        rows.append({"sequence": Path(job.out).name, "input": job.spec, "poses": result.num_poses,
                     "ate": result.ate_rmse, "partial": result.partial, "gt_poses": result.gt_poses,
                     "error": result.error, "out": job.out})
    return rows


def summary_markdown(rows: list[dict]) -> str:
    """The summary table: sequence | poses | ATE [m] (sim3, unit steps) | output folder, and the mean."""
    lines = ["**Summary: ATE [m], sim3 alignment of the unit-step trajectory (`cuvo report tables` for the "
             "paper's layouts and protocols)**", "", "| sequence | poses | ATE [m] | output |", "|---|---|---|---|"]
    values = []
    for r in rows:
        if r["error"]:
            cell = f"× ({r['error'].splitlines()[0]})"
        else:
            cell = f"{r['ate']:.4f}" + (f" † ({r['poses']} of {r['gt_poses']} poses)" if r["partial"] else "")
            values.append(r["ate"])
        lines.append(f"| {r['sequence']} | {r['poses']} | {cell} | {r['out']} |")
    if values:
        lines.append(f"| mean ({len(values)}) | | {sum(values) / len(values):.4f} | |")
    return "\n".join(lines)
