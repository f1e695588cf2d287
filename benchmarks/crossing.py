"""A 10-drone wedge at 20 m spacing crossing another group: ID switches per 10 track-minutes.

    .venv/bin/python benchmarks/crossing.py [--seeds 1 2 3] [--quick]

The simulator's ``crossing-wedge`` scenario (a 10-drone wedge, 20 m spacing,
flying east, crosses a 5-drone column flying north about t = 60 s; radar and
two RF direction finders) through our tracker (default configuration).
CLEAR-MOT ID switches (a truth object matched to a different track than
before; threshold = cutoff 50 m) divided by the matched track time, per 10
track-minutes, per seed and pooled. Floor: <= 1 per 10 track-minutes.
"""
from __future__ import annotations

import _common as C


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=None)
    p.add_argument("--duration-s", type=float, default=None, help="default: the scenario's (120 s)")
    p.add_argument("--batch-s", type=float, default=0.5)
    p.add_argument("--cutoff-m", type=float, default=50.0)
    p.add_argument("--match-threshold-m", type=float, default=None, help="CLEAR-MOT threshold (default: cutoff)")
    args = p.parse_args(argv)
    seeds = args.seeds or [args.seed]
    if args.quick:
        seeds, args.duration_s = seeds[:1], 15.0
    C.single_core()
    from droneshield.evaluation import evaluate_tracks

    runs = []
    sw, minutes = 0, 0.0
    for sd in seeds:
        sc = C.simulate("crossing-wedge", sd, duration_s=args.duration_s, scan_period_s=args.batch_s)
        ours = C.run_ours(sc.site, C.scan_batches(sc.detections, sc.scan_period_s))
        s = evaluate_tracks(sc.truth, ours.tracks, cutoff_m=args.cutoff_m,
                            match_threshold_m=args.match_threshold_m).summary()
        sw += s["id_switches"]
        minutes += s["track_minutes"]
        runs.append({"seed": sd, **C.metric_subset(s), "track_minutes": s["track_minutes"],
                     "id_switches_per_10_track_min": s["id_switches_per_10_track_min"],
                     "time_per_scan": C.timing_summary(ours.scan_times_s)})
    pooled = 10.0 * sw / minutes if minutes > 0 else None
    C.emit({"benchmark": "crossing", "scenario": "crossing-wedge", "quick": bool(args.quick),
            "cutoff_m": args.cutoff_m, "runs": runs, "id_switches": sw, "track_minutes": minutes,
            "id_switches_per_10_track_min": pooled,
            "acceptance": {"le_1_per_10_track_min": pooled is not None and pooled <= 1.0}})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
