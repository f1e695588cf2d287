"""Saturation: 300 simultaneous drones with clutter (radar, RF, acoustic, camera, ADS-B) on one core.

    .venv/bin/python benchmarks/saturation.py [--targets 300 1000] [--duration-s 60] [--quick]

The simulator's ``saturation-300`` scenario (resized with ``--targets``) is
fed to our tracker twice, single-threaded (BLAS limited to one thread):

* ``per_sensor_scan``: one ``process`` call per sensor scan (the detections
  of one sensor at one time, as a streaming deployment delivers them: the
  radar's scan of all drones, an RF sweep, a camera frame ...). The floors
  at 300 targets apply to these: median <= 50 ms, p99 <= 100 ms.
* ``per_window``: every sensor's detections of one radar period (1 s) in a
  single call, the heaviest way to batch, for reference.

Wall time and the thread's CPU time are both reported (on a shared machine
the CPU time is what one core spends; the wall time also waits for others).
GOSPA / RMSE / MOTA / tracks (of the per-sensor-scan run, 1 s evaluation
steps, drones only) show the load was really tracked.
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
        win = C.run_ours(sc.site, batches)
        scans = C.sensor_scans(sc.detections)
        ours = C.run_ours(sc.site, scans)
        steps = np.arange(0.0, args.duration_s + 1e-9, 1.0)
        s = evaluate_tracks(sc.truth, ours.tracks, cutoff_m=args.cutoff_m, eval_times_s=steps,
                            kinds=["drone"]).summary()
        per_scan = C.timing_summary(ours.scan_times_s)
        radar_ids = {x.id for x in sc.radars}
        radar_times = [t for b, t in zip(scans, ours.scan_times_s) if b[0].sensor in radar_ids]
        clutter = sum(1 for d in sc.detections if d.extra.get("truth_id") is None)
        rows.append({
            "n_targets": n, "n_detections": len(sc.detections), "n_clutter": clutter,
            "per_sensor_scan": per_scan,
            "per_sensor_scan_cpu": C.timing_summary(ours.scan_cpu_s),
            "radar_scans_only": C.timing_summary(radar_times),
            "per_window": C.timing_summary(win.scan_times_s),
            "gospa_mean": s["gospa_mean"], "rmse_m": s["rmse_m"], "mota": s["mota"],
            "n_tracks": s["n_tracks"], "n_truth": s["n_truth"], "stats": ours.stats,
        })
    at300 = next((r for r in rows if r["n_targets"] == 300), None)
    acc = None
    if at300:
        t = at300["per_sensor_scan"]
        tc = at300["per_sensor_scan_cpu"]
        acc = {"median_ms": t["median_ms"], "p99_ms": t["p99_ms"],
               "median_le_50ms": t["median_ms"] <= 50.0, "p99_le_100ms": t["p99_ms"] <= 100.0,
               "cpu_median_ms": tc["median_ms"], "cpu_p99_ms": tc["p99_ms"],
               "cpu_median_le_50ms": tc["median_ms"] <= 50.0, "cpu_p99_le_100ms": tc["p99_ms"] <= 100.0}
    C.emit({"benchmark": "saturation", "scenario": "saturation-300", "seed": args.seed, "window_s": args.window_s,
            "duration_s": args.duration_s, "quick": bool(args.quick), "rows": rows, "acceptance": acc})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
