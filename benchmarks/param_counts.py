"""Print parameter counts and FLOPs of every CUVO variant (pose network at 112x160, SEA-RAFT at 448x640).

    .venv/bin/python benchmarks/param_counts.py [--flow S|M] [--iters 4] [--json]

Counted on the meta device (no compute, about a second). The paper's FLOPs are MACs; see
`cuvo.models.summary`.
"""

from __future__ import annotations

import argparse
import json

from cuvo.models.pose.config import VARIANTS
from cuvo.models.summary import model_summary, summary_table


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flow", default="S", help="SEA-RAFT variant (S or M)")
    parser.add_argument("--iters", type=int, default=4, help="SEA-RAFT iterations")
    parser.add_argument("--json", action="store_true", help="print the full summaries as JSON")
    args = parser.parse_args(argv)
    if args.json:
        print(json.dumps([model_summary(v, flow_variant=args.flow, flow_iters=args.iters) for v in VARIANTS], indent=2))
    else:
        print(summary_table(flow_variant=args.flow, flow_iters=args.iters))
        full = model_summary("full", flow_variant=args.flow, flow_iters=args.iters)
        print("\nfull pose network by block:", ", ".join(f"{k} {v:,}" for k, v in full["pose_parts"].items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
