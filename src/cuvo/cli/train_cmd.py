"""`cuvo train`: two-stage training (paper §IV-A) from a YAML config, resumable, single- or multi-process.

    cuvo train --config smoke/stage1                      # a shipped preset by name (--list-presets)
    cuvo train --config configs/stage1.yaml data.train.root=/data/tartanair trainer.batch_size=64
    cuvo train --resume runs/stage1                       # continue where it stopped (its saved config)
    torchrun --nproc_per_node 4 -m cuvo train --config configs/stage2.yaml init.checkpoint=runs/stage1
    cuvo train --config configs/stage1.yaml --print-config   # the resolved config, every field explained
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cuvo.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train", help="train the pose network (stage 1) or CUVO (stage 2) from a YAML config",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", "-c", help="YAML config file or preset name (`--list-presets`; `extends:` chains presets)")
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE",
                   help="config overrides with dotted keys and YAML values, e.g. trainer.batch_size=32")
    p.add_argument("--resume", nargs="?", const="auto", default=None, metavar="PATH",
                   help="continue a run: a run folder or checkpoint folder (no PATH: the config's run folder); "
                        "without --config the checkpoint's saved config is used")
    p.add_argument("--device", help="shorthand for trainer.device=... (auto, cpu, cuda, cuda:N)")
    p.add_argument("--output-dir", help="shorthand for output_dir=...")
    p.add_argument("--name", help="shorthand for name=... (the run folder is OUTPUT_DIR/NAME)")
    p.add_argument("--run-dir", help="the run folder itself (instead of OUTPUT_DIR/NAME)")
    p.add_argument("--print-config", action="store_true",
                   help="print the resolved config with each field's documentation and exit")
    p.add_argument("--list-presets", action="store_true", help="list the shipped presets (paper and ours side by side) and exit")
    p.set_defaults(func=run)


def _list_presets() -> int:
    """Paper presets beside ours (`exact/...`), then the presets without a paper twin."""
    from cuvo.train.config import PRESETS_DIR, list_presets

    rows = list_presets()
    paired = [r for r in rows if r[0] is not None and r[1] is not None]
    single = [r for r in rows if r[0] is None or r[1] is None]
    print(f"presets shipped in {PRESETS_DIR} (pass a name, e.g. `--config stage1`, or any YAML file)")
    print()
    head = ("paper (the paper's settings)", "ours (exact reversal, additions)")
    width = max([len(head[0])] + [len(r[0]) for r in paired])
    width2 = max([len(head[1])] + [len(r[1]) for r in paired])
    print(f"{head[0]:<{width}}  {head[1]:<{width2}}  description")
    for paper, ours, description in paired:
        print(f"{paper:<{width}}  {ours:<{width2}}  {description}")
    if single:
        print()
        print("other presets (ours, no paper twin):")
        width3 = max(len(r[0] or r[1]) for r in single)
        for paper, ours, description in single:
            print(f"{(paper or ours):<{width3}}  {description}")
    return 0


def run(args) -> int:
    from cuvo.train.config import config_from_yaml_text, explain, load_config, parse_override

    if args.list_presets:
        return _list_presets()
    overrides = list(args.overrides)
    resume = args.resume
    if resume not in (None, "auto") and "=" in resume and not Path(resume).exists():
        overrides.insert(0, resume)  # `--resume key=value`: argparse gave the override to --resume
        resume = "auto"
    for flag, key in ((args.device, "trainer.device"), (args.output_dir, "output_dir"), (args.name, "name")):
        if flag is not None:
            overrides.append(f"{key}={flag}")
    for text in overrides:
        parse_override(text)  # a malformed override fails before anything is loaded

    run_dir = Path(args.run_dir) if args.run_dir else None
    if args.config:
        cfg = load_config(args.config, overrides)
    elif resume is not None:
        from cuvo.train.checkpoint import load_checkpoint, resolve_checkpoint
        from cuvo.train.config import config_from_dict
        import yaml

        where = Path(run_dir) if (resume == "auto" and run_dir) else Path(resume)
        if resume == "auto" and run_dir is None:
            raise UserError("--resume without a path needs --config (to find the run folder) or --run-dir")
        ckpt_path = resolve_checkpoint(where)
        ckpt = load_checkpoint(ckpt_path)
        base = config_from_yaml_text(ckpt.config_yaml, str(ckpt_path / "config.yaml"))
        cfg = config_from_dict(yaml.safe_load(ckpt.config_yaml), str(ckpt_path / "config.yaml"), overrides) \
            if overrides else base
        resume = str(ckpt_path)
        if run_dir is None:
            run_dir = ckpt_path.parent.parent
    else:
        raise UserError("give --config FILE (see `cuvo train --list-presets`) or --resume PATH")

    if resume not in (None, "auto") and run_dir is None:
        from cuvo.train.checkpoint import resolve_checkpoint

        run_dir = resolve_checkpoint(resume).parent.parent  # continue in the folder of that run

    if args.print_config:
        print(explain(cfg))
        return 0

    if cfg.stage == 1:
        from cuvo.train.stage1 import train
    else:
        from cuvo.train.stage2 import train
    result = None
    try:
        result = train(cfg, run_dir=run_dir, resume=resume)
    finally:
        from cuvo.train.distributed import cleanup_distributed

        cleanup_distributed()
    from cuvo.train.distributed import env_dist_info

    if env_dist_info()[0] == 0 and result is not None:
        val = result.val_metrics
        shown = ", ".join(f"{k} {val[k]:.4g}" for k in ("loss", "trans_dir_err_deg", "rot_err_deg", "ate") if k in val)
        print(f"run folder: {result.run_dir}")
        print(f"final checkpoint: {result.final_checkpoint}")
        print(f"steps: {result.step}, epochs: {result.epoch}, skipped steps: {result.bad_steps}, "
              f"bad samples: {result.bad_samples}")
        if shown:
            print(f"validation: {shown}")
    return 0

