"""``droneshield simulate --scenario NAME|FILE.yaml [--seed N] --out DIR``.

Writes ``DIR/site.json``, ``DIR/detections.jsonl`` and ``DIR/truth.jsonl``
(through :mod:`droneshield.core.formats`) and prints one summary line. The same
scenario and seed always give byte-identical files. ``--duration`` shortens or
lengthens the run; ``--targets N`` resizes the scenario's scalable drone group
(e.g. ``saturation-300`` up to 1,000 targets); ``--list`` names the shipped
scenarios.
"""
from __future__ import annotations

import os
import sys
import time

HELP = "simulate a scenario: writes site.json, detections.jsonl, truth.jsonl"


def add_arguments(parser) -> None:
    parser.add_argument("--scenario", default="default", metavar="NAME|FILE",
                        help="a shipped scenario name (see --list) or a scenario YAML file (default: default)")
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's own)")
    parser.add_argument("--out", metavar="DIR", help="output directory (created if missing)")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="override the run length (s)")
    parser.add_argument("--targets", type=int, default=None, metavar="N",
                        help="resize the scenario's scalable drone group to N drones")
    parser.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")


def run(args) -> int:
    from droneshield.core import formats
    from droneshield.sim.scenario import load_scenario, named_scenarios, simulate

    if args.list:
        for name in named_scenarios():
            print(name)
        return 0
    if not args.out:
        print("droneshield simulate: error: --out DIR is required", file=sys.stderr)
        return 2
    if args.duration is not None and not args.duration > 0:
        print("droneshield simulate: error: --duration must be > 0", file=sys.stderr)
        return 2
    if args.targets is not None and args.targets < 0:
        print("droneshield simulate: error: --targets must be >= 0", file=sys.stderr)
        return 2
    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        scenario = scenario.with_duration(args.duration)
    if args.targets is not None:
        scenario = scenario.with_targets(args.targets)
    t0 = time.perf_counter()
    result = simulate(scenario, seed=args.seed)
    t_sim = time.perf_counter() - t0
    os.makedirs(args.out, exist_ok=True)
    formats.write_site(os.path.join(args.out, "site.json"), result.site)
    n_det = formats.write_detections(os.path.join(args.out, "detections.jsonl"), result.detections)
    n_truth = formats.write_truth(os.path.join(args.out, "truth.jsonl"), result.iter_truth())
    s = result.summary()
    per = ", ".join(f"{k} {v}" for k, v in sorted(s["per_sensor"].items()))
    kinds = ", ".join(f"{v} {k}" for k, v in sorted(s["kinds"].items()))
    seed = scenario.seed if args.seed is None else args.seed
    print(f"simulated {scenario.name} seed {seed}: {scenario.duration_s:g} s, {s['objects']} objects ({kinds}), "
          f"{s['sensors']} sensors, {n_det} detections ({per}), {n_truth} truth rows "
          f"in {t_sim:.1f} s -> {args.out}")
    return 0
