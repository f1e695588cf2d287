"""Saturation: 300 simultaneous drones with clutter (radar, RF, acoustic, camera, ADS-B) on one core.

    .venv/bin/python benchmarks/saturation.py [--targets 300 1000] [--duration-s 60] [--quick]

The simulator's ``saturation-300`` scenario (resized with ``--targets``) is
fed to our tracker in windows of one radar scan (1 s: every sensor's
detections of that second in one ``process`` call, the heaviest way to
batch). Reported per size: median and p99 ms per window on one core (the
process is pinned to one CPU and BLAS to one thread), the same per sensor
scan (tracker ``stats["scans"]``), and GOSPA / RMSE / tracks to show the
load was tracked. Floors at 300 targets: median <= 50 ms, p99 <= 100 ms.
"""
from __future__ import annotations

import _common as C
import numpy as np


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--targets", type=int, nargs="+", default=[300, 1000])
    p.add_argument("--duration-s", type=float, default=60.0)
    p.add_argument("--window-s", type=float, default=1.0)
    p.add_argument("--cutoff-m", type=float, default=50.0)
    args = p.parse_args(argv)
    if args.quick:
        args.targets, args.duration_s = [30], 8.0
    C.single_core()
    from droneshield.evaluation import evaluate_tracks

    rows = []
    for n in args.targets:
        sc = C.simulate("saturation-300", args.seed, targets=n, duration_s=args.duration_s,
                        scan_period_s=args.window_s)
        batches = C.scan_batches(sc.detections, sc.scan_period_s)
        ours = C.run_ours(sc.site, batches)
        steps = np.arange(0.0, args.duration_s + 1e-9, 1.0)
        s = evaluate_tracks(sc.truth, ours.tracks, cutoff_m=args.cutoff_m, eval_times_s=steps,
                            kinds=["drone"]).summary()
        tm = C.timing_summary(ours.scan_times_s)
        n_sensor_scans = ours.stats.get("scans") or 0
        clutter = sum(1 for d in sc.detections if d.extra.get("truth_id") is None)
        rows.append({
            "n_targets": n, "n_detections": len(sc.detections), "n_clutter": clutter, "n_windows": len(batches),
            "per_window": tm,
            "ms_per_sensor_scan_mean": (sum(ours.scan_times_s) * 1e3 / n_sensor_scans) if n_sensor_scans else None,
            "gospa_mean": s["gospa_mean"], "rmse_m": s["rmse_m"], "mota": s["mota"],
            "n_tracks": s["n_tracks"], "n_truth": s["n_truth"], "stats": ours.stats,
        })
    at300 = next((r for r in rows if r["n_targets"] == 300), None)
    acc = None
    if at300:
        acc = {"median_ms": at300["per_window"]["median_ms"], "p99_ms": at300["per_window"]["p99_ms"],
               "median_le_50ms": at300["per_window"]["median_ms"] <= 50.0,
               "p99_le_100ms": at300["per_window"]["p99_ms"] <= 100.0}
    C.emit({"benchmark": "saturation", "scenario": "saturation-300", "seed": args.seed, "window_s": args.window_s,
            "duration_s": args.duration_s, "quick": bool(args.quick), "rows": rows, "acceptance": acc})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
