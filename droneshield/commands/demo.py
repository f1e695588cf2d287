"""``droneshield demo``: the end-to-end pipeline on a built-in scenario.

Simulates the scenario, writes its files, tracks it, scores the tracks against
the simulated truth, and prints a readable summary. Every stage uses the same
public APIs and file formats an integrator would use.
"""
from __future__ import annotations

import json
import os
import sys
import time


def add_arguments(parser):
    parser.add_argument("--scenario", default="default", help="scenario name or YAML file (default: default)")
    parser.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    parser.add_argument("--out", default=os.path.join("out", "demo"), help="output folder (default out/demo)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")


def _section(title: str) -> None:
    print(f"\n== {title} " + "=" * max(0, 66 - len(title)))


def run(args) -> int:
    from droneshield.core import formats
    from droneshield.evaluation.tracking_metrics import evaluate_tracks
    from droneshield.sim.scenario import load_scenario, simulate
    from droneshield.tracking import Tracker

    os.makedirs(args.out, exist_ok=True)
    report: dict = {"scenario": args.scenario, "seed": args.seed, "out": args.out}
    text = not args.json

    # 1. Simulate ---------------------------------------------------------
    t0 = time.perf_counter()
    scenario = load_scenario(args.scenario)
    sim = simulate(scenario, seed=args.seed)
    truth = sim.truth
    formats.write_site(os.path.join(args.out, "site.json"), sim.site)
    formats.write_detections(os.path.join(args.out, "detections.jsonl"), sim.detections)
    formats.write_truth(os.path.join(args.out, "truth.jsonl"), truth)
    summary = sim.summary()
    summary["simulate_s"] = round(time.perf_counter() - t0, 3)
    report["simulation"] = summary
    if text:
        _section(f"Scenario {scenario.name!r} (seed {args.seed}, {scenario.duration_s:g} s)")
        kinds = ", ".join(f"{n} {k}" for k, n in sorted(summary["kinds"].items()))
        print(f"objects:    {summary['objects']} ({kinds})")
        print(f"sensors:    {summary['sensors']}")
        print(f"detections: {summary['detections']} in {summary['simulate_s']:.2f} s")
        print(f"  {'sensor':<8} {'type':<9} {'detections':>10}")
        for s in sim.site.sensors:
            print(f"  {s.id:<8} {s.type:<9} {summary['per_sensor'].get(s.id, 0):>10}")

    # 2. Track --------------------------------------------------------------
    t0 = time.perf_counter()
    tracker = Tracker(sim.site)
    snapshots = []
    batch, last_t = [], None
    for d in sim.detections:  # detections arrive in time order; one batch per timestamp
        if batch and d.t != last_t:
            snapshots.extend(tracker.process(batch))
            batch = []
        batch.append(d)
        last_t = d.t
    if batch:
        snapshots.extend(tracker.process(batch))
    snapshots.extend(tracker.flush())
    track_s = time.perf_counter() - t0
    formats.write_tracks(os.path.join(args.out, "tracks.jsonl"), snapshots)
    confirmed = [s for s in snapshots if s.status == "confirmed"]
    n_tracks = len({str(s.track) for s in confirmed})
    report["tracking"] = {"snapshots": len(snapshots), "confirmed_tracks": n_tracks, "track_s": round(track_s, 3),
                          "rejected": {k: v for k, v in tracker.stats.get("rejected", {}).items() if v}}

    # 3. Evaluate -------------------------------------------------------------
    scores = evaluate_tracks(truth, confirmed)
    metrics = scores.summary()
    report["metrics"] = metrics

    # 3b. Smooth (factor graph, issue 4): filtered vs smoothed error against truth ------------------
    from droneshield.tracking.smoothing import default_motion, smooth_tracks

    t0 = time.perf_counter()
    motion = default_motion()  # the `droneshield smooth` defaults
    smoothed = smooth_tracks(sim.site, sim.detections, snapshots, motion=motion).tracks
    smooth_s = time.perf_counter() - t0
    formats.write_tracks(os.path.join(args.out, "smoothed.jsonl"), smoothed)
    sm = evaluate_tracks(truth, [s for s in smoothed if s.status == "confirmed"]).summary()
    report["smoothing"] = {"smooth_s": round(smooth_s, 3), "rmse_filtered_m": metrics.get("rmse_m"),
                           "rmse_smoothed_m": sm.get("rmse_m"), "gospa_filtered": metrics.get("gospa_mean"),
                           "gospa_smoothed": sm.get("gospa_mean"), "nees_smoothed": sm.get("nees_mean")}

    # 4. Assess (fusion layer): threat, alert level and the operator's alert timeline -------------
    from droneshield.fusion.assess import alert_timeline, assess_tracks

    alert_events: list = []
    assessments = assess_tracks(sim.site, snapshots, sim.detections, events=alert_events)
    formats.write_assessments(os.path.join(args.out, "assessments.jsonl"), assessments)
    report["alerts"] = [{"t": e.t, "track": e.track, "level": e.level, "action": e.operator_action}
                        for e in alert_events]
    if text:
        _section("Tracking")
        print(f"confirmed tracks: {n_tracks}   snapshots written: {len(snapshots)}   time: {track_s:.2f} s")
        if report["tracking"]["rejected"]:
            print("rejected detections:", ", ".join(f"{k}={v}" for k, v in report["tracking"]["rejected"].items()))
        _section("Metrics against truth (GOSPA p=2, alpha=2, c=50 m)")
        keys = ["gospa_mean", "gospa_loc", "gospa_missed", "gospa_false", "ospa_mean", "mota", "motp_m",
                "id_switches", "rmse_m", "nees_mean"]
        for k in keys:
            if k in metrics:
                v = metrics[k]
                print(f"  {k:<14} {v:.3f}" if isinstance(v, float) else f"  {k:<14} {v}")
        lo, hi = metrics["nees_interval_95"]
        print(f"  (NEES 6-D, 95% interval [{lo:.2f}, {hi:.2f}] over {metrics['nees_samples']} samples)")
        _section("Smoothing (GTSAM factor graph) vs filter, against truth")
        r = report["smoothing"]
        for name, a, b in (("rmse_m", r["rmse_filtered_m"], r["rmse_smoothed_m"]),
                           ("gospa_mean", r["gospa_filtered"], r["gospa_smoothed"])):
            if a is not None and b is not None:
                print(f"  {name:<14} filtered {a:8.3f}   smoothed {b:8.3f}")
        print(f"  smoothing time {r['smooth_s']:.2f} s   -> {args.out}/smoothed.jsonl")
        _section("Operator alert timeline (time, track, level, recommended action)")
        for line in alert_timeline(alert_events):
            print("  " + line)
        print(f"\nfiles: {args.out}/site.json detections.jsonl truth.jsonl tracks.jsonl assessments.jsonl")
    else:
        json.dump(report, sys.stdout, default=float)
        print()
    return 0
