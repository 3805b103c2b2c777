"""`cuvo experiment NAME`: the re-runnable experiments of docs/experiments.md (logic in `cuvo.experiments`).

    cuvo experiment stage1-augmentation --sizes 500,4000 --rows none,hmirror,analogy_loss --seeds 0,1
    cuvo experiment kitti-baselines --clip ../shared/data/kitti_odom_06_clip --weights CUVO=cuvo_synthetic
    cuvo experiment synthetic-baselines --seeds 5004,5005,5006,5007,5008 --style driving
    cuvo experiment error-sources --clip ../shared/data/kitti_odom_06_clip --seeds 5004,5005,5006,5007,5008
    cuvo experiment flow-epe --middlebury ../shared/data/middlebury_flow_other
    cuvo experiment real-validation --data ../shared/data --weights CUVO=cuvo_synthetic
    cuvo experiment stage2-modules --init runs/experiments/stage1_augmentation/analogy_loss_3000_s0
    cuvo experiment training-stages --init runs/experiments/stage1_augmentation/analogy_loss_3000_s0
    cuvo experiment stage2-augmentation --init runs/experiments/stage1_augmentation/analogy_loss_3000_s0

Each writes into --out: `results.json` (every number, the command and its options), `table*.md` and PNG plots.
A stage-1 grid is resumable: finished runs (their `summary.json`) are read back, not trained again.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cuvo.errors import UserError


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one integer")
    return values


def _named_weights(text: str) -> tuple[str, str]:
    name, sep, source = text.partition("=")
    return (name, source) if sep and name and source else (Path(text).stem or text, text)


def register(subparsers) -> None:
    from cuvo.cli.argtypes import positive_int
    from cuvo.experiments.stage1_augmentation import CONFIG, ROWS, TABLE8_ROWS

    p = subparsers.add_parser("experiment", help="re-runnable experiments (docs/experiments.md)",
                              description="Re-runnable experiments at a reduced scale (docs/experiments.md).")
    sub = p.add_subparsers(dest="experiment",
                           metavar="{stage1-augmentation,stage2-modules,training-stages,stage2-augmentation,"
                                   "kitti-baselines,synthetic-baselines,error-sources,flow-epe}")

    a = sub.add_parser("stage1-augmentation", help="Table VIII / Fig. 10 analogue: strategies x data sizes x seeds",
                       description="Stage-1 test loss and held-out ATE for each augmentation strategy at several "
                                   "training-set sizes and seeds (a resumable grid of `cuvo train` runs).")
    a.add_argument("--config", default=CONFIG, help="base stage-1 config (default: %(default)s)")
    a.add_argument("--sizes", type=_int_list, default=[300, 3000], help="training pairs (default 300,3000)")
    a.add_argument("--rows", default=",".join(TABLE8_ROWS),
                   help=f"strategies, from: {', '.join(ROWS)} (default: the Table VIII rows, %(default)s)")
    _add_grid_arguments(a, [0, 1, 2], "runs/experiments/stage1_augmentation")
    a.set_defaults(func=run_stage1_augmentation)

    from cuvo.experiments import stage2_augmentation, stage2_modules, training_stages

    _add_stage2_grid(sub, "stage2-modules", stage2_modules, run_stage2_modules,
                     "Table VI analogue: baseline, +C, +U, full in stage 2",
                     "Stage 2 of each module variant from the same stage-1 initialisation (a resumable grid of "
                     "`cuvo train` runs): held-out test loss and ATE.")
    _add_stage2_grid(sub, "training-stages", training_stages, run_training_stages,
                     "Table VII analogue: single-stage vs two-stage training",
                     "Stage 2 of the full model with and without the stage-1 initialisation (a resumable grid of "
                     "`cuvo train` runs): held-out test loss and ATE.")
    q = _add_stage2_grid(sub, "stage2-augmentation", stage2_augmentation, run_stage2_augmentation,
                         "Table IX analogue: augmentation strategies x data sizes in stage 2",
                         "Stage 2 of the full model with each augmentation strategy at several training-set sizes, "
                         "from one stage-1 initialisation (a resumable grid of `cuvo train` runs).")
    q.add_argument("--sizes", type=_int_list, default=[150, 600], help="training pairs (default 150,600)")

    k = sub.add_parser("kitti-baselines", help="CUVO vs classical VO vs constant velocity on a real KITTI clip",
                       description="Run CUVO models and the classical / constant-velocity baselines on a KITTI clip "
                                   "and evaluate all under the same protocols.")
    k.add_argument("--clip", required=True, help="clip folder: image_0/, calib.txt, poses.txt [, times*.txt]")
    k.add_argument("--max-frames", type=positive_int, default=None)
    k.add_argument("--out", default="runs/experiments/kitti_baselines", help="output folder (default: %(default)s)")
    k.set_defaults(func=run_kitti_baselines)

    s = sub.add_parser("synthetic-baselines", help="CUVO vs classical VO vs constant velocity on held-out renders",
                       description="Render held-out synthetic sequences (seeds no training used) and evaluate CUVO "
                                   "models and the baselines on each under the same protocols.")
    s.add_argument("--seeds", type=_int_list, default=[5004, 5005, 5006, 5007, 5008],
                   help="world seeds (default 5004-5008: driving worlds with 15-82 degree turns)")
    s.add_argument("--style", default="driving", help="camera motion: driving, handheld, rotation, hover")
    s.add_argument("--frames", type=positive_int, default=24)
    s.add_argument("--size", default="448x640", help="rendered frame size HxW (default 448x640)")
    s.add_argument("--out", default="runs/experiments/synthetic_baselines", help="output folder (default: %(default)s)")
    s.set_defaults(func=run_synthetic_baselines)
    for q in (k, s):
        q.add_argument("--weights", action="append", type=_named_weights, default=None, metavar="[NAME=]NAME|PATH",
                       help="a CUVO model (bundled name or checkpoint); repeat for several (default: CUVO=cuvo_synthetic)")
        q.add_argument("--device", default="cpu")
        q.add_argument("--refine", action="store_true",
                       help="also a row '<model> + refine' per model (cuvo run --refine; beyond the paper)")
        q.add_argument("--flow-dis", action="store_true",
                       help="also a row '<model> + DIS flow' per model: its pose network on OpenCV's DIS flow "
                            "(cuvo run --flow dis, ultrafast preset; beyond the paper)")

    e = sub.add_parser("error-sources", help="the pose network on exact, DIS and its own flow (which half to improve)",
                       description="One CUVO model's pose network on three flows: the renderer's exact flow "
                                   "(rendered clips), OpenCV's DIS flow and the model's own SEA-RAFT flow, on "
                                   "held-out renders and a real KITTI clip, next to the classical and "
                                   "constant-velocity baselines.")
    e.add_argument("--clip", action="append", default=None,
                   help="a KITTI clip folder (image_0/, calib.txt, poses.txt); repeatable")
    e.add_argument("--seeds", type=_int_list, default=[5004, 5005, 5006, 5007, 5008],
                   help="rendered driving worlds (default 5004-5008, as synthetic-baselines)")
    e.add_argument("--frames", type=positive_int, default=24, help="frames per rendered world (default 24)")
    e.add_argument("--weights", default="cuvo_synthetic", help="the CUVO model (bundled name or checkpoint)")
    e.add_argument("--dis-preset", default="ultrafast", choices=("ultrafast", "fast", "medium"))
    e.add_argument("--out", default="runs/experiments/error_sources", help="output folder (default: %(default)s)")
    e.set_defaults(func=run_error_sources)

    f = sub.add_parser("flow-epe", help="the model's flow network on real flow ground truth (Middlebury), next to "
                                        "zero flow and DIS",
                       description="End-point error of a CUVO model's SEA-RAFT (at the frames' own size and at the "
                                   "model's network size), zero flow and OpenCV's DIS on Middlebury scenes.")
    f.add_argument("--middlebury", required=True, help="folder of scene folders (frame10.png, frame11.png, flow10.flo)")
    f.add_argument("--weights", default="cuvo_synthetic", help="the CUVO model (bundled name or checkpoint)")
    f.add_argument("--out", default="runs/experiments/flow_epe", help="output folder (default: %(default)s)")
    f.set_defaults(func=run_flow_epe)

    v = sub.add_parser("real-validation", help="the validation protocol: real clips with ground truth and rendered "
                                               "validation worlds (choose models here, never on a test clip)",
                       description="Pure CUVO, CUVO on DIS flow, CUVO on the full field of view, the classical VO "
                                   "and constant velocity on the real validation clips (KITTI 06, TUM fr1/rpy) "
                                   "and rendered validation worlds of each motion kind: ATE under both protocols, "
                                   "per-frame RPE rotation, and per-pair rotation errors against the true "
                                   "rotation and the model's uncertainty.")
    v.add_argument("--data", required=True, help="the shared data folder holding the validation clips")
    v.add_argument("--weights", action="append", type=_named_weights, default=None, metavar="[NAME=]NAME|PATH",
                   help="a CUVO model (bundled name or checkpoint); repeat for several (default: CUVO=cuvo_synthetic)")
    v.add_argument("--no-worlds", action="store_true", help="only the real clips, not the rendered worlds")
    v.add_argument("--device", default="cpu")
    v.add_argument("--out", default="runs/experiments/real_validation", help="output folder (default: %(default)s)")
    v.set_defaults(func=run_real_validation)
    p.set_defaults(func=lambda args: (p.print_help(), 1)[1])
    for q in sub.choices.values():  # every experiment: --threads, applied before it starts
        q.add_argument("--threads", type=positive_int, default=None, metavar="N",
                       help="CPU threads for PyTorch (default: the cores idle at start)")
        q.set_defaults(func=_with_threads(q.get_default("func")))


def _with_threads(func):
    def run(args) -> int:
        from cuvo.cli.model_args import apply_threads

        apply_threads(args.threads)
        return func(args)

    return run


def _slug(name: str) -> str:
    """A file name for a method: `classical (ORB + E)` -> `classical_orb_e`."""
    return "_".join("".join(c if c.isalnum() else " " for c in name.lower()).split()) or "method"


def _add_stage2_grid(sub, name: str, experiment, func, help_text: str, description: str):
    """A stage-2 grid command for `experiment` (a module with CONFIG and ROWS) started from one stage-1 run;
    returns its parser."""
    q = sub.add_parser(name, help=help_text, description=description)
    q.add_argument("--init", required=True, help="stage-1 run folder (of configs/experiments/stage1_small.yaml)")
    q.add_argument("--config", default=experiment.CONFIG, help="base stage-2 config (default: %(default)s)")
    q.add_argument("--rows", default=",".join(experiment.ROWS), help="rows (default: all)")
    _add_grid_arguments(q, [0], f"runs/experiments/{name.replace('-', '_')}")
    q.set_defaults(func=func)
    return q


def _add_grid_arguments(p, seeds: list[int], out: str) -> None:
    """The options every training grid takes."""
    from cuvo.cli.argtypes import positive_int

    p.add_argument("--seeds", type=_int_list, default=seeds, help=f"seeds (default {','.join(map(str, seeds))})")
    p.add_argument("--steps", type=positive_int, default=None, help="optimizer steps per run (default: the config's)")
    p.add_argument("--out", default=out, help="grid folder (default: %(default)s)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="extra override for every run")
    p.add_argument("--report-only", action="store_true",
                   help="train nothing: tabulate the finished runs, cells not run are marked so")
    p.add_argument("--revalidate", action="store_true",
                   help="recompute each finished run's held-out metrics from its final checkpoint with the current "
                        "metric code (e.g. metrics added after it was trained); cached in <run>/revalidated.json")
    p.add_argument("--merge", action="append", default=[], metavar="RESULTS_JSON",
                   help="also tabulate the runs recorded in this results.json (e.g. cells trained on another "
                        "machine) that have no finished run in --out, with their metrics as recorded (not "
                        "revalidated); they must have this grid's overrides (repeatable)")


def _writable(out: str) -> Path:
    from cuvo.vo.writer import check_output_dir

    return check_output_dir(out)


METRICS = {"loss": "held-out test loss", "trans_dir_err_deg": "translation direction error [deg]",
           "rot_err_deg": "rotation error [deg]", "ate": "ATE on held-out sequences [m]",
           "trans_flipped_fraction": "held-out pairs with the translation pointing backwards (share)",
           "seq_trans_flipped_fraction": "held-out sequence steps with the translation pointing backwards (share)"}
"""Validation metrics tabulated by the training grids (keys of `summary.json` "val")."""


def _grid(runs, out: Path, args, train=None) -> list[dict]:
    """`run_grid` of `runs` in `out` as the options say (--report-only, --revalidate, --merge)."""
    from cuvo.experiments.grid import RecordMismatch, run_grid

    recorded = []
    for path in args.merge:
        try:
            content = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise UserError(f"--merge {path}: cannot read it as JSON ({exc})") from None
        if not isinstance(content, dict) or not isinstance(content.get("records"), list):
            raise UserError(f"--merge {path}: not a grid's results.json (no 'records' list)")
        recorded += content["records"]
    try:
        return run_grid(runs, out, train=train, log=lambda m: print(m, flush=True), train_missing=not args.report_only,
                        revalidate=args.revalidate, recorded=recorded)
    except RecordMismatch as exc:
        raise UserError(f"--merge: {exc}") from None


def _rows(text: str) -> list[str]:
    return [r.strip() for r in text.split(",") if r.strip()]


def _report_grid(args, out: Path, records, rows, sizes, labels, title: str, plots: bool,
                 columns: dict | None = None) -> None:
    from cuvo.experiments.summary import aggregate, markdown_table, plot_metric

    tables = []
    ran = {(r["labels"].get("row"), r["labels"].get("pairs")) for r in records}
    for metric, what in METRICS.items():
        stats = aggregate(records, metric)
        if not stats:
            continue
        measured = sum(s["n"] for s in stats.values())
        note = "" if measured == len(records) else (
            f"measured in {measured} of the {len(records)} runs (the other records lack it, or hold no finite "
            f"value; `--revalidate` recomputes the metrics of runs whose folders are kept)\n\n")
        tables.append(f"### {what}\n\n" + note + markdown_table(stats, rows, sizes, labels,
                                                                 reference=rows[0] if rows else None,
                                                                 columns=columns, ran=ran))
        if plots:
            plot_metric(out / f"{metric}.png", stats, rows, sizes, what, labels, title=f"{title}: {what}")
    (out / "table.md").write_text("\n\n".join(tables) + "\n")
    options = {k: v for k, v in vars(args).items() if k != "func"}
    (out / "results.json").write_text(json.dumps({"argv": sys.argv[1:], "options": options, "rows": rows,
                                                  "records": records}, indent=2, default=str) + "\n")
    print("\n\n".join(tables))
    print(f"\nresults -> {out / 'results.json'}, tables -> {out / 'table.md'}" + (f", plots -> {out}/*.png" if plots else ""))


def run_stage1_augmentation(args) -> int:
    from cuvo.experiments.stage1_augmentation import PAPER_LABELS, build_runs

    if not Path(args.config).is_file():
        raise UserError(f"--config {args.config}: no such file (run from the repository root or pass --config)")
    rows = _rows(args.rows)
    try:
        runs = build_runs(args.sizes, rows, args.seeds, args.steps, args.config, tuple(args.set))
    except ValueError as exc:
        raise UserError(f"--rows: {exc}") from None
    out = _writable(args.out)
    records = _grid(runs, out, args)
    _report_grid(args, out, records, rows, args.sizes, PAPER_LABELS, "stage 1 (reduced) vs training pairs", True)
    return 0


def run_stage2_modules(args) -> int:
    from cuvo.experiments import stage2_modules

    return _run_stage2_grid(args, stage2_modules, "stage 2 (reduced)")


def run_training_stages(args) -> int:
    from cuvo.experiments import training_stages

    return _run_stage2_grid(args, training_stages, "single vs two-stage training (reduced)")


def run_stage2_augmentation(args) -> int:
    from cuvo.experiments import stage2_augmentation

    return _run_stage2_grid(args, stage2_augmentation, "stage 2 (reduced) vs training pairs", sizes=args.sizes)


def _run_stage2_grid(args, experiment, title: str, sizes: list[int] | None = None) -> int:
    """A stage-2 grid of `experiment` (a module with `build_runs` and `PAPER_LABELS`) from one stage-1 run;
    with `sizes`, one column per training-set size (and plots), else one column over seeds."""
    from cuvo.train.stage2 import train

    PAPER_LABELS, build_runs = experiment.PAPER_LABELS, experiment.build_runs
    if not Path(args.config).is_file():
        raise UserError(f"--config {args.config}: no such file (run from the repository root or pass --config)")
    if not Path(args.init).exists():
        raise UserError(f"--init {args.init}: no such stage-1 run")
    rows = _rows(args.rows)
    try:
        grid_args = (rows, args.seeds, args.init) if sizes is None else (sizes, rows, args.seeds, args.init)
        runs = build_runs(*grid_args, args.steps, args.config, tuple(args.set))
    except ValueError as exc:
        raise UserError(f"--rows: {exc}") from None
    out = _writable(args.out)
    records = _grid(runs, out, args, train=train)
    if sizes is None:
        _report_grid(args, out, records, rows, [0], PAPER_LABELS, title, False,
                     columns={0: "mean ± std over seeds (n), change against the first row"})
    else:
        _report_grid(args, out, records, rows, sizes, PAPER_LABELS, title, True)
    return 0


def _models(args) -> tuple[list, dict]:
    from cuvo.weights.checkpoint import load_cuvo

    weights = args.weights or [("CUVO", "cuvo_synthetic")]
    return weights, {name: load_cuvo(source) for name, source in weights}


def _write_clip_results(out: Path, clip, weights, models, trajectories, table, prefix: str = "") -> None:
    from cuvo.experiments.baselines import markdown_table
    from cuvo.report.figures import plot_trajectories
    from cuvo.trajectory.io import write_tum

    for name, (traj, _) in trajectories.items():
        write_tum(out / f"{prefix}{_slug(name)}.txt", traj)
    estimates = {name: traj for name, (traj, _) in trajectories.items()}
    plot_trajectories(out / f"{prefix}trajectories.png", estimates, clip.gt, protocol="tartanvo", gt_scale="per-frame",
                      title=f"{clip.name}: {len(clip.frames)} frames, steps scaled to the ground truth (TartanVO)")
    (out / f"{prefix}table.md").write_text(markdown_table(table) + "\n")


def run_kitti_baselines(args) -> int:
    from cuvo.models.provenance import weights_record
    from cuvo.experiments.baselines import evaluate_methods, load_clip, markdown_table, run_methods

    out = _writable(args.out)
    clip = load_clip(args.clip, args.max_frames)
    weights, models = _models(args)
    trajectories = run_methods(clip, models, device=args.device, refine=args.refine, flow_dis=args.flow_dis)
    table = evaluate_methods(trajectories, clip.gt)
    _write_clip_results(out, clip, weights, models, trajectories, table)
    (out / "results.json").write_text(json.dumps({
        "argv": sys.argv[1:], "clip": str(args.clip), "frames": len(clip.frames), "intrinsics": clip.intrinsics,
        "weights": {name: {"source": source, **weights_record(models[name]).to_json()} for name, source in weights},
        "results": table}, indent=2, default=str) + "\n")
    print(markdown_table(table))
    print(f"\nresults -> {out / 'results.json'}, plot -> {out / 'trajectories.png'}")
    return 0


def run_synthetic_baselines(args) -> int:
    from cuvo.models.provenance import weights_record
    from cuvo.cli.argtypes import parse_size
    from cuvo.experiments.baselines import evaluate_methods, markdown_table, mean_table, render_clip, run_methods

    try:
        size = parse_size(args.size)
    except argparse.ArgumentTypeError as exc:
        raise UserError(f"--size: {exc}") from None
    out = _writable(args.out)
    weights, models = _models(args)
    per_sequence = {}
    for seed in args.seeds:
        clip = render_clip(seed, args.style, args.frames, size)
        trajectories = run_methods(clip, models, device=args.device, refine=args.refine, flow_dis=args.flow_dis)
        table = evaluate_methods(trajectories, clip.gt)
        _write_clip_results(out, clip, weights, models, trajectories, table, prefix=f"{clip.name}_")
        per_sequence[clip.name] = {"path_length_m": clip.gt.length_m, "results": table}
        print(f"{clip.name} (ground-truth path {clip.gt.length_m:.2f} m):\n{markdown_table(table)}\n", flush=True)
    mean = mean_table([v["results"] for v in per_sequence.values()])
    (out / "table.md").write_text(markdown_table(mean) + "\n")
    (out / "results.json").write_text(json.dumps({
        "argv": sys.argv[1:], "style": args.style, "frames": args.frames, "size": list(size), "seeds": args.seeds,
        "weights": {name: {"source": source, **weights_record(models[name]).to_json()} for name, source in weights},
        "sequences": per_sequence, "mean": mean}, indent=2, default=str) + "\n")
    print(f"mean over {len(per_sequence)} sequences:\n{markdown_table(mean)}")
    print(f"\nresults -> {out / 'results.json'}, tables -> {out / 'table.md'}")
    return 0


def run_error_sources(args) -> int:
    from cuvo.models.provenance import network_size, weights_record
    from cuvo.experiments import error_sources as es
    from cuvo.experiments.baselines import evaluate_methods, load_clip, mean_table, run_methods
    from cuvo.weights.checkpoint import load_cuvo

    out = _writable(args.out)
    model = load_cuvo(args.weights)
    size = network_size(model)
    sections, results = [], {}

    def one(clip, prepared):
        table = es.evaluate_clip(model, prepared, args.dis_preset)
        baselines = evaluate_methods(run_methods(clip, {}), clip.gt)
        results[clip.name] = {"frames": len(clip.frames), "path_length_m": clip.gt.length_m, "sources": table,
                              "baselines": baselines}
        print(f"{clip.name} ({len(clip.frames)} frames, {clip.gt.length_m:.1f} m):\n"
              f"{es.markdown_rows(table, baselines)}", flush=True)
        return table, baselines

    rendered = []
    for seed in args.seeds:
        clip, prepared = es.render_prepared(seed, size, frames=args.frames)
        rendered.append(one(clip, prepared))
    if rendered:
        mean = es.mean_over_clips([t for t, _ in rendered])
        mean_baselines = mean_table([b for _, b in rendered])
        results["rendered_mean"] = {"seeds": args.seeds, "sources": mean, "baselines": mean_baselines}
        sections.append(f"### Held-out rendered driving worlds {', '.join(map(str, args.seeds))} (mean)\n\n"
                        + es.markdown_rows(mean, mean_baselines))
    for folder in args.clip or []:
        clip = load_clip(folder)
        table, baselines = one(clip, es.prepare_clip(clip, size))
        sections.append(f"### {clip.name} (real, {len(clip.frames)} frames)\n\n" + es.markdown_rows(table, baselines))
    text = "\n".join(sections)
    (out / "table.md").write_text(text)
    (out / "results.json").write_text(json.dumps({
        "argv": sys.argv[1:], "weights": {"source": args.weights, **weights_record(model).to_json()},
        "network_size": list(size), "dis_preset": args.dis_preset, "results": results}, indent=2, default=str) + "\n")
    print(text)
    print(f"results -> {out / 'results.json'}, table -> {out / 'table.md'}")
    return 0


def run_flow_epe(args) -> int:
    from cuvo.models.provenance import network_size, weights_record
    from cuvo.experiments import flow_epe
    from cuvo.weights.checkpoint import load_cuvo

    scenes = flow_epe.find_scenes(args.middlebury)
    out = _writable(args.out)
    model = load_cuvo(args.weights).eval()
    per_scene = {}
    for folder in scenes:
        per_scene[folder.name] = flow_epe.evaluate_scene(model, folder)
        print(f"{folder.name}: " + ", ".join(f"{k} {v['epe']:.3f}" for k, v in per_scene[folder.name].items()),
              flush=True)
    text = flow_epe.markdown_table(per_scene)
    (out / "table.md").write_text(text)
    (out / "results.json").write_text(json.dumps({
        "argv": sys.argv[1:], "weights": {"source": args.weights, **weights_record(model).to_json()},
        "network_size": list(network_size(model)), "flow_iters": model.config.flow_iters,
        "scenes": per_scene}, indent=2, default=str) + "\n")
    print(text)
    print(f"results -> {out / 'results.json'}, table -> {out / 'table.md'}")
    return 0


def run_real_validation(args) -> int:
    from cuvo.models.provenance import weights_record
    import warnings

    import numpy as np

    from cuvo.experiments import real_validation as rv
    from cuvo.experiments.baselines import (DIS_ROW, FULL_VIEW_ROW, evaluate_methods, load_clip, markdown_table,
                                            mean_table, render_clip, run_methods)

    data = Path(args.data)
    missing = [name for name in rv.VALIDATION_CLIPS if not (data / name).is_dir()]
    if missing:
        raise UserError(f"{data}: no validation clip folder {', '.join(missing)}")
    out = _writable(args.out)
    weights, models = _models(args)
    clips = [load_clip(data / name) for name in rv.VALIDATION_CLIPS]
    if not args.no_worlds:
        clips += [render_clip(seed, style) for style, seeds in rv.VALIDATION_WORLDS.items() for seed in seeds]
    per_clip, analysis, for_targets = {}, {}, {}
    for clip in clips:
        uncertainty: dict = {}
        real = clip.name in rv.VALIDATION_CLIPS  # a render is already at its full field of view
        trajectories = run_methods(clip, models, device=args.device, flow_dis=True, full_view=real,
                                   uncertainty=uncertainty)
        table = evaluate_methods(trajectories, clip.gt)
        _write_clip_results(out, clip, weights, models, trajectories, table, prefix=f"{clip.name}_")
        per_clip[clip.name] = {"frames": len(clip.frames), "intrinsics": clip.intrinsics, "results": table}
        analysis[clip.name] = {}
        for name in models:
            for row in (name, DIS_ROW.format(name=name)) + ((FULL_VIEW_ROW.format(name=name),) if real else ()):
                errors = rv.pair_errors(trajectories[row][0].T_w_c, clip.gt.T_w_c)
                with warnings.catch_warnings():  # rows without uncertainty (DIS flow) are all NaN
                    warnings.simplefilter("ignore", RuntimeWarning)
                    u_r = np.nanmean(uncertainty[row][:, 3:], axis=1)
                analysis[clip.name][row] = {
                    "rotation_error_by_gt_rotation_deg": rv.binned(errors.rotation_error_deg, errors.gt_rotation_deg,
                                                                   rv.ROTATION_BINS_DEG),
                    "rotation_error_deg": errors.rotation_error_deg.tolist(),
                    "gt_rotation_deg": errors.gt_rotation_deg.tolist(),
                    "spearman_u_r_vs_rotation_error": rv.spearman(u_r, errors.rotation_error_deg),
                    "worst_pairs": [int(i) for i in np.argsort(-errors.rotation_error_deg)[:5]]}
        classical = rv.pair_errors(trajectories[rv.CLASSICAL][0].T_w_c, clip.gt.T_w_c)
        analysis[clip.name][rv.CLASSICAL] = {
            "rotation_error_by_gt_rotation_deg": rv.binned(classical.rotation_error_deg, classical.gt_rotation_deg,
                                                           rv.ROTATION_BINS_DEG),
            "rotation_error_deg": classical.rotation_error_deg.tolist()}
        if real:
            for_targets[clip.name] = (table, next(iter(models)))
        print(f"{clip.name} ({len(clip.frames)} frames, ground-truth path {clip.gt.length_m:.2f} m):\n"
              f"{markdown_table(table)}\n", flush=True)
    worlds = {name: v["results"] for name, v in per_clip.items() if name not in rv.VALIDATION_CLIPS}
    mean_worlds = mean_table(list(worlds.values())) if worlds else None
    targets = rv.targets(for_targets)
    tables = {name: v["results"] for name, v in per_clip.items()}
    selection = {name: rv.selection_score(tables, name) for name in models}
    lines = []
    for name, v in per_clip.items():
        lines += [f"## {name} ({v['frames']} frames)", "", markdown_table(v["results"]), ""]
    if mean_worlds:
        lines += [f"## rendered validation worlds, mean of {len(worlds)}", "", markdown_table(mean_worlds), ""]
    lines += ["## targets (pure model on the real clips)", "",
              f"| clip | ATE [m] {rv.ATE_KEY} model | classical | met | RPE rot per frame [deg] model | classical | "
              f"ratio | met (<= {rv.ROTATION_FACTOR:g}x) |", "|---|---|---|---|---|---|---|---|"]
    for clip, t in targets.items():
        lines.append(f"| {clip} | {t['ate']:.3f} | {t['ate_classical']:.3f} | {'yes' if t['ate_met'] else 'no'} | "
                     f"{t['rpe_rot_deg']:.3f} | {t['rpe_rot_deg_classical']:.3f} | {t['rot_ratio']:.2f} | "
                     f"{'yes' if t['rot_met'] else 'no'} |")
    lines += ["", "## error analysis: per-pair rotation error [deg] by the pair's true rotation (median, pairs)", ""]
    edges = None
    for clip, rows in analysis.items():
        for row, a in rows.items():
            bins = a["rotation_error_by_gt_rotation_deg"]
            if edges is None:
                edges = [f"{b['lo']:g}-{b['hi']:g}" if b["hi"] != float("inf") else f">{b['lo']:g}" for b in bins]
                lines += ["| clip | method | " + " | ".join(f"true {e}" for e in edges) + " | rmse | ρ(u_r, error) |",
                          "|---|---|" + "---|" * (len(edges) + 2)]
            errors = a.get("rotation_error_deg")
            rmse = f"{float(np.sqrt(np.mean(np.square(errors)))):.3f}" if errors else "–"
            rho = a.get("spearman_u_r_vs_rotation_error")
            cells = [f"{b['median']:.2f} ({b['pairs']})" if b["median"] is not None else "–" for b in bins]
            lines.append(f"| {clip} | {row} | " + " | ".join(cells) + f" | {rmse} | "
                         f"{'–' if rho is None or rho != rho else f'{rho:+.2f}'} |")
    lines += ["", "## selection (targets met on the real clips, then the score S: lower is better, 1 = the classical "
              "VO's level; `cuvo.experiments.real_validation.selection_score`)", "",
              "| model | targets met (of 4) | S |", "|---|---|---|"]
    lines += [f"| {name} | {s['targets_met']} | {s['score']:.3f} |" for name, s in selection.items()]
    (out / "table.md").write_text("\n".join(lines) + "\n")
    (out / "results.json").write_text(json.dumps({
        "argv": sys.argv[1:], "clips": list(rv.VALIDATION_CLIPS),
        "worlds": {} if args.no_worlds else {k: list(v) for k, v in rv.VALIDATION_WORLDS.items()},
        "weights": {name: {"source": source, **weights_record(models[name]).to_json()} for name, source in weights},
        "sequences": per_clip, "mean_worlds": mean_worlds, "targets": targets, "selection": selection,
        "analysis": analysis},
        indent=2, default=str) + "\n")
    print("\n".join(lines[-(len(targets) + len(selection) + 10):]))
    print(f"\nresults -> {out / 'results.json'}, tables -> {out / 'table.md'}")
    return 0
