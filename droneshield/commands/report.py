"""``droneshield report kinematics [--n 200] [--seed N] [--beaufort B] [--sample-s S] [--json]``.

Simulates ``n`` trajectories per BICE intent class and prints, per class, the
measured statistics (median and 5-95 %) next to the paper's Table B-I ranges
and the share of trajectories inside all ranges. Statistic definitions:
:mod:`droneshield.sim.stats`.
"""
from __future__ import annotations

import json

HELP = "print simulator statistics reports (e.g. kinematics vs Table B-I)"


def add_arguments(parser) -> None:
    parser.add_argument("report", choices=["kinematics"], help="which report")
    parser.add_argument("--n", type=int, default=200, help="trajectories per intent class (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--beaufort", type=float, default=3.0, help="wind, Beaufort 0-5 (default 3)")
    parser.add_argument("--sample-s", type=float, default=1.0,
                        help="spacing (s) at which path length and heading rate are taken (default 1)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def run(args) -> int:
    from droneshield.sim.report import format_report, kinematics_report

    if args.n < 1:
        raise ValueError("--n must be at least 1")
    if not 0 <= args.beaufort <= 5:
        raise ValueError("--beaufort must be in 0..5")
    if not args.sample_s > 0:
        raise ValueError("--sample-s must be > 0")
    rep = kinematics_report(n=args.n, seed=args.seed, beaufort=args.beaufort, sample_s=args.sample_s)
    if args.json:
        print(json.dumps({"n": args.n, "seed": args.seed, "beaufort": args.beaufort, "sample_s": args.sample_s,
                          "classes": rep}, indent=1))
    else:
        print(format_report(rep, args.n, args.seed, args.beaufort))
    return 0
