"""Time per scan against the number of targets: ours at 10-1,000, Stone Soup where it finishes.

    .venv/bin/python benchmarks/scaling.py [--sizes 10 50 100 300 1000] [--stonesoup-sizes 10 50 100]
                                           [--duration-s 30] [--quick]

The simulator's radar-only scenario (one az/el/range radar, 1 Hz, clutter),
resized to each number of drones, is tracked by DroneShield (default
configuration) and, at the smaller sizes, by the Stone Soup EKF/GNN peer of
``stonesoup_radar.py`` (q = ``--stonesoup-q``), scan by scan in this process
on one core. Per size: median / mean / p99 ms per scan of both, the ratio of
means, and our GOSPA / sqrt(n) (1 s evaluation steps; the RMS per-target term) to show the tracking
still works at that size. Prints one JSON object.
"""
from __future__ import annotations

import _common as C
import numpy as np


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 100, 300, 1000])
    p.add_argument("--stonesoup-sizes", type=int, nargs="*", default=[10, 50, 100])
    p.add_argument("--stonesoup-q", type=float, default=1.0)
    p.add_argument("--duration-s", type=float, default=30.0)
    p.add_argument("--cutoff-m", type=float, default=50.0)
    args = p.parse_args(argv)
    if args.quick:
        args.sizes, args.stonesoup_sizes, args.duration_s = [5, 20], [5], 8.0
    C.single_core()
    from _stonesoup import run_stonesoup

    from droneshield.evaluation import evaluate_tracks

    rows = []
    for n in args.sizes:
        sc = C.radar_scenario(n, args.duration_s, args.seed)
        batches = C.scan_batches(sc.detections, sc.scan_period_s)
        ours = C.run_ours(sc.site, batches)
        steps = np.arange(0.0, args.duration_s + 1e-9, 1.0)
        s = evaluate_tracks(sc.truth, ours.tracks, cutoff_m=args.cutoff_m, eval_times_s=steps).summary()
        row = {"n_targets": n, "n_detections": len(sc.detections), "n_scans": len(batches),
               "ours": C.timing_summary(ours.scan_times_s),
               "ours_cpu": C.timing_summary(ours.scan_cpu_s),
               "ours_gospa_mean": s["gospa_mean"],
               # GOSPA^2 sums per-target terms, so GOSPA / sqrt(n) is the RMS contribution of one target
               "ours_gospa_per_sqrt_target": C.ratio(s["gospa_mean"], np.sqrt(n)),
               "ours_rmse_m": s["rmse_m"], "ours_n_tracks": s["n_tracks"],
               "ours_ms_per_target": C.ratio(C.timing_summary(ours.scan_times_s)["mean_ms"], n)}
        if n in args.stonesoup_sizes:
            ss = run_stonesoup(sc.radars, batches, args.stonesoup_q)
            row["stonesoup"] = C.timing_summary(ss.scan_times_s)
            row["stonesoup_cpu"] = C.timing_summary(ss.scan_cpu_s)
            row["time_ratio_ours_over_stonesoup"] = C.ratio(row["ours"]["mean_ms"], row["stonesoup"]["mean_ms"])
            row["cpu_ratio_ours_over_stonesoup"] = C.ratio(row["ours_cpu"]["mean_ms"], row["stonesoup_cpu"]["mean_ms"])
        rows.append(row)
    C.emit({"benchmark": "scaling", "scenario": C.RADAR_SCENARIO, "seed": args.seed, "duration_s": args.duration_s,
            "quick": bool(args.quick), "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
