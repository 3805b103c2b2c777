"""`cuvo data`: inspect dataset trees.

    cuvo data check --dataset kitti --root /data/kitti/dataset [--deep] [--json]
    cuvo data check --dataset folder --root frames/ --intrinsics 718.9,718.9,607.2,185.2
    cuvo data list

`check` lists the sequences, frames and ground truth it found; for a wrong or incomplete tree it says what
is missing and prints the layout it expected, and exits with status 1. Without `--root` the root comes from
`--config` (data.roots.NAME / data.root) or `$CUVO_DATA_ROOT`.
"""

from __future__ import annotations

import sys

import yaml


def register(subparsers) -> None:
    parser = subparsers.add_parser("data", help="inspect dataset trees (check, list)",
                                   description="Inspect dataset trees.")
    sub = parser.add_subparsers(dest="data_command", metavar="ACTION")
    check = sub.add_parser("check", help="list what a dataset tree holds and what is missing",
                           description="List the sequences, frames and ground truth of a dataset tree; for a "
                                       "broken tree say what is missing and the expected layout (exit 1).")
    check.add_argument("--dataset", required=True, help="tartanair, tartanair_test, kitti, tum, euroc, eth3d, folder, video")
    check.add_argument("--root", help="dataset root (default: from --config or $CUVO_DATA_ROOT)")
    check.add_argument("--config", help="YAML config with data.root / data.roots.NAME")
    check.add_argument("--camera", help="KITTI: image_0..image_3; EuRoC: cam0/cam1; TUM: fr1/fr2/fr3")
    check.add_argument("--intrinsics", help="folder/video: 'fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]' or an intrinsics file")
    check.add_argument("--deep", action="store_true", help="decode every frame (default: first and last)")
    check.add_argument("--json", action="store_true", help="print the report as JSON")
    check.set_defaults(func=run_check)
    lister = sub.add_parser("list", help="list the supported datasets and their layouts")
    lister.set_defaults(func=run_list)
    parser.set_defaults(func=lambda args: (parser.print_help(), 1)[1])


def _options(args) -> dict:
    from cuvo.data.registry import get_adapter
    from cuvo.errors import UserError

    name = get_adapter(args.dataset).NAME
    options = {}
    if args.camera:
        if name not in ("kitti", "euroc", "tum"):
            raise UserError("--camera applies to --dataset kitti, euroc or tum")
        options["camera"] = args.camera
    if args.intrinsics:
        if name not in ("folder", "video"):
            raise UserError("--intrinsics applies to --dataset folder or video")
        options["camera"] = args.intrinsics
    return options


def run_check(args) -> int:
    from cuvo.data.check import check_dataset
    from cuvo.data.roots import dataset_root
    from cuvo.errors import UserError

    config = None
    if args.config:
        try:
            with open(args.config, encoding="utf-8") as f:
                config = yaml.safe_load(f)
        except OSError as exc:
            raise UserError(f"{args.config}: cannot read config ({exc.strerror or exc})") from None
        except yaml.YAMLError as exc:
            raise UserError(f"{args.config}: not valid YAML ({exc})") from None
    root = dataset_root(args.dataset.lower(), args.root, config)
    report = check_dataset(args.dataset, root, deep=args.deep, **_options(args))
    print(report.to_json() if args.json else report.format())
    if not report.ok:  # the report says what; stderr gets the one line every failed command gives
        why = f"{len(report.problems)} problem(s), listed above" if report.problems else "no sequences found"
        raise UserError(f"{args.dataset} tree at {root}: {why}")
    return 0


def run_list(args) -> int:
    from cuvo.data.registry import dataset_names, get_adapter

    for name in dataset_names():
        adapter = get_adapter(name)
        print(f"{name}: {adapter.DESCRIPTION}")
        for line in adapter.LAYOUT.splitlines():
            print(f"    {line}")
    sys.stdout.flush()
    return 0


def run(args) -> int:
    return args.func(args)
