"""Radar scenarios through Stone Soup and through DroneShield, in one run.

    .venv/bin/python benchmarks/stonesoup_radar.py [--targets 10 50] [--duration-s 90] [--seed 1] [--quick]

The same simulated radar-only detections (the simulator's ``radar`` scenario
with the number of drones set) are fed scan by scan to

* Stone Soup 1.x: EKF on a 3-axis constant-velocity model,
  ``CartesianToElevationBearingRange``, ``GNNWith2DAssignment`` over a
  ``DistanceHypothesiser`` with a Mahalanobis gate (chi-square 0.999, 3 dof),
  ``MultiMeasurementInitiator`` (3 updates) and ``UpdateTimeDeleter`` (3 s);
  tuned fairly: the best of ``--q-grid`` process-noise densities by mean GOSPA;
* DroneShield's :class:`~droneshield.tracking.Tracker` with its default
  configuration (not tuned).

Both are scored by :func:`droneshield.evaluation.evaluate_tracks` (GOSPA
p=2, alpha=2, c=50 m) against the same truth; time per scan is the wall time
of each tracker's per-scan call on the same machine in the same process
(ours is timed before and after Stone Soup and the slower run is reported).
Prints one JSON object with both, the ratios ours / Stone Soup, and the
acceptance floors at 50 targets (GOSPA ratio <= 0.85, time ratio <= 1/20).
"""
from __future__ import annotations

import _common as C
import numpy as np


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--targets", type=int, nargs="+", default=[10, 50])
    p.add_argument("--duration-s", type=float, default=90.0)
    p.add_argument("--q-grid", type=float, nargs="+", default=[0.1, 1.0, 5.0, 20.0],
                   help="Stone Soup process-noise densities tried (m^2/s^3)")
    p.add_argument("--cutoff-m", type=float, default=50.0)
    args = p.parse_args(argv)
    if args.quick:
        args.targets, args.duration_s, args.q_grid = [5], 15.0, [1.0]
    C.single_core()

    from _stonesoup import tune_stonesoup

    from droneshield.evaluation import TruthTable, evaluate_tracks

    results = []
    for n in args.targets:
        sc = C.radar_scenario(n, args.duration_s, args.seed)
        batches = C.scan_batches(sc.detections, sc.scan_period_s)
        table = TruthTable.from_states(sc.truth)

        def score(tracks, _table=table):
            return evaluate_tracks(_table, tracks, cutoff_m=args.cutoff_m).summary()

        ours = C.run_ours(sc.site, batches)
        ours_s = score(ours.tracks)
        q, ss, gospa_by_q = tune_stonesoup(sc.radars, batches, args.q_grid, lambda t: score(t)["gospa_mean"])
        ss_s = score(ss.tracks)
        # ours again after Stone Soup (machine load drifts): the slower of the two runs is reported
        again = C.run_ours(sc.site, batches)
        if sum(again.scan_times_s) > sum(ours.scan_times_s):
            ours.scan_times_s = again.scan_times_s
        if sum(again.scan_cpu_s) > sum(ours.scan_cpu_s):
            ours.scan_cpu_s = again.scan_cpu_s
        t_ours, t_ss = C.timing_summary(ours.scan_times_s), C.timing_summary(ss.scan_times_s)
        c_ours, c_ss = C.timing_summary(ours.scan_cpu_s), C.timing_summary(ss.scan_cpu_s)
        results.append({
            "n_targets": n,
            "n_scans": len(batches),
            "n_detections": len(sc.detections),
            "ours": {**C.metric_subset(ours_s), "time_per_scan": t_ours, "cpu_per_scan": c_ours,
                     "stats": ours.stats},
            "stonesoup": {**C.metric_subset(ss_s), "time_per_scan": t_ss, "cpu_per_scan": c_ss, "q_best_mps2": q,
                          "gospa_by_q": {str(k): v for k, v in gospa_by_q.items()}},
            "ratios_ours_over_stonesoup": {
                "gospa_mean": C.ratio(ours_s["gospa_mean"], ss_s["gospa_mean"]),
                "rmse_m": C.ratio(ours_s["rmse_m"], ss_s["rmse_m"]),
                "time_per_scan_mean": C.ratio(t_ours["mean_ms"], t_ss["mean_ms"]),
                "time_per_scan_median": C.ratio(t_ours["median_ms"], t_ss["median_ms"]),
                "cpu_per_scan_mean": C.ratio(c_ours["mean_ms"], c_ss["mean_ms"]),
            },
        })
    at50 = next((r for r in results if r["n_targets"] == 50), None)
    acceptance = None
    if at50 is not None:
        rat = at50["ratios_ours_over_stonesoup"]
        acceptance = {
            "gospa_ratio_at_50": rat["gospa_mean"],
            "gospa_ratio_le_0.85": rat["gospa_mean"] is not None and rat["gospa_mean"] <= 0.85,
            "time_ratio_at_50": rat["time_per_scan_mean"],
            "time_ratio_le_0.05": rat["time_per_scan_mean"] is not None and rat["time_per_scan_mean"] <= 0.05,
        }
    C.emit({
        "benchmark": "stonesoup_radar",
        "scenario": C.RADAR_SCENARIO,
        "seed": args.seed,
        "duration_s": args.duration_s,
        "cutoff_m": args.cutoff_m,
        "quick": bool(args.quick),
        "stonesoup_version": _stonesoup_version(),
        "results": results,
        "acceptance": acceptance,
        "numpy": np.__version__,
    })
    return 0


def _stonesoup_version() -> str:
    import stonesoup

    return stonesoup.__version__


if __name__ == "__main__":
    raise SystemExit(main())
