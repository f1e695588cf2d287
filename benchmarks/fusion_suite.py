"""Fusion evaluation suite: simulate -> track -> assess -> score against truth.

    .venv/bin/python benchmarks/fusion_suite.py [--runs 12] [--seed 1] [--out DIR] [--quick]

Each run simulates a mixed scenario (drones of every single-drone BICE intent
with their RF links drawn per intent, a 5-drone swarm, birds, cooperative
aircraft; clutter in every sensor) under one environment from a rotation of
day/night, clear/fog, rural/suburban/urban noise (the Table XI holdout
conditions), tracks it with the real tracker (``droneshield.tracking.track_file``)
and assesses every confirmed track with ``droneshield.fusion.assess_tracks``.
The operator's site knowledge (night or day) is put into ``site.extra
["environment"]``; nothing else about truth reaches the fusion layer. Truth
labels every track afterwards: the object it follows (nearest truth within 50 m at
each confirmed snapshot), and, for snapshots near no object, the object whose
detections fed it (``label_tracks_by_position`` with the detections); the tables
under the other two labellings (object followed only; plurality of the detections
used) are reported beside it.

Prints ONE JSON object (the tables) and writes, under ``--out``:
``fusion_suite.json``, ``fusion_suite.md`` (Table VI-B-like Markdown) and
``fusion_roc.png``. Also measured here:

* weight recovery: incidents drawn from the suite's own evidence vectors with
  outcomes ~ Bernoulli(T(w_true)) for known weights; posterior mean/MAP
  distance to w_true at 5, 20, 100 incidents (mean of 5 draws), simplex check;
* alert stability: the largest number of level changes of any track inside
  any 10 s window;
* the ``attack`` scenario: time the attack drone's track first reaches
  CRITICAL vs the time the drone enters asset A1's radius (truth).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

ENVIRONMENTS = [
    {"time_of_day": "day", "weather": "clear", "acoustic_noise": "suburban"},
    {"time_of_day": "night", "weather": "clear", "acoustic_noise": "rural"},
    {"time_of_day": "day", "weather": "fog", "acoustic_noise": "urban"},
    {"time_of_day": "day", "weather": "clear", "acoustic_noise": "urban"},
    {"time_of_day": "night", "weather": "rain", "acoustic_noise": "suburban"},
    {"time_of_day": "day", "weather": "rain", "acoustic_noise": "rural"},
]
INTENTS = ["CIVILIAN_DELIVERY", "AERIAL_PHOTOGRAPHY", "PERIM_SURVEILLANCE", "AREA_RECONNAISSANCE", "ATTACK_VECTOR"]
TRUE_W = np.array([0.15, 0.40, 0.25, 0.20])
# Tasks: all confirmed tracks, and tracks assessed for at least 10 s (fragments left out).
# Labels (evaluation only): by default the object the track follows, and for snapshots near no
# object the object whose detections fed the track (label_tracks_by_position with detections);
# "@position": the object followed only (near none: clutter); "@detections": the plurality of the
# detections the track used (label_tracks: a bird's track fed a drone's stray bearings is a drone).
MIN_DURATION = {"detection": 0.0, "threat": 0.0, "detection@10s": 10.0, "threat@10s": 10.0,
                "detection@oracle": 0.0, "detection@position": 0.0, "detection@position10s": 10.0,
                "detection@detections": 0.0, "detection@detections10s": 10.0}


def perimeter_sensors(site_doc: dict) -> dict:
    """The default site plus a ring of cameras (every 90 deg) and a second acoustic array and RF
    sensor: a full perimeter deployment (Table D-I "Full Urban"), so every modality gets to see tracks."""
    doc = json.loads(json.dumps(site_doc))
    cam = next(x for x in doc["sensors"] if x["type"] == "camera")
    for k, yaw in enumerate((120.0, 210.0, 300.0), start=2):
        c = json.loads(json.dumps(cam))
        c["id"] = f"cam{k}"
        c["orientation_deg"] = {**c.get("orientation_deg", {}), "yaw": yaw}
        doc["sensors"].append(c)
    ac = next(x for x in doc["sensors"] if x["type"] == "acoustic")
    doc["sensors"].append({**ac, "id": "ac2", "position": [-250.0, -200.0, 2.0]})
    rf = next(x for x in doc["sensors"] if x["type"] == "rf")
    doc["sensors"].append({**rf, "id": "rf3", "position": [-600.0, 450.0, 5.0]})
    return doc


def suite_scenario(run: int, duration_s: float):
    """A mixed scenario for run ``run`` on the default site (sim/scenarios/default.yaml)."""
    from droneshield.sim.scenario import load_scenario

    base = load_scenario("default")
    env = dict(ENVIRONMENTS[run % len(ENVIRONMENTS)], wind_beaufort=2 + run % 3)
    objects = [{"kind": "drone", "intent": INTENTS[(run + k) % 5]} for k in range(8)]
    objects += [{"kind": "bird", "count": 6}, {"kind": "aircraft", "count": 2}]
    swarm = {"id": f"S{run}", "size": 5, "formation": ["wedge", "column", "diamond", "random"][run % 4],
             "collective_intent": ["coordinated_attack", "reconnaissance", "search_pattern"][run % 3],
             "spacing_m": 25, "target_asset": "A1"}
    return base, env, objects, [swarm], duration_s


def _scenario_obj(run: int, duration_s: float, site_variant: str = "perimeter"):
    from droneshield.sim.scenario import scenario_from_dict

    base, env, objects, swarms, duration_s = suite_scenario(run, duration_s)
    site_doc = _site_dict(base.site)
    if site_variant == "perimeter":
        site_doc = perimeter_sensors(site_doc)
    doc = {"name": f"fusion-suite-{run}", "duration_s": duration_s, "dt_s": 0.1, "seed": run,
           "area_radius_m": base.area_radius_m, "environment": env, "site": site_doc,
           "objects": objects, "swarms": swarms}
    return scenario_from_dict(doc, source=f"<fusion-suite run {run}>")


def _site_dict(site):
    from droneshield.core.formats import site_to_dict

    return site_to_dict(site)


def run_pipeline(scenario, seed: int):
    """simulate -> track -> assess; returns (sim result, tracks, rows, alert events, seconds per stage)."""
    from dataclasses import replace

    from droneshield.fusion.assess import assess_tracks
    from droneshield.sim.scenario import simulate
    from droneshield.tracking import track_file

    t0 = time.perf_counter()
    res = simulate(scenario, seed=seed)
    site = replace(res.site, extra={**dict(res.site.extra), "environment": {
        "time_of_day": scenario.environment.time_of_day}})
    t1 = time.perf_counter()
    tracks = track_file(site, res.detections)
    t2 = time.perf_counter()
    events: list = []
    rows = assess_tracks(site, tracks, res.detections, events=events)
    t3 = time.perf_counter()
    return res, site, tracks, rows, events, {"simulate_s": t1 - t0, "track_s": t2 - t1, "assess_s": t3 - t2}


def oracle_association(tracks, detections, labels):
    """Track snapshots whose detection ids are replaced by *every* detection of the track's truth
    object since the track's previous snapshot (evaluation only: reads truth). Clutter tracks are
    left as they are. Separates what the fusion layer can do from what the tracker's association gives it."""
    from dataclasses import replace

    by_obj = defaultdict(list)
    for d in detections:
        tid = d.extra.get("truth_id")
        if tid is not None:
            by_obj[str(tid)].append((float(d.t), d.id))
    times = {k: np.array([t for t, _ in v]) for k, v in by_obj.items()}
    ids = {k: [i for _, i in v] for k, v in by_obj.items()}
    last_t: dict = {}
    out = []
    for snap in sorted(tracks, key=lambda s: float(s.t)):
        lab = labels.get(snap.track)
        tid = lab[0] if lab else None
        if tid is None or tid not in times or snap.status != "confirmed":
            out.append(snap)
            continue
        t0 = last_t.get(snap.track, float(snap.t) - 1.0)
        lo, hi = np.searchsorted(times[tid], [t0, float(snap.t)], side="right")
        last_t[snap.track] = float(snap.t)
        out.append(replace(snap, detections=tuple(ids[tid][lo:hi])))
    return out


def max_changes_in_window(events, window_s: float = 10.0) -> int:
    """Largest number of level changes of one track within any ``window_s`` (changes at t and t + window count once)."""
    by = defaultdict(list)
    for e in events:
        by[e.track].append(e.t)
    worst = 0
    for ts in by.values():
        ts = np.sort(ts)
        for i in range(len(ts)):
            worst = max(worst, int(np.searchsorted(ts, ts[i] + window_s - 1e-9) - i))
    return worst


def attack_lead_time(seed: int):
    """`attack` scenario: seconds between the attack drone's first CRITICAL and its entry into A1's radius."""
    from droneshield.sim.scenario import load_scenario

    from droneshield.evaluation.fusion_metrics import label_tracks

    sc = load_scenario("attack")
    res, site, tracks, rows, events, _ = run_pipeline(sc, seed)
    labels = label_tracks(tracks, res.detections, res.truth)
    atk_tracks = {t for t, (tid, _, _) in labels.items() if tid == "ATK"}
    a1 = next(a for a in site.assets if a.id == "A1")
    enter = None
    for s in sorted((s for s in res.truth if s.id == "ATK"), key=lambda s: s.t):
        # Horizontal distance: the protected zone is a cylinder (as in fusion.evidence.asset_entry_time_s).
        if np.linalg.norm(np.asarray(s.position)[:2] - np.asarray(a1.position)[:2]) <= a1.radius_m:
            enter = float(s.t)
            break
    crit = [r.t for r in rows if r.track in atk_tracks and r.alert in ("CRITICAL", "SWARM_CRITICAL")]
    first_crit = min(crit) if crit else None
    levels = [(r.t, r.track, r.alert, round(r.threat, 3)) for r in rows if r.track in atk_tracks]
    first_seen = min((t for t, *_ in levels), default=None)
    return {"seed": seed, "attack_tracks": sorted(map(str, atk_tracks)), "first_confirmed_s": first_seen,
            "first_critical_s": first_crit, "enters_radius_s": enter,
            "lead_time_s": (enter - first_crit) if (enter is not None and first_crit is not None) else None,
            "max_changes_per_10s": max_changes_in_window(events)}


def weight_recovery(values, avail, seeds: int = 5):
    """Learn weights from n incidents generated with TRUE_W on the given evidence vectors
    (drawn with replacement): outcome ~ Bernoulli(T(TRUE_W)), Eq. 2 renormalised."""
    from droneshield.fusion.score import PAPER_WEIGHTS, fuse_arrays
    from droneshield.fusion.weights import learn_weights

    out = {"true_weights": dict(zip(("rf", "acoustic", "visual", "context"), TRUE_W.tolist())),
           "prior_mean_distance": float(np.linalg.norm(PAPER_WEIGHTS.array - TRUE_W)), "rows": []}
    for n in (5, 20, 100):
        dm, dmap, on_simplex = [], [], True
        for s in range(seeds):
            rng = np.random.default_rng(1000 * n + s)
            idx = rng.choice(len(values), size=n, replace=len(values) < n)
            t_true, _ = fuse_arrays(values[idx], avail[idx], TRUE_W)
            y = (rng.random(n) < t_true).astype(float)
            post = learn_weights(values[idx], avail[idx], y, seed=s)
            for w in (post.mean.array, post.map.array):
                on_simplex &= bool(np.all(w >= 0) and abs(w.sum() - 1) < 1e-9)
            dm.append(float(np.linalg.norm(post.mean.array - TRUE_W)))
            dmap.append(float(np.linalg.norm(post.map.array - TRUE_W)))
        out["rows"].append({"n_incidents": n, "distance_mean": float(np.mean(dm)), "distance_map": float(np.mean(dmap)),
                            "distance_mean_each": dm, "on_simplex": on_simplex})
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=12, help="simulated runs (default 12)")
    p.add_argument("--duration-s", type=float, default=90.0)
    p.add_argument("--seed", type=int, default=1, help="seed offset")
    p.add_argument("--out", default="outputs/fusion_suite", help="output folder")
    p.add_argument("--site", choices=["perimeter", "default"], default="perimeter",
                   help="perimeter: default site + 3 cameras, 1 acoustic array, 1 RF sensor (default); default: as is")
    p.add_argument("--quick", action="store_true", help="2 short runs, no attack scenario (smoke test)")
    args = p.parse_args(argv)

    from droneshield.fusion.score import fuse_arrays
    from droneshield.fusion.weights import learn_weights

    from droneshield.evaluation.fusion_metrics import (
        ablation_table,
        concat_tracksets,
        cross_validate,
        cross_validated_ablation,
        deployment_table,
        evaluate_scores,
        label_tracks,
        label_tracks_by_position,
        make_trackset,
        markdown_table,
        mcnemar_table,
        plot_roc,
        sensitivity_table,
    )

    runs = 2 if args.quick else args.runs
    duration = 40.0 if args.quick else args.duration_s
    os.makedirs(args.out, exist_ok=True)
    tsets, timing, max_flap, per_run = {t: [] for t in MIN_DURATION}, defaultdict(float), 0, []
    for r in range(runs):
        sc = _scenario_obj(args.seed + r, duration, args.site)
        res, site, tracks, rows, events, dt = run_pipeline(sc, seed=args.seed + r)
        for k, v in dt.items():
            timing[k] += v
        det_labels = label_tracks(tracks, res.detections, res.truth)
        pos_labels = label_tracks_by_position(tracks, res.truth)
        labels = label_tracks_by_position(tracks, res.truth, detections=res.detections)
        for task, parts in tsets.items():
            if task.endswith("@oracle"):
                continue
            lab = pos_labels if "@position" in task else det_labels if "@detections" in task else labels
            parts.append(make_trackset(rows, lab, task.split("@")[0], min_duration_s=MIN_DURATION[task]))
        from droneshield.fusion.assess import assess_tracks

        from droneshield.fusion.evidence import EvidenceConfig

        # The oracle's detections are the truth object's: no soft (JPDA) re-association of them.
        o_rows = assess_tracks(site, oracle_association(tracks, res.detections, labels), res.detections,
                               evidence_config=EvidenceConfig(soft_association=()))
        tsets["detection@oracle"].append(make_trackset(o_rows, labels, "detection"))
        max_flap = max(max_flap, max_changes_in_window(events))
        kinds = defaultdict(int)
        for _, kind, _ in labels.values():
            kinds[kind] += 1
        per_run.append({"run": args.seed + r, "environment": vars(sc.environment), "tracks": len(labels),
                        "kinds": dict(kinds), "rows": len(rows), **{k: round(v, 2) for k, v in dt.items()}})
        print(f"run {args.seed + r}: {per_run[-1]}", file=sys.stderr)

    result = {"runs": per_run, "timing_s": dict(timing), "tasks": {}}
    for task, parts in tsets.items():
        ts = concat_tracksets(parts)
        kinds = defaultdict(int)
        for k in ts.kinds:
            kinds[str(k)] += 1
        abl = ablation_table(ts)
        # Table D-II's "Bayesian-adapted (5 incidents)": weights learned from 5 tracks of the first run.
        rng = np.random.default_rng(args.seed)
        first = parts[0]
        idx = rng.choice(len(first.labels), size=min(5, len(first.labels)), replace=False)
        post5 = learn_weights(first.values[idx], first.available[idx], first.labels[idx])
        sens = sensitivity_table(ts, extra=[("Bayesian-adapted (5 incidents)", post5.mean)])
        cv = cross_validate(ts, k=5, seed=args.seed)
        learned_all = learn_weights(ts.values, ts.available, ts.labels)
        learned_scores = evaluate_scores(fuse_arrays(ts.values, ts.available, learned_all.mean)[0], ts.labels)
        entry = {"n_tracks": len(ts.labels), "n_positive": int(ts.labels.sum()), "kinds": dict(kinds),
                 "ablation": abl, "deployments": deployment_table(ts), "weight_sensitivity": sens,
                 "mcnemar": mcnemar_table(ts), "cross_validation": cv,
                 "learned_on_all": {"weights": learned_all.mean.as_dict(), **learned_scores},
                 "full_beats_every_subset": all(r["auc"] < abl[-1]["auc"] for r in abl[:-1])}
        if task == "detection":
            # Every system adapted to its own modalities by the Dirichlet posterior, scored out of fold.
            entry["ablation_adapted_cv"] = cross_validated_ablation(ts, k=5, seed=args.seed)
            entry["adapted_full_beats_every_subset"] = all(
                r["auc"] < entry["ablation_adapted_cv"][-1]["auc"] for r in entry["ablation_adapted_cv"][:-1])
        result["tasks"][task] = entry
        plot_roc(ts, os.path.join(args.out, f"fusion_roc_{task.replace('@', '_')}.png"), title=f"Fusion ROC ({task})")
    det = result["tasks"]["detection"]
    result.update({"auc": det["ablation"][-1]["auc"], "tpr_at_far": det["ablation"][-1]["tpr_at_far"],
                   "accuracy": det["ablation"][-1]["accuracy"], "far": det["ablation"][-1]["far"]})
    all_det = concat_tracksets(tsets["detection"])
    # On the suite's own (correlated, weakly informative) evidence, and on independent
    # Beta(0.4, 0.4) evidence with every modality available (informative incidents).
    result["weight_recovery"] = {
        "suite_evidence": weight_recovery(all_det.values, all_det.available, seeds=2 if args.quick else 10),
        "synthetic_beta_evidence": weight_recovery(
            np.random.default_rng(7).beta(0.4, 0.4, (5000, 4)), np.ones((5000, 4), bool), seeds=2 if args.quick else 10),
    }
    result["alerts"] = {"max_changes_per_10s_suite": max_flap}
    if not args.quick:
        result["alerts"]["attack"] = [attack_lead_time(s) for s in (1, 2, 3)]

    from _common import emit

    md = [f"## Fusion suite ({runs} runs, {det['n_tracks']} tracks, detection task)", "",
          markdown_table(det["ablation"]), "",
          "### The same, each system's weights adapted by the Dirichlet posterior (5-fold, out of fold)", "",
          markdown_table(det["ablation_adapted_cv"]), "", "### Deployment configurations (Table D-I)", "",
          markdown_table(det["deployments"]), "", "### Weight sensitivity (Table D-II)", "",
          markdown_table(det["weight_sensitivity"]), "",
          f"## Detection, tracks assessed >= 10 s ({result['tasks']['detection@10s']['n_tracks']} tracks)", "",
          markdown_table(result["tasks"]["detection@10s"]["ablation"]), "",
          ("## Detection with oracle association (upper bound of the fusion layer, "
           f"{result['tasks']['detection@oracle']['n_tracks']} tracks)"), "",
          markdown_table(result["tasks"]["detection@oracle"]["ablation"]), "",
          ("## Detection, tracks labelled by the object they follow (label_tracks_by_position), "
           f"{result['tasks']['detection@position']['n_tracks']} tracks"), "",
          markdown_table(result["tasks"]["detection@position"]["ablation"]), "",
          f"## ... and of those, tracks assessed >= 10 s ({result['tasks']['detection@position10s']['n_tracks']} tracks)", "",
          markdown_table(result["tasks"]["detection@position10s"]["ablation"]), "",
          ("## Detection, tracks labelled by the plurality of the detections they used (label_tracks), "
           f"{result['tasks']['detection@detections']['n_tracks']} tracks"), "",
          markdown_table(result["tasks"]["detection@detections"]["ablation"]), "",
          f"## ... and of those, tracks assessed >= 10 s ({result['tasks']['detection@detections10s']['n_tracks']} tracks)", "",
          markdown_table(result["tasks"]["detection@detections10s"]["ablation"]), "",
          f"## Threat task (hostile intent), {result['tasks']['threat']['n_tracks']} tracks", "",
          markdown_table(result["tasks"]["threat"]["ablation"])]
    with open(os.path.join(args.out, "fusion_suite.md"), "w", encoding="utf-8") as f:
        f.write("\n".join(md) + "\n")
    with open(os.path.join(args.out, "fusion_suite.json"), "w", encoding="utf-8") as f:
        from droneshield.evaluation.fusion_metrics import dumps

        f.write(dumps(result) + "\n")
    print("\n".join(md), file=sys.stderr)
    emit(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
