"""Passive-only tracking (3 RF azimuth-only + 2 acoustic az/el arrays, no range) against the Cramér–Rao bound.

    .venv/bin/python benchmarks/passive_crlb.py [--seeds 1 2 3] [--duration-s 90] [--quick]

Stone Soup cannot start tracks from angles alone, so there is no peer here:
our tracker (default configuration) is scored against the geometry's limits.
For each seed of the simulator's ``passive-only`` scenario:

* ``rmse_m`` over CLEAR-MOT matches (threshold = cutoff 50 m) and, over the
  very same matched truth positions, ``crlb_rmse_m``: the RMS of the
  single-scan CRLB ``sqrt(trace J^-1)`` of the sensors covering the point
  (:func:`droneshield.evaluation.crlb.crlb_rmse_m`). The floor is
  ``rmse_m < crlb_rmse_m``: integrating over time must beat one scan.
  Also ``pcrlb_rmse_m``: the RMS over the same matches of the posterior
  bound along each drone's true path (CV model with ``--pcrlb-q``, every
  sensor at its own report times, information reduced by its P_d). Matches
  where the geometry leaves the point unobservable in 3-D (a drone beyond
  the acoustic arrays' range: azimuths alone do not fix its height; the
  tracker's height prior does) are counted in ``crlb_unobservable_matches``
  and left out of both bounds and of ``rmse_m_same_matches``.
* ``nees_mean`` (6-D) with two 95% chi-square intervals. ``nees_interval_95``
  treats every matched snapshot as an independent sample; a track's
  consecutive snapshots share most of their detections, so their errors are
  correlated and that interval is far too narrow (an exactly matched Kalman
  filter's time average falls inside it in about 40% of runs,
  ``tests/test_evaluation_metrics.py``). The floor is checked on
  ``nees_interval_95_correlated``: the chi-square interval with the
  effective sample size ``nees_effective_samples`` (each track's snapshots
  divided by the integrated autocorrelation time of its NEES series), the
  interval the smoothing benchmark uses; a matched filter falls inside it in
  about 93% of runs;
* ``nees_tail`` and ``nees_by_truth_motion`` (diagnostics, not floors;
  :mod:`droneshield.evaluation.nees_diagnostics`): the share of the 6-D NEES
  samples above chi-square's 99% quantile (16.8; 1% under a matched filter),
  their contribution to the mean and the mean of the rest (5.87 under a
  matched filter); and the mean NEES while the matched drone hovers, cruises,
  turns, accelerates along its track or climbs, with its position and velocity
  marginals (3 each under a matched filter);
* confirmation latency: for each drone, the time from its entry into the
  coverage (``max_range_m``) of at least three sensors to the first confirmed
  track snapshot within ``--latency-gate-m`` (150 m) of it and nearer to it
  than to any other drone (a track *of* that drone, however rough its first
  estimate: az-only bearings from 2 km have tens of metres of cross-range
  error); the floor is every latency <= 10 s. Also reported with the strict
  definition (first CLEAR-MOT match within the 50 m cutoff);
  ``localisable_s`` / ``confirm_latency_after_localisable_s`` (a diagnostic,
  not the floor): the first time after the entry at which the largest axis
  of the drone's horizontal posterior CRLB is within the horizontal sigma a
  confirmed track must have (``confirm.max_position_sigma_m``, else
  ``delete.max_position_sigma_m``, 120 m), and the latency counted from
  there. A drone that enters coverage 2 km out, seen by the RF azimuths
  alone, is not localisable to 80 m (the bound before 2026-12-24) for its
  first 15-20 s by any estimator, nor to 120 m for up to 10 s (seeds 1-20);
  the floor's latency then measures the geometry, this one the tracker;
* false tracks per scan: confirmed tracks matched to no truth, averaged over
  the evaluation steps (10 Hz truth grid); the floor is <= 0.1.
  ``false_tracks_per_step_latency_gate`` (the floor's figure) matches with
  the latency's definition of "a track of that drone" (CLEAR-MOT within the
  150 m latency gate): a false track is a track of nothing. The latency
  floor and this one must use one definition: a snapshot that confirms a
  drone cannot also be a false track. ``false_tracks_per_step`` (CLEAR-MOT
  within the 50 m cutoff, reported beside it) also counts a drone's own
  track while it is more than 50 m off, which a far drone's track must be
  for its first tens of seconds: from RF azimuths alone (seed 1's D1, 1.6-1.9
  km out) the horizontal posterior CRLB is 119 m 6 s after it enters
  coverage, 89 m at 10 s and still 54 m at 20 s, so any track confirmed
  within the latency floor is more than 50 m off much of that time.
  ``far_snapshots`` counts those snapshots (nearest drone within the gate,
  beyond the cutoff) and gives that drone's horizontal posterior CRLB there
  (median, 10th percentile);
"""
from __future__ import annotations

import _common as C
import numpy as np


def coverage_entry_s(site, table, k_min: int = 3):
    """For each truth object, the first truth time at which >= k_min sensors cover it (None if never)."""
    from droneshield.evaluation.crlb import sensor_sees

    out = {}
    for j, oid in enumerate(table.ids):
        p = table.state[:, j, :3]
        ok = ~np.isnan(p[:, 0])
        cnt = np.zeros(p.shape[0], int)
        if np.any(ok):
            for s in site.sensors:
                if s.type == "adsb":
                    continue
                seen = np.zeros(p.shape[0], bool)
                seen[ok] = sensor_sees(s, p[ok])
                cnt += seen
        hit = np.flatnonzero(cnt >= k_min)
        out[oid] = float(table.t_s[hit[0]]) if hit.size else None
    return out


def pcrlb_along_truth(site, detections, table, q_mps2: float):
    """Posterior CRLB position-RMSE bound (m) per truth id as (times, bound) using each sensor's report times."""
    from droneshield.evaluation.crlb import posterior_crlb

    times = {}
    for d in detections:
        times.setdefault(d.sensor, set()).add(round(d.t, 6))
    rows = sorted((t, sid) for sid, ts in times.items() for t in ts)
    rt = np.array([r[0] for r in rows])
    rs = [r[1] for r in rows]
    out = {}
    for j, oid in enumerate(table.ids):
        X = table.at(rt)[:, j, :]
        ok = ~np.isnan(X[:, 0])
        if not np.any(ok):
            continue
        idx = np.flatnonzero(ok)
        res = posterior_crlb(site, rt[idx], X[idx], q_mps2, sensor_of_row=[rs[i] for i in idx])
        h = res.covariance[:, :2, :2]
        out[oid] = (res.t_s, res.rmse_pos_m, np.sqrt(np.trace(h, axis1=1, axis2=2)),
                    np.sqrt(np.linalg.eigvalsh(h)[:, -1]))
    return out


def localisable_s(pc, entry, sigma_m: float):
    """Per drone, the first time at or after its coverage entry at which the geometry could locate it as well
    as the tracker requires of a confirmed track: the largest axis of its horizontal posterior CRLB (every
    report of every sensor since the start, along its true path) at most ``sigma_m`` (None: never)."""
    out = {}
    for oid, t_in in entry.items():
        if t_in is None or oid not in pc:
            continue
        tb, _, _, big = pc[oid]
        ok = np.flatnonzero((tb >= t_in - 1e-9) & (big <= sigma_m))
        out[oid] = float(tb[ok[0]]) if ok.size else None
    return out


def far_snapshots(table, tracks, cutoff_m: float, gate_m: float, pc):
    """Confirmed snapshots of a drone's track (nearest drone within ``gate_m``) that lie farther than
    ``cutoff_m`` from it: their count, share of all such tracks' snapshots, and the drone's horizontal
    posterior CRLB (m, RMS of the 2x2 position block) at those times (median, 10th percentile): the
    geometry's limit on how close any estimator could be there."""
    snaps = [s for s in tracks if s.status == "confirmed"]
    if not snaps or not table.ids:
        return {"n": 0, "share": 0.0, "horizontal_pcrlb_m_median": None, "horizontal_pcrlb_m_p10": None}
    t = np.array([s.t for s in snaps])
    p = np.array([s.position for s in snaps], float)
    d = np.linalg.norm(table.at(t)[..., :3] - p[:, None, :], axis=-1)
    d = np.where(np.isnan(d), np.inf, d)
    j = np.argmin(d, axis=1)
    dj = d[np.arange(t.size), j]
    near = dj <= gate_m
    off = near & (dj > cutoff_m)
    bounds = []
    for k in np.flatnonzero(off):
        oid = table.ids[j[k]]
        if oid not in pc:
            continue
        tb, _, bh = pc[oid][:3]
        bounds.append(bh[max(int(np.searchsorted(tb, t[k] + 1e-9)) - 1, 0)])
    return {"n": int(off.sum()), "share": float(off.sum() / max(int(near.sum()), 1)),
            "horizontal_pcrlb_m_median": float(np.median(bounds)) if bounds else None,
            "horizontal_pcrlb_m_p10": float(np.percentile(bounds, 10)) if bounds else None}


def first_confirmed_near(table, tracks, gate_m: float):
    """Per truth id, the first time (s) a confirmed track snapshot lies within ``gate_m`` of it and is nearer
    to it than to any other truth object (truth interpolated to the snapshot time)."""
    snaps = sorted((s for s in tracks if s.status == "confirmed"), key=lambda s: s.t)
    if not snaps or not table.ids:
        return {}
    t = np.array([s.t for s in snaps])
    p = np.array([s.position for s in snaps], float)
    tr = table.at(t)[..., :3]  # (S, N, 3)
    d = np.linalg.norm(tr - p[:, None, :], axis=-1)
    d = np.where(np.isnan(d), np.inf, d)
    j = np.argmin(d, axis=1)
    ok = d[np.arange(t.size), j] <= gate_m
    out = {}
    for k in np.flatnonzero(ok):
        out.setdefault(table.ids[j[k]], float(t[k]))
    return out


def run_seed(seed: int, duration_s, cutoff_m: float, q_mps2: float, batch_s: float, latency_gate_m: float):
    from droneshield.evaluation import (TruthTable, crlb_rmse_m, evaluate_tracks, nees_by_truth_motion,
                                        nees_tail_breakdown)

    sc = C.simulate("passive-only", seed, duration_s=duration_s, scan_period_s=batch_s)
    batches = C.scan_batches(sc.detections, sc.scan_period_s)
    ours = C.run_ours(sc.site, batches)
    table = TruthTable.from_states(sc.truth)
    scores = evaluate_tracks(table, ours.tracks, cutoff_m=cutoff_m, record_matches=True)
    s = scores.summary()
    s_gate = evaluate_tracks(table, ours.tracks, cutoff_m=cutoff_m, match_threshold_m=latency_gate_m).summary()
    m = scores.matches
    pos = np.array([x[4] for x in m]).reshape(-1, 3)
    bound = crlb_rmse_m(sc.site, pos) if len(m) else np.zeros(0)
    fin = np.isfinite(bound)
    err = np.array([x[3] for x in m])
    pc = pcrlb_along_truth(sc.site, sc.detections, table, q_mps2)
    pcb = []
    for t, oid, *_ in m:
        tb, b = pc[oid][:2]
        k = max(int(np.searchsorted(tb, t + 1e-9)) - 1, 0)
        pcb.append(b[k])
    pcb = np.asarray(pcb)
    far = far_snapshots(table, ours.tracks, cutoff_m, latency_gate_m, pc)
    entry = coverage_entry_s(sc.site, table)
    near = first_confirmed_near(table, ours.tracks, latency_gate_m)
    lat, lat_strict = {}, {}
    for oid, t_in in entry.items():
        if t_in is None:
            continue
        t_first = near.get(oid)
        lat[oid] = None if t_first is None else max(0.0, t_first - t_in)
        t_match = scores.first_match_t.get(oid)
        lat_strict[oid] = None if t_match is None else max(0.0, t_match - t_in)
    # Diagnostic beside the floor (which counts from the coverage entry): the latency from the moment the
    # geometry first allows the horizontal sigma a confirmed track must have (confirm / delete
    # max_position_sigma_m), since before it no estimator can locate the drone that well.
    from droneshield.tracking.config import load_tracker_config

    tc = load_tracker_config(None)
    sigma_conf = tc.confirm["max_position_sigma_m"] or tc.delete["max_position_sigma_m"]
    loc = localisable_s(pc, entry, float(sigma_conf))
    lat_loc = {}
    for oid, t_loc in loc.items():
        t_first = near.get(oid)
        if t_loc is not None:
            lat_loc[oid] = None if t_first is None else max(0.0, t_first - t_loc)
    never = [k for k, v in lat.items() if v is None]
    worst = max((v for v in lat.values() if v is not None), default=None)
    worst_strict = None if any(v is None for v in lat_strict.values()) else max(lat_strict.values(), default=None)
    return {
        "seed": seed,
        "n_drones": s["n_truth"],
        **C.metric_subset(s),
        "false_tracks_per_step_latency_gate": s_gate["false_tracks_per_step"],
        "far_snapshots": far,
        "nees_pos_mean": s["nees_pos_mean"],
        "nees_pos_interval_95": s["nees_pos_interval_95"],
        "nees_pos_interval_95_correlated": s["nees_pos_interval_95_correlated"],
        "nees_tail": nees_tail_breakdown(scores.nees6, 6, 0.99),
        "nees_by_truth_motion": nees_by_truth_motion(scores, table),
        "crlb_rmse_m": float(np.sqrt(np.mean(bound[fin] ** 2))) if np.any(fin) else None,
        "rmse_m_same_matches": float(np.sqrt(np.mean(err[fin] ** 2))) if np.any(fin) else None,
        "crlb_unobservable_matches": int(np.sum(~fin)),
        "pcrlb_rmse_m": float(np.sqrt(np.mean(pcb[fin] ** 2))) if np.any(fin) else None,
        "confirm_latency_s": lat,
        "confirm_latency_max_s": worst,
        "confirm_latency_gate_m": latency_gate_m,
        "confirm_latency_clear_mot_s": lat_strict,
        "confirm_latency_clear_mot_max_s": worst_strict,
        "never_confirmed": never,
        "localisable_sigma_m": float(sigma_conf),
        "localisable_s": loc,
        "confirm_latency_after_localisable_s": lat_loc,
        "confirm_latency_after_localisable_max_s": max((v for v in lat_loc.values() if v is not None), default=None),
        "time_per_scan": C.timing_summary(ours.scan_times_s),
        "stats": ours.stats,
    }


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds (default: --seed)")
    p.add_argument("--duration-s", type=float, default=None, help="default: the scenario's")
    p.add_argument("--cutoff-m", type=float, default=50.0)
    p.add_argument("--pcrlb-q", type=float, default=1.0, help="CV process-noise density of the PCRLB (m^2/s^3)")
    p.add_argument("--batch-s", type=float, default=0.5, help="detections handed to the tracker per call (s)")
    p.add_argument("--latency-gate-m", type=float, default=150.0,
                   help="a confirmed track within this of a drone (and nearest to it) counts as its confirmation")
    args = p.parse_args(argv)
    seeds = args.seeds or [args.seed]
    if args.quick:
        seeds, args.duration_s = seeds[:1], 15.0
    C.single_core()
    runs = [run_seed(sd, args.duration_s, args.cutoff_m, args.pcrlb_q, args.batch_s, args.latency_gate_m)
            for sd in seeds]

    def all_(f):
        return all(f(r) for r in runs)

    acceptance = {
        "every_drone_confirmed_within_10s": all_(
            lambda r: not r["never_confirmed"] and r["confirm_latency_max_s"] is not None
            and r["confirm_latency_max_s"] <= 10.0),
        "every_drone_matched_within_10s_at_cutoff": all_(
            lambda r: r["confirm_latency_clear_mot_max_s"] is not None and r["confirm_latency_clear_mot_max_s"] <= 10.0),
        "false_tracks_per_scan_le_0.1": all_(lambda r: r["false_tracks_per_step_latency_gate"] is not None
                                             and r["false_tracks_per_step_latency_gate"] <= 0.1),
        "false_tracks_per_scan_le_0.1_at_cutoff": all_(lambda r: r["false_tracks_per_step"] is not None
                                                       and r["false_tracks_per_step"] <= 0.1),
        "rmse_below_single_scan_crlb": all_(lambda r: r["rmse_m_same_matches"] is not None
                                            and r["rmse_m_same_matches"] < r["crlb_rmse_m"]),
        "nees_inside_95_interval": all_(
            lambda r: r["nees_mean"] is not None and r["nees_interval_95_correlated"][0] is not None
            and r["nees_interval_95_correlated"][0] <= r["nees_mean"] <= r["nees_interval_95_correlated"][1]),
        "nees_inside_95_interval_independent_samples": all_(
            lambda r: r["nees_mean"] is not None
            and r["nees_interval_95"][0] <= r["nees_mean"] <= r["nees_interval_95"][1]),
    }
    C.emit({"benchmark": "passive_crlb", "scenario": "passive-only", "quick": bool(args.quick),
            "cutoff_m": args.cutoff_m, "pcrlb_q_mps2": args.pcrlb_q, "runs": runs, "acceptance": acceptance})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
