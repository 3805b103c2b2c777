"""`cuvo report`: multi-sequence tables (the paper's Tables I, II, IV) and Fig. 9-like figures.

    cuvo report tables --results CUVO=runs/kitti --results TartanVO=other/kitti \\
        --gt-dir data/kitti/poses --layout kitti --protocol sim3 --out report/
    cuvo report tables --preset table1 --root data        # after `cuvo run --preset table1 --root data`
    cuvo report figures --run runs/kitti/08 --run runs/kitti/02 --frame 100 --out report/

See docs/runner.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cuvo.errors import UserError

DATASET_LAYOUT = {"kitti": "kitti", "tartanair_test": "tartanair", "tartanair-test": "tartanair", "tum": "tum",
                  "eth3d": "eth3d", "euroc": "euroc"}


def _method_dir(text: str) -> tuple[str, Path]:
    """"NAME=DIR" or "DIR" (name = folder name)."""
    if "=" in text:
        name, _, folder = text.partition("=")
        if not name or not folder:
            raise argparse.ArgumentTypeError(f"expected NAME=DIR or DIR, got {text!r}")
        return name, Path(folder)
    return Path(text).name or text, Path(text)


def register(subparsers) -> None:
    from cuvo.report.tables import LAYOUTS, METRICS
    from cuvo.trajectory.io import FORMATS
    from cuvo.trajectory.protocols import GT_SCALES, PROTOCOLS

    p = subparsers.add_parser("report", help="tables over many sequences (paper Tables I, II, IV) and figures (Fig. 9)",
                              description="Evaluation tables over many sequences and Fig. 9-like figures.")
    sub = p.add_subparsers(dest="report_command", metavar="{tables,figures}")

    t = sub.add_parser("tables", help="results folders against a dataset -> markdown + CSV tables",
                       description=("Evaluate one or more results folders (one estimate per sequence, e.g. what "
                                    "`cuvo run --out DIR/<seq>` writes) against ground truth, in the layout of the "
                                    "paper's Tables I (kitti), II (tartanair) and IV (tum), with averages and the "
                                    "protocol named."))
    t.add_argument("--results", action="append", type=_method_dir, default=None, metavar="[NAME=]DIR",
                   help="a method's results folder (repeat for several methods; rows in this order; with --preset "
                        "default cuvo-out/<preset>, what `cuvo run --preset` writes)")
    t.add_argument("--preset", default=None, metavar="tableN",
                   help="a paper table (table1 ... table4): its datasets, sequences, metrics and both protocols "
                        "(sim3; TartanVO's with per-frame ground-truth scale), printed beside the paper's numbers")
    src = t.add_mutually_exclusive_group()
    src.add_argument("--gt-dir", metavar="DIR", help="folder of ground-truth files named by sequence (e.g. KITTI poses/)")
    src.add_argument("--dataset", metavar="NAME", help="ground truth from a dataset adapter (kitti, tartanair_test, tum, eth3d, ...)")
    t.add_argument("--root", metavar="DIR", default=None, help="dataset root (default: config / CUVO_DATA_ROOT)")
    t.add_argument("--layout", choices=(*LAYOUTS, "custom"), default=None,
                   help="table layout (default: from --dataset; custom = the --sequences given)")
    t.add_argument("--sequences", default=None, metavar="A,B,...", help="only these columns (or, with custom, the columns)")
    t.add_argument("--metric", action="append", choices=tuple(METRICS), default=None,
                   help="metric(s) to tabulate (default ate; repeat for several)")
    t.add_argument("--protocol", choices=PROTOCOLS, default="sim3", help="evaluation protocol (default sim3)")
    t.add_argument("--gt-scale", choices=GT_SCALES, default="none", help="per-frame: TartanVO's ground-truth step scale")
    t.add_argument("--format", choices=FORMATS, default=None, help="format of the estimates (default: guessed)")
    t.add_argument("--gt-format", choices=FORMATS, default=None, help="format of the --gt-dir files (default: guessed)")
    t.add_argument("--max-diff", type=float, default=0.01, metavar="S", help="timestamp association tolerance (s)")
    t.add_argument("--out", metavar="DIR", default=None, help="write <layout>_<metric>.md/.csv and results.json here")
    t.set_defaults(func=run_tables)

    f = sub.add_parser("figures", help="Fig. 9-like figures from `cuvo run` output folders",
                       description=("For each run folder: the trajectory (over the ground truth when known), the "
                                    "network input image, first-layer feature maps of the pose network and the pose "
                                    "uncertainty map of one frame pair (re-run through the model), plus the per-frame "
                                    "uncertainty over time. Rows of all runs go into fig9.png."))
    f.add_argument("--run", action="append", required=True, metavar="DIR", help="a `cuvo run` output folder (repeat)")
    f.add_argument("--frame", type=int, default=None, metavar="K", help="pair (K, K+1) to visualise (default: middle)")
    f.add_argument("--compare", action="append", default=[], metavar="NAME=FILE",
                   help="another estimate to draw in the trajectory panels (applies to every run; repeat)")
    f.add_argument("--weights", default=None, metavar="NAME|PATH", help="model for the maps (default: the run's)")
    f.add_argument("--flow-weights", default=None, metavar="PATH", help="official SEA-RAFT weights")
    f.add_argument("--layer", default="firstconv", help="pose-network module whose output is shown (default firstconv)")
    f.add_argument("--protocol", choices=PROTOCOLS, default="sim3", help="alignment for the trajectory panels")
    f.add_argument("--device", default="cpu")
    f.add_argument("--out", metavar="DIR", required=True, help="output folder")
    f.set_defaults(func=run_figures)
    p.set_defaults(func=lambda args: _usage(p))


def _usage(parser) -> int:
    parser.print_help()
    return 1


# -- tables --------------------------------------------------------------------------------------------


def run_tables(args) -> int:
    from cuvo.report import tables as T

    if args.preset:
        return run_preset_tables(args)
    if not args.results:
        raise UserError("give --results [NAME=]DIR (repeat for several methods), or --preset tableN")
    if not (args.gt_dir or args.dataset):
        raise UserError("give the ground truth: --gt-dir DIR or --dataset NAME (or use --preset tableN)")
    layout_name = args.layout or DATASET_LAYOUT.get((args.dataset or "").lower())
    sequences = [s for s in (args.sequences or "").split(",") if s] or None
    if layout_name == "custom" or layout_name is None:
        if not sequences and args.dataset:
            from cuvo.data import registry
            from cuvo.data.roots import dataset_root

            adapter = registry.get_adapter(args.dataset)
            sequences = adapter.list_sequences(dataset_root(adapter.NAME, args.root))
        if not sequences:
            raise UserError("give --layout kitti|tartanair|tum, or --sequences A,B,... for a custom table")
        layout = T.custom_layout(sequences, name=args.dataset or "custom", title=f"{args.dataset or 'Sequences'}",
                                 dataset=args.dataset or "")
    else:
        layout = T.LAYOUTS[layout_name]
        if sequences:
            layout = T.subset_layout(layout, sequences)

    if args.gt_dir:
        gt_dir = Path(args.gt_dir)
        if not gt_dir.is_dir():
            raise UserError(f"{gt_dir}: ground-truth folder not found")
        ground_truth = T.ground_truth_from_dir(gt_dir, layout)
    else:
        from cuvo.data.registry import get_adapter
        from cuvo.data.roots import dataset_root

        ground_truth = T.ground_truth_from_dataset(args.dataset, dataset_root(get_adapter(args.dataset).NAME, args.root),
                                                   layout)
    if not ground_truth:
        raise UserError(f"no ground truth found for any of {', '.join(layout.labels)}")
    methods = dict(args.results)
    if len(methods) != len(args.results):
        raise UserError("two --results have the same method name; name them NAME=DIR")
    results = T.evaluate_methods(methods, ground_truth, layout, protocol=args.protocol, gt_scale=args.gt_scale,
                                 est_format=args.format, gt_format=args.gt_format, max_diff=args.max_diff)
    out = None
    if args.out:
        from cuvo.vo.writer import check_output_dir

        out = check_output_dir(args.out)
        (out / "results.json").write_text(T.results_to_json(results, layout) + "\n")
    for metric in args.metric or ["ate"]:
        table = T.build_table(results, layout, metric)
        text = T.to_markdown(table)
        print(text)
        print()
        if out is not None:
            stem = f"{layout.name}_{metric}"
            (out / f"{stem}.md").write_text(text + "\n")
            (out / f"{stem}.csv").write_text(T.to_csv(table))
    if out is not None:
        print(f"tables -> {out}/ ({', '.join(f'{layout.name}_{m}.md/.csv' for m in args.metric or ['ate'])}, results.json)")
    if all(r.error for r in results):
        raise UserError("no sequence could be evaluated (see the list above)")
    return 0


def run_preset_tables(args) -> int:
    """`report tables --preset tableN`: every protocol of `cuvo.report.presets.PROTOCOLS` x every metric of the
    table, in the paper's layout with its numbers; ground truth from the dataset adapters under --root."""
    from cuvo.cli.run_args import DEFAULT_OUT
    from cuvo.report import tables as T
    from cuvo.report.presets import PROTOCOLS, get_preset, part_root, preset_markdown

    preset = get_preset(args.preset)
    if args.gt_dir or args.dataset or args.layout or args.sequences:
        raise UserError("--preset names its datasets and sequences; leave out --gt-dir/--dataset/--layout/--sequences")
    methods = dict(args.results) if args.results else {"CUVO (this run)": Path(DEFAULT_OUT) / preset.name}
    if args.results and len(methods) != len(args.results):
        raise UserError("two --results have the same method name; name them NAME=DIR")
    ground_truth = []
    for part in preset.parts:
        root = part_root(part, args.root, len(preset.parts) == 1)
        ground_truth.append(T.ground_truth_from_dataset(part.dataset, root, part.layout))
    if not any(ground_truth):
        raise UserError(f"{preset.name}: no ground truth found under {args.root or 'the data root'} for any of its "
                        "sequences")
    out = None
    if args.out:
        from cuvo.vo.writer import check_output_dir

        out = check_output_dir(args.out)
    records, evaluated = [], False
    for protocol, gt_scale in PROTOCOLS:
        results = [T.evaluate_methods(methods, gt, part.layout, protocol=protocol, gt_scale=gt_scale,
                                      est_format=args.format, max_diff=args.max_diff)
                   for part, gt in zip(preset.parts, ground_truth)]
        evaluated = evaluated or any(not r.error for part in results for r in part)
        records += [dict(vars(r)) | {"dataset": part.dataset} for part, rs in zip(preset.parts, results) for r in rs]
        for metric in preset.metrics:
            tables = [T.build_table(rs, part.layout, metric) for part, rs in zip(preset.parts, results)]
            text = preset_markdown(preset, metric, tables)
            print(text)
            print()
            if out is not None:
                (out / f"{preset.name}_{metric}_{protocol}_{gt_scale}.md").write_text(text + "\n")
    if out is not None:
        (out / "results.json").write_text(json.dumps({"preset": preset.name, "results": records}, indent=2) + "\n")
        print(f"tables -> {out}/")
    if not evaluated:
        raise UserError(f"no sequence of {preset.name} could be evaluated (see the lists above)")
    return 0


# -- figures -------------------------------------------------------------------------------------------


def _read_run(folder: Path) -> dict:
    meta_path = folder / "run.json"
    if not meta_path.is_file():
        raise UserError(f"{folder}: not a `cuvo run` output folder (no run.json)")
    try:
        return json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise UserError(f"{meta_path}: not valid JSON ({exc})") from None


def run_figures(args) -> int:
    import numpy as np

    from cuvo.report.figures import Fig9Row, fig9, pair_visuals, plot_uncertainty_map, plot_uncertainty_series
    from cuvo.service.inputs import open_input
    from cuvo.service.options import RunOptions
    from cuvo.trajectory.protocols import load_trajectory
    from cuvo.vo.writer import check_output_dir, read_uncertainty
    from cuvo.weights.checkpoint import load_cuvo

    out = check_output_dir(args.out)
    compare = {}
    for item in args.compare:
        name, _, path = item.partition("=")
        if not path:
            raise UserError(f"--compare expects NAME=FILE, got {item!r}")
        compare[name] = load_trajectory(path)[0]
    rows, models = [], {}
    for run_dir in map(Path, args.run):
        meta = _read_run(run_dir)
        est, _, _ = load_trajectory(run_dir / meta.get("trajectory", "trajectory.txt"), meta.get("format"))
        sequence = open_input(RunOptions.reopen(meta.get("open_args") or {}))
        gt = sequence.ground_truth if sequence.has_ground_truth else None
        if gt is None and meta.get("ground_truth"):
            gt = load_trajectory(meta["ground_truth"], meta.get("open_args", {}).get("gt_format"))[0]
        n = min(len(sequence), len(est))
        k = n // 2 - 1 if args.frame is None else args.frame
        if not 0 <= k < n - 1:
            raise UserError(f"--frame {k}: the run has frames 0..{n - 1}, so pairs 0..{n - 2}")
        weights = args.weights or _run_weights(meta)
        key = (weights, args.flow_weights)
        if key not in models:
            models[key] = load_cuvo(weights, flow_weights=args.flow_weights)
        size = tuple(meta.get("network_size", (448, 640)))
        visuals = pair_visuals(models[key], sequence.image(k), sequence.image(k + 1), sequence.intrinsics, size,
                               layer=args.layer, device=args.device)
        name = _safe(meta.get("sequence") or run_dir.name)
        estimates = {"CUVO": est, **compare}
        rows.append(Fig9Row(name, estimates, gt, visuals, args.protocol))
        plot_uncertainty_map(out / f"{name}_uncertainty_map.png", visuals,
                             title=f"{name}: pair ({k}, {k + 1})")
        u_path = run_dir / meta.get("uncertainty", "uncertainty.txt")
        if u_path.is_file():
            t, values = read_uncertainty(u_path)
            if len(t):
                plot_uncertainty_series(out / f"{name}_uncertainty.png", t, values, title=f"{name}: per-frame uncertainty")
        print(f"{name}: pair ({k}, {k + 1}), feature channels {list(visuals.feature_channels)}, "
              f"pose uncertainty from {visuals.source}, mean flow U {float(np.mean(visuals.flow_uncertainty)):.3f}")
    path = fig9(out / "fig9.png", rows)
    print(f"figures -> {out}/ (fig9.png, <sequence>_uncertainty_map.png, <sequence>_uncertainty.png)", file=sys.stdout)
    return 0 if path else 1


def _run_weights(meta: dict) -> str:
    info = meta.get("weights") or {}
    source = info.get("source") if isinstance(info, dict) else None
    if not source:
        raise UserError("the run does not record its weights; pass --weights")
    return str(source)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in str(name)) or "run"
