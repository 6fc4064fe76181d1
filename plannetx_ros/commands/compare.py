"""`plannetx-ros compare BAG [BAG ...] --out DIR`: plans aligned by the stamp of the ego state they
answer; per bag and pairwise (the first bag is the reference): the paper's trajectory and policy MSE,
first-control differences, the driven trajectories' metrics and distances (the benchmark's
definitions), planning-time distributions, statuses, fallbacks, switches. Writes ``DIR/report.md``,
``DIR/report.json`` and PNG plots."""
from __future__ import annotations

import argparse
from pathlib import Path


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("bags", type=Path, nargs="+", help="bag folders (or .mcap files); the first is the reference")
    p.add_argument("--out", type=Path, required=True, help="output folder (must not exist)")
    p.add_argument("--fan-times", default="", help="comma-separated times [s from the first stamp] of the plan fan "
                                                   "(default: 5 evenly spaced)")
    p.add_argument("--ocp", type=Path, default=None, help="OcpConfig YAML (default: params/ocp.yaml defaults)")
    p.add_argument("--no-plots", action="store_true", help="report and JSON only")
    p.add_argument("--overwrite", action="store_true", help="replace the report files of an earlier compare in --out")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..core.config import OcpConfig
    from ..offline.compare import compare

    try:
        fan = [float(x) for x in args.fan_times.split(",") if x.strip()] or None
    except ValueError:
        raise ValueError(f"--fan-times: expected comma-separated numbers, got {args.fan_times!r}") from None
    cfg = OcpConfig.from_yaml(args.ocp) if args.ocp else OcpConfig()
    c = compare(args.bags, args.out, cfg, fan, overwrite=args.overwrite, plots=not args.no_plots)
    print((args.out / "report.md").read_text())
    print(f"report: {args.out / 'report.md'} (+ report.json, "
          + ", ".join(f for f in c.files if f.endswith(".png")) + ")")
    return 0
