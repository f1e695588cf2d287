"""Acceptance figures of the factor-graph smoother (issue 4).

Run: ``.venv/bin/python benchmarks/smoothing.py`` (full) or ``--quick`` (CI:
shorter runs, same code). Prints one JSON object per section and a summary.

Sections
--------
passive   passive-only scenario: filter vs RTS vs factor graph vs smoothing PCRLB; NEES; what the
          smoothing-time re-association did ("reassociation", with a truth check of the moved
          detections, evaluation only) and the headline smoother without it ("no_reassociation")
bias      one RF sensor's azimuth biased by 3 deg: recovered bias, RMSE with calibration vs unbiased
outliers  5% of bearings replaced by uniform outliers: robust vs non-robust vs clean
emitter   static pilot emitter from 60 s of RF bearings from three sensors
speed     1-hour 10 Hz track (36,000 states) batch time; fixed-lag step time with 20 tracks

Errors are per track row: each track is matched to the truth object nearest
to it on median, and its rows are compared with that object's truth
interpolated at the row times (ENU m). NEES uses the rows' covariances. Two
95% intervals are reported: the usual one that treats rows as independent
(far too narrow: a smoother's errors are correlated in time), and the one
with the effective sample size of the correlated rows
(:mod:`droneshield.tracking.smoothing.consistency`; its coverage is checked by
Monte Carlo on a matched model in ``tests/test_smoothing_nees.py``).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

import numpy as np
from droneshield.core.types import Detection, Sensor, Site, TrackState
from droneshield.tracking.motion import ConstantVelocity
from droneshield.tracking.smoothing import (
    ScaledMotion,
    apply_calibration,
    calibrate_sensors,
    locate_emitter,
    rts_smooth_tracks,
    smooth_tracks,
)
from droneshield.tracking.smoothing.batch import first_state_prior
from droneshield.tracking.smoothing.consistency import nees_interval_correlated
from droneshield.tracking.smoothing.flight_models import VerticalOUVelocity

from droneshield.evaluation.pcrlb import trajectory_pcrlb
from droneshield.evaluation.tracking_metrics import TruthTable, nees_interval

Q_SMOOTH = 3.0  # m^2/s^3: horizontal CV spectral density of the smoother, RTS and the bound
Q_VERTICAL = 0.3  # m^2/s^3: vertical; drones hold altitude far better than heading (the weak axis of bearings)
# s: correlation time of the smoother's climb rate (OU vertical velocity, VerticalOUVelocity; the library
# default); set from --tau-vertical-s in main (0: the random-walk climb rate of CV, the model before)
TAU_VERTICAL = {"s": 5.0}


Q_SCALES = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)  # per-track process-noise scales tried (evidence picks one)
Q_VERTICAL_SCALES = (0.25, 1.0, 4.0, 16.0, 64.0)  # per-track up-axis scales tried after the horizontal sweep
Q_SEGMENT_S = 4.0  # s: segment length of the per-segment process-noise scales (the headline smoother)


KERNEL = "huber"
# the headline smoother: every section uses it (set from --q-segment-s in main; None = one fixed model)
SMOOTHER = {"q_segment_s": Q_SEGMENT_S}
# the passive-only scenario's seed (None: the scenario's own, 3); set from --seed in main
SEED = {"seed": None}


def _motion():
    """The headline smoother's motion model (the library default with --tau-vertical-s 5)."""
    if not TAU_VERTICAL["s"]:
        return ConstantVelocity(Q_SMOOTH, q_vertical_mps2=Q_VERTICAL)
    return VerticalOUVelocity(Q_SMOOTH, q_vertical_mps2=Q_VERTICAL, tau_vertical_s=TAU_VERTICAL["s"])


def _rts_motion():
    """The RTS baseline's model: CV 3 / 0.3 (the library's RTS default). The filter rows are the tracker's
    posteriors under its own (CV-mode) models; an RTS pass with the OU climb rate on them divides the
    backward gain by e^(-dt/tau) at every step and amplifies their vertical-velocity errors (measured)."""
    return ConstantVelocity(Q_SMOOTH, q_vertical_mps2=Q_VERTICAL)


def _pcrlb_prior(motion):
    """Bound before the first report: nearly none (trajectory_pcrlb's default), plus the motion model's own
    first-state prior (the OU climb rate's stationary variance), which the smoother has too."""
    B0 = np.diag([1e6] * 3 + [1e4] * 3)
    own = first_state_prior(motion)
    if own is None:
        return B0
    H, _, C = own
    return np.linalg.inv(np.linalg.inv(B0) + H.T @ np.linalg.solve(C, H))


def _smooth(site, dets, rows, kernel=KERNEL):
    """The headline smoother (``SMOOTHER``) on a recording."""
    return smooth_tracks(site, dets, rows, motion=_motion(), kernel=kernel, **SMOOTHER)


def _smoother_name():
    seg = SMOOTHER["q_segment_s"]
    return "fixed q (one CV model)" if seg is None else f"per-segment q scales ({seg:g} s segments)"


def _match(rows, TT: TruthTable):
    """{track: (object index, row indices, truth (n, 6))} by median distance."""
    per = {}
    for i, r in enumerate(rows):
        if r.status != "deleted":
            per.setdefault(r.track, []).append(i)
    out = {}
    for trk, idx in per.items():
        t = np.array([rows[i].t for i in idx])
        truth = TT.at(t)  # (n, J, 6)
        p = np.array([rows[i].position for i in idx])
        d = np.linalg.norm(truth[:, :, :3] - p[:, None, :], axis=2)
        med = np.nanmedian(np.where(np.isfinite(d), d, np.nan), axis=0)
        if not np.any(np.isfinite(med)):
            continue
        j = int(np.nanargmin(med))
        ok = np.isfinite(truth[:, j, 0])
        out[trk] = (j, np.asarray(idx)[ok], truth[ok, j])
    return out


def _smoothed_only(report, match):
    """``match`` restricted to the tracks ``report`` smoothed (the others keep their filter rows, see section_passive)."""
    return {trk: m for trk, m in match.items() if trk in report.results and report.results[trk].smoothed}


def errors(rows, match, skip_s: float = 0.0):
    """Position errors (n, 3), state errors (n, 6), covariances (n, 6, 6) over matched rows."""
    e, P = [], []
    for (j, idx, truth) in match.values():
        t0 = rows[idx[0]].t if len(idx) else 0.0
        for i, x in zip(idx, truth):
            if rows[i].t - t0 < skip_s:
                continue
            e.append(rows[i].state - x)
            P.append(rows[i].covariance_array)
    return np.array(e).reshape(-1, 6), np.array(P).reshape(-1, 6, 6)


def nees_series(rows, match, dim):
    """Per matched track, the NEES of each row (time order) on the first ``dim`` state components."""
    out = []
    for m in match.values():
        e, P = errors(rows, {0: m})
        s = slice(0, dim)
        out.append(np.einsum("ni,nij,nj->n", e[:, s], np.linalg.inv(P[:, s, s]), e[:, s]))
    return out


def rmse(e):
    return float(np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1)))) if len(e) else float("nan")


def nees(e, P, dim=3):
    if not len(e):
        return float("nan")
    s = slice(0, dim)
    return float(np.mean(np.einsum("ni,nij,nj->n", e[:, s], np.linalg.inv(P[:, s, s]), e[:, s])))


def _simulate(name, duration_s=None):
    from droneshield.sim.scenario import load_scenario, simulate

    sc = load_scenario(name)
    if duration_s is not None:
        sc = sc.with_duration(duration_s)
    return simulate(sc, seed=SEED["seed"])


def _track(site, dets):
    from droneshield.tracking import track_file

    return track_file(site, dets)


def _context(quick: bool):
    """(site, detections, tracker rows, truth, truth table, match) of the passive-only scenario."""
    sim = _simulate("passive-only", 45.0 if quick else None)
    rows = _track(sim.site, sim.detections)
    TT = TruthTable.from_states(sim.truth)
    return sim.site, sim.detections, rows, sim.truth, TT, _match(rows, TT)


def section_passive(quick: bool):
    sim = _simulate("passive-only", 45.0 if quick else None)
    site, dets, truth = sim.site, sim.detections, sim.truth
    t0 = time.perf_counter()
    rows = _track(site, dets)
    t_track = time.perf_counter() - t0
    motion = _motion()
    t0 = time.perf_counter()
    rep = smooth_tracks(site, dets, rows, motion=motion, kernel=KERNEL, q_scales=Q_SCALES,
                        q_vertical_scales=Q_VERTICAL_SCALES, q_segment_s=None)
    t_smooth = time.perf_counter() - t0
    t0 = time.perf_counter()
    fixed = smooth_tracks(site, dets, rows, motion=motion, kernel=KERNEL, q_segment_s=None)
    t_fixed = time.perf_counter() - t0
    t0 = time.perf_counter()
    seg = _smooth(site, dets, rows)  # the headline smoother
    t_seg = time.perf_counter() - t0
    t0 = time.perf_counter()
    seg_off = smooth_tracks(site, dets, rows, motion=motion, kernel=KERNEL, reassociate=False, **SMOOTHER)
    t_seg_off = time.perf_counter() - t0
    rts = rts_smooth_tracks(rows, motion=_rts_motion())
    rts_smoother_model = rts_smooth_tracks(rows, motion=motion)  # reported only (see _rts_motion)
    scales = {trk: (r.q_scale or 1.0) for trk, r in rep.results.items()}
    vscales = {trk: (r.q_vertical_scale or 1.0) for trk, r in rep.results.items()}
    rts_same_q = []
    for trk, sc in scales.items():
        rts_same_q += rts_smooth_tracks([r for r in rows if r.track == trk],
                                        motion=ScaledMotion(_rts_motion(), sc, vscales[trk]))
    TT = TruthTable.from_states(truth)
    match_all = _match(rows, TT)
    # Tracks the headline smoother could not smooth (docs/smoothing.md "Bad input": fewer than two usable
    # detections, degenerate geometry, ...) keep their filter rows and filter covariances. Those rows test the
    # tracker, not the smoother, so the headline figures are over the rows of the smoothed tracks (every
    # comparison on the same rows); the same figures over all matched rows are in "all_rows".
    not_smoothed = {trk: m for trk, m in match_all.items()
                    if trk not in seg.results or not seg.results[trk].smoothed}
    match = {trk: m for trk, m in match_all.items() if trk not in not_smoothed}
    ef, Pf = errors(rows, match)
    er, Pr = errors(rts, match)
    es, Ps = errors(rep.tracks, match)
    ex, Px = errors(fixed.tracks, match)
    by_key = {(r.track, r.t): r for r in rts_same_q if r.status != "deleted"}
    er2, _ = errors([by_key.get((r.track, r.t), r) for r in rows], match)
    # smoothing PCRLB per track: the detections it used, truth at their times, the track's own motion model
    det_by_id = {d.id: d for d in dets}
    bound_sq = {}  # track -> (sum sq adaptive smoothing bound, sum sq fixed, sum sq filtering bound, rows)
    for trk, (j, idx, _) in match_all.items():
        ids = [d for i in idx for d in rows[i].detections]
        sched = {}
        for d in ids:
            if d in det_by_id:
                sched.setdefault(det_by_id[d].t, []).append(det_by_id[d].sensor)
        t_rep = np.array(sorted(sched))
        x_true = TT.at(t_rep)[:, j]
        ok = np.isfinite(x_true[:, 0])
        t_rows = np.array([rows[i].t for i in idx])
        sums = [0.0, 0.0, 0.0, len(t_rows), 0.0]
        for which, mo in (("adaptive", ScaledMotion(motion, scales.get(trk, 1.0), vscales.get(trk, 1.0))),
                          ("fixed", motion), ("cv", _rts_motion())):
            b = trajectory_pcrlb(site, t_rep[ok], x_true[ok], [sched[t] for t in t_rep[ok]], mo,
                                 prior_cov=_pcrlb_prior(mo))
            k = np.clip(np.searchsorted(b.t_s, t_rows + 1e-9) - 1, 0, b.t_s.size - 1)
            if which == "adaptive":
                sums[0] = float(np.sum(b.smooth_rmse_pos_m[k] ** 2))
                sums[2] = float(np.sum(b.filter_rmse_pos_m[k] ** 2))
            elif which == "fixed":
                sums[1] = float(np.sum(b.smooth_rmse_pos_m[k] ** 2))
            else:
                sums[4] = float(np.sum(b.smooth_rmse_pos_m[k] ** 2))
        bound_sq[trk] = sums

    def bound(tracks, col):
        n = sum(bound_sq[t][3] for t in tracks)
        return float(np.sqrt(sum(bound_sq[t][col] for t in tracks) / max(n, 1)))

    pcrlb_s, pcrlb_fixed, pcrlb_f = bound(match, 0), bound(match, 1), bound(match, 2)
    pcrlb_cv = bound(match, 4)
    eg, Pg = errors(seg.tracks, match)
    lo3c, hi3c, neff3 = nees_interval_correlated(nees_series(seg.tracks, match, 3), 3)
    lo6c, hi6c, neff6 = nees_interval_correlated(nees_series(seg.tracks, match, 6), 6)
    flo3, fhi3, _ = nees_interval_correlated(nees_series(fixed.tracks, match, 3), 3)
    flo6, fhi6, _ = nees_interval_correlated(nees_series(fixed.tracks, match, 6), 6)
    per_track_g = {str(trk): round(nees(*errors(seg.tracks, {trk: m}), 3), 3) for trk, m in match.items()}
    alo3, ahi3, _ = nees_interval_correlated(nees_series(rep.tracks, match, 3), 3)
    alo6, ahi6, _ = nees_interval_correlated(nees_series(rep.tracks, match, 6), 6)
    per_track = {str(trk): round(nees(*errors(fixed.tracks, {trk: m}), 3), 3) for trk, m in match.items()}
    per_track_a = {str(trk): round(nees(*errors(rep.tracks, {trk: m}), 3), 3) for trk, m in match.items()}
    lo3, hi3 = nees_interval(len(es), 3)
    lo6, hi6 = nees_interval(len(es), 6)
    # the same headline figures over every matched row, the unsmoothed tracks' filter rows included
    efa, _ = errors(rows, match_all)
    era, _ = errors(rts, match_all)
    ega, Pga = errors(seg.tracks, match_all)
    alo3c, ahi3c, aneff3 = nees_interval_correlated(nees_series(seg.tracks, match_all, 3), 3)
    alo6c, ahi6c, aneff6 = nees_interval_correlated(nees_series(seg.tracks, match_all, 6), 6)
    pcrlb_all = bound(match_all, 1)
    all_rows = {
        "rows": len(ega), "tracks": len(match_all),
        "rmse_filter_m": rmse(efa), "rmse_rts_m": rmse(era), "rmse_smoothed_m": rmse(ega),
        "pcrlb_smoothing_rmse_m": pcrlb_all,
        "ratio_smoothed_over_filter": rmse(ega) / rmse(efa), "ratio_smoothed_over_rts": rmse(ega) / rmse(era),
        "ratio_smoothed_over_pcrlb": rmse(ega) / pcrlb_all,
        "nees_pos": nees(ega, Pga, 3), "nees_pos_interval_95_correlated": [alo3c, ahi3c],
        "nees6": nees(ega, Pga, 6), "nees6_interval_95_correlated": [alo6c, ahi6c],
        "nees_effective_rows_pos_6d": [aneff3, aneff6],
        "nees_pos_per_track": {str(trk): round(nees(*errors(seg.tracks, {trk: m}), 3), 3)
                               for trk, m in match_all.items()},
    }
    # the headline smoother without smoothing-time re-association (the tracker's associations kept)
    eo, Po = errors(seg_off.tracks, match)
    olo3, ohi3, _ = nees_interval_correlated(nees_series(seg_off.tracks, match, 3), 3)
    olo6, ohi6, _ = nees_interval_correlated(nees_series(seg_off.tracks, match, 6), 6)
    re_stats = dict(seg.reassociation or {})
    changes = re_stats.pop("changes", [])
    # evaluation only: is each moved detection now on the track of the object that produced it?
    obj_of = {trk: TT.ids[m[0]] for trk, m in match_all.items()}
    truth_of = {d.id: d.extra.get("truth_id") for d in dets}
    right = sum(1 for c in changes if truth_of.get(c["detection"]) == obj_of.get(c["to_track"]))
    no_reassociation = {
        "rmse_smoothed_m": rmse(eo), "ratio_over_filter": rmse(eo) / rmse(ef), "ratio_over_rts": rmse(eo) / rmse(er),
        "ratio_over_pcrlb": rmse(eo) / pcrlb_fixed, "nees_pos": nees(eo, Po, 3), "nees6": nees(eo, Po, 6),
        "nees_pos_interval_95_correlated": [olo3, ohi3], "nees6_interval_95_correlated": [olo6, ohi6],
        "nees_pos_per_track": {str(trk): round(nees(*errors(seg_off.tracks, {trk: m}), 3), 3)
                               for trk, m in match.items()},
        "smooth_s": t_seg_off,
    }
    g_stats = dict(seg.gating or {})
    g_rej = g_stats.pop("rejected", {})
    # evaluation only: was each detection the gate removed from a track another object's (or clutter)?
    gating = {**g_stats, "rejected_of_the_tracks_own_object": sum(
        1 for trk, ids in g_rej.items() for d in ids if truth_of.get(d) == obj_of.get(trk))}
    reassociation = {**re_stats, "moved_detections_on_their_objects_track": right,
                     "moved_detections": len(changes),
                     "scans": sorted({(c["sensor"], round(c["t"], 3)) for c in changes})}
    unsmoothed = {}
    for trk, m in not_smoothed.items():
        r = seg.results.get(trk)
        e_u, P_u = errors(seg.tracks, {trk: m})
        unsmoothed[str(trk)] = {
            "rows": len(e_u), "truth_object": int(m[0]), "detections": r.n_detections if r else None,
            "t_s": [rows[int(m[1][0])].t, rows[int(m[1][-1])].t],
            "filter_rmse_m": rmse(e_u), "filter_nees_pos": nees(e_u, P_u, 3),
            "smoothing_pcrlb_rmse_m": float(np.sqrt(bound_sq[trk][1] / max(bound_sq[trk][3], 1))),
            "issues": [str(i) for i in (r.issues if r else ())],
        }
    out = {
        "section": "passive",
        "scenario": "passive-only" + (" (45 s)" if quick else ""),
        "figures_over": "rows of the tracks the headline smoother smoothed (see all_rows, not_smoothed_tracks)",
        "tracks": len(match),
        "rows": len(es),
        "rmse_filter_m": rmse(ef),
        "rmse_rts_m": rmse(er),
        "smoother": _smoother_name(),
        "rmse_smoothed_m": rmse(eg),
        "pcrlb_smoothing_rmse_m": pcrlb_fixed,
        "ratio_smoothed_over_filter": rmse(eg) / rmse(ef),
        "ratio_smoothed_over_rts": rmse(eg) / rmse(er),
        "ratio_smoothed_over_pcrlb": rmse(eg) / pcrlb_fixed,
        "motion": getattr(motion, "name", type(motion).__name__),
        "tau_vertical_s": TAU_VERTICAL["s"] or None,
        "seed": SEED["seed"],
        "rts_motion": "cv",
        "rmse_rts_with_the_smoothers_motion_m": rmse(errors(rts_smoother_model, match)[0]),
        "pcrlb_smoothing_rmse_m_cv_model": pcrlb_cv,
        "ratio_smoothed_over_pcrlb_cv_model": rmse(eg) / pcrlb_cv,
        "nees_pos_smoothed": nees(eg, Pg, 3),
        "nees_pos_interval_95": [lo3, hi3],
        "nees6_smoothed": nees(eg, Pg, 6),
        "nees6_interval_95": [lo6, hi6],
        "nees_pos_interval_95_correlated": [lo3c, hi3c],
        "nees6_interval_95_correlated": [lo6c, hi6c],
        "nees_effective_rows_pos_6d": [neff3, neff6],
        "nees_pos_per_track": per_track_g,
        "segment_smooth_s": t_seg,
        "reassociation": reassociation,
        "gating": gating,
        "no_reassociation": no_reassociation,
        "fixed_q": {"rmse_smoothed_m": rmse(ex), "ratio_over_filter": rmse(ex) / rmse(ef),
                    "ratio_over_rts": rmse(ex) / rmse(er), "ratio_over_pcrlb": rmse(ex) / pcrlb_fixed,
                    "nees_pos": nees(ex, Px, 3), "nees6": nees(ex, Px, 6),
                    "nees_pos_interval_95_correlated": [flo3, fhi3], "nees6_interval_95_correlated": [flo6, fhi6],
                    "nees_pos_per_track": per_track, "smooth_s": t_fixed},
        "nees_pos_filter": nees(ef, Pf, 3),
        "nees_pos_rts": nees(er, Pr, 3),
        "adaptive_q": {"q_scale_per_track": {str(k): v for k, v in scales.items()},
                       "q_vertical_scale_per_track": {str(k): v for k, v in vscales.items()},
                       "nees_pos_interval_95_correlated": [alo3, ahi3], "nees6_interval_95_correlated": [alo6, ahi6],
                       "nees_pos_per_track": per_track_a,
                       "rmse_smoothed_m": rmse(es), "ratio_over_filter": rmse(es) / rmse(ef),
                       "ratio_over_rts": rmse(es) / rmse(er), "pcrlb_smoothing_rmse_m": pcrlb_s,
                       "ratio_over_pcrlb": rmse(es) / pcrlb_s, "nees_pos": nees(es, Ps, 3),
                       "nees6": nees(es, Ps, 6), "smooth_s": t_smooth},
        "pcrlb_filtering_rmse_m_rms_incl_start": pcrlb_f,
        "rts_with_the_smoother_q_rmse_m": rmse(er2),
        "track_s": t_track,
        "issues": [str(i) for i in rep.issues + seg.issues][:10],
        "not_smoothed_tracks": unsmoothed,
        "all_rows": all_rows,
    }
    return out, (site, dets, rows, truth, TT, match_all)


def _bias_detections(dets, sensor_id, bias_deg):
    return [replace(d, az_deg=(d.az_deg + bias_deg) % 360.0) if d.sensor == sensor_id and d.az_deg is not None else d
            for d in dets]


def section_bias(quick: bool, ctx, rounds: int = 5, tol_deg: float = 0.05):
    """rf1 misaligned by +3 deg: calibrate from the tracker's own output on the biased data.

    A 3 deg misalignment spoils the tracker's associations (ghost tracks), so
    the procedure is the operational one: track, calibrate, remove the
    estimated biases from the detections, track again, until the correction
    changes by less than ``tol_deg``. The reported bias is the sum of the
    corrections; the RMSE is that of the last round's smoothed tracks.
    """
    site, dets, rows, _truth, TT, match = ctx
    clean = _smooth(site, dets, rows)
    e_clean_all, _ = errors(clean.tracks, match)
    e_clean, _ = errors(clean.tracks, _smoothed_only(clean, match))
    raw = _bias_detections(dets, "rf1", 3.0)
    cur = raw
    total = {s.id: 0.0 for s in site.sensors}
    history = []
    t0 = time.perf_counter()
    first = None
    for _ in range(rounds):
        brows = _track(site, cur)
        cal = calibrate_sensors(site, cur, brows, motion=_motion(), kernel=KERNEL)
        if first is None:
            first = cal.to_dict()
            e0, _ = errors(_smooth(site, cur, brows).tracks, _match(brows, TT))
        for sid, c in cal.sensors.items():
            total[sid] += c.az_bias_deg
        history.append({sid: round(c.az_bias_deg, 4) for sid, c in cal.sensors.items()})
        cur = apply_calibration(cur, cal)
        if max(abs(c.az_bias_deg) for c in cal.sensors.values()) < tol_deg:
            break
    t_cal = time.perf_counter() - t0
    final_rows = _track(site, cur)
    final = _smooth(site, cur, final_rows)
    final_match = _match(final_rows, TT)
    e_cal_all, _ = errors(final.tracks, final_match)
    e_cal, _ = errors(final.tracks, _smoothed_only(final, final_match))
    return {
        "section": "bias",
        "smoother": _smoother_name(),
        "calibration_model": "fixed q (one model, the smoother's motion): the joint bias estimate",
        "true_bias_deg": {"rf1": 3.0},
        "estimated_bias_deg": {k: v for k, v in total.items() if k in cal.sensors},
        "last_round_sigma_deg": {sid: c.sigma_deg for sid, c in cal.sensors.items()},
        "rf1_error_deg": total["rf1"] - 3.0,
        "rounds": len(history),
        "corrections_per_round_deg": history,
        "first_round_estimates": first,
        "rmse_unbiased_smoothed_m": rmse(e_clean),
        "rmse_biased_uncalibrated_smoothed_m": rmse(e0),
        "rmse_calibrated_smoothed_m": rmse(e_cal),
        "ratio_calibrated_over_unbiased": rmse(e_cal) / rmse(e_clean),
        "rmse_figures_over": "rows of the tracks each run's smoother smoothed (all_rows: every matched row)",
        "all_rows": {"rmse_unbiased_smoothed_m": rmse(e_clean_all), "rmse_calibrated_smoothed_m": rmse(e_cal_all),
                     "ratio_calibrated_over_unbiased": rmse(e_cal_all) / rmse(e_clean_all)},
        "not_smoothed_unbiased": sorted(str(k) for k, r in clean.results.items() if not r.smoothed),
        "not_smoothed_calibrated": sorted(str(k) for k, r in final.results.items() if not r.smoothed),
        "tracks_unbiased": len(match),
        "tracks_calibrated": len(final_match),
        "calibrate_s": t_cal,
    }


def section_outliers(quick: bool, ctx, fraction: float = 0.05, seed: int = 11):
    """5% of the associated bearings replaced by uniform ones (same ids, so the smoother must face them)."""
    site, dets, rows, _truth, _TT, match = ctx
    rng = np.random.default_rng(seed)
    used = {d for r in rows for d in r.detections}
    out_dets = []
    n_out = 0
    replaced = set()
    for d in dets:
        if d.id in used and d.az_deg is not None and rng.random() < fraction:
            d = replace(d, az_deg=float(rng.uniform(0.0, 360.0)))
            n_out += 1
            replaced.add(d.id)
        out_dets.append(d)
    res = {"section": "outliers", "smoother": _smoother_name(), "fraction": fraction, "outliers": n_out,
           "rmse_figures_over": "rows of the tracks the clean run smoothed (a track a run with outliers fails to "
                                "smooth counts with its filter rows); all_rows_*: every matched row"}
    ref = None
    for name, dd, kernel in (("clean_huber", dets, "huber"), ("outliers_huber", out_dets, "huber"),
                             ("outliers_cauchy", out_dets, "cauchy"), ("outliers_none", out_dets, "none")):
        rep = _smooth(site, dd, rows, kernel=kernel)
        ref = _smoothed_only(rep, match) if ref is None else ref
        e, _ = errors(rep.tracks, ref)
        res[f"rmse_{name}_m"] = rmse(e)
        res[f"all_rows_rmse_{name}_m"] = rmse(errors(rep.tracks, match)[0])
        res[f"not_smoothed_{name}"] = sorted(str(k) for k, r in rep.results.items() if not r.smoothed)
        res[f"issues_{name}"] = [str(i) for i in rep.issues][:5]
        rej = {d for ids in (rep.gating or {}).get("rejected", {}).values() for d in ids}
        res[f"gated_out_{name}"] = len(rej)
        if name != "clean_huber":
            res[f"gated_out_{name}_replaced_bearings"] = len(rej & replaced)
    res["ratio_huber_outliers_over_clean"] = res["rmse_outliers_huber_m"] / res["rmse_clean_huber_m"]
    res["ratio_cauchy_outliers_over_clean"] = res["rmse_outliers_cauchy_m"] / res["rmse_clean_huber_m"]
    res["ratio_nonrobust_outliers_over_clean"] = res["rmse_outliers_none_m"] / res["rmse_clean_huber_m"]
    return res


def section_emitter(quick: bool, runs: int = 20):
    """Pilot at a fixed ground point, 60 s of bearings from the passive site's three RF sensors at 2 Hz."""
    from droneshield.core.angles import az_el_from_enu

    sensors = (Sensor("rf1", "rf", (0.0, 0.0, 3.0), sigma_az_deg=1.5),
               Sensor("rf2", "rf", (600.0, 0.0, 3.0), sigma_az_deg=1.5),
               Sensor("rf3", "rf", (300.0, 520.0, 3.0), sigma_az_deg=1.5))
    site = Site(sensors=sensors)
    pilot = np.array([850.0, 1100.0, 0.0])
    errs, sig, within = [], [], 0
    for run in range(5 if quick else runs):
        rng = np.random.default_rng(1000 + run)
        dets = []
        for s in sensors:
            az, _ = az_el_from_enu(pilot - s.position_array)
            for k, t in enumerate(np.arange(0.0, 60.0, 0.5)):
                dets.append(Detection(t=float(t), sensor=s.id, id=f"{s.id}-{k}",
                                      az_deg=float(az + rng.normal(0.0, 1.5)) % 360.0))
        est = locate_emitter(site, dets)
        e = np.asarray(est.position[:2]) - pilot[:2]
        s1 = float(np.sqrt(np.trace(est.covariance[:2, :2])))  # 1-sigma horizontal radius (m)
        errs.append(float(np.linalg.norm(e)))
        sig.append(s1)
        within += bool(np.linalg.norm(e) <= 2.0 * s1)
        last = est
    return {
        "section": "emitter",
        "pilot_enu_m": pilot.tolist(),
        "runs": len(errs),
        "first_run": {"error_m": errs[0], "sigma_1_m": sig[0]},
        "median_error_m": float(np.median(errs)),
        "median_sigma_1_m": float(np.median(sig)),
        "fraction_within_2_sigma": within / len(errs),
        "rms_error_over_rms_sigma": float(np.sqrt(np.mean(np.square(errs)) / np.mean(np.square(sig)))),
        "ellipse_last_run": {"semi_major_m": last.semi_major_m, "semi_minor_m": last.semi_minor_m,
                             "major_bearing_deg": last.major_bearing_deg},
    }


def _long_track(n_states: int, dt_s: float, seed: int = 5):
    """A long CV track seen by rf (az/el) sensors in round robin; rows are truth + noise (initial values only)."""
    from droneshield.core.angles import az_el_from_enu

    rng = np.random.default_rng(seed)
    sensors = (Sensor("rf1", "rf", (0.0, 0.0, 3.0), sigma_az_deg=1.0, sigma_el_deg=1.0),
               Sensor("rf2", "rf", (900.0, 0.0, 3.0), sigma_az_deg=1.0, sigma_el_deg=1.0),
               Sensor("rf3", "rf", (450.0, 800.0, 3.0), sigma_az_deg=1.0, sigma_el_deg=1.0))
    site = Site(sensors=sensors)
    t = np.arange(n_states) * dt_s
    # a slow orbit keeps the target inside the sensor triangle for the whole hour
    w = 2 * np.pi / 300.0
    X = np.stack([450 + 300 * np.cos(w * t), 300 + 300 * np.sin(w * t), 80 + 10 * np.sin(w * 3 * t),
                  -300 * w * np.sin(w * t), 300 * w * np.cos(w * t), 30 * w * np.cos(w * 3 * t)], axis=1)
    az, el = az_el_from_enu(X[:, :3] - np.array([s.position for s in sensors])[np.arange(n_states) % 3])
    dets = [Detection(t=float(t[k]), sensor=sensors[k % 3].id, id=k, az_deg=float(az[k] + rng.normal(0, 1)) % 360.0,
                      el_deg=float(el[k] + rng.normal(0, 1))) for k in range(n_states)]
    P = np.diag([100.0] * 3 + [4.0] * 3)
    noisy = X + rng.normal(0.0, 1.0, X.shape) * np.array([10, 10, 10, 2, 2, 2.0])
    rows = [TrackState(t=float(t[k]), track=1, status="confirmed", position=tuple(noisy[k, :3]),
                       velocity=tuple(noisy[k, 3:]), covariance=tuple(map(tuple, P)), detections=(k,),
                       sensors=(sensors[k % 3].id,)) for k in range(n_states)]
    return site, dets, rows, X


def _fixed_lag_steps(n_tracks: int = 20, steps: int = 200, dt_s: float = 0.5, seed: int = 0):
    from droneshield.tracking.smoothing import FixedLagSmoother

    site = Site(sensors=(Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=1.0, sigma_el_deg=1.0),
                         Sensor("rf2", "rf", (800.0, 0.0, 0.0), sigma_az_deg=1.0, sigma_el_deg=1.0)))
    rng = np.random.default_rng(seed)
    x = np.zeros((n_tracks, 6))
    x[:, 0] = rng.uniform(0, 800, n_tracks)
    x[:, 1] = rng.uniform(300, 900, n_tracks)
    x[:, 2] = 80.0
    x[:, 3:5] = rng.normal(0, 5, (n_tracks, 2))
    fl = FixedLagSmoother(site, lag_s=5.0)
    P = tuple(map(tuple, np.diag([100.0] * 3 + [4.0] * 3)))
    times, cpu, did = [], [], 0
    for k in range(steps):
        t = k * dt_s
        x[:, :3] += dt_s * x[:, 3:]
        s = site.sensors[k % 2]
        d = x[:, :3] - s.position_array
        az = np.degrees(np.arctan2(d[:, 0], d[:, 1])) % 360 + rng.normal(0, 1, n_tracks)
        el = np.degrees(np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))) + rng.normal(0, 1, n_tracks)
        dets, snaps = [], []
        xe = x + rng.normal(0, 3, x.shape)
        for i in range(n_tracks):
            dets.append(Detection(t=t, sensor=s.id, id=did, az_deg=float(az[i]), el_deg=float(el[i])))
            snaps.append(TrackState(t=t, track=i, status="confirmed", position=tuple(xe[i, :3]),
                                    velocity=tuple(xe[i, 3:]), covariance=P, detections=(did,), sensors=(s.id,)))
            did += 1
        t0, c0 = time.perf_counter(), time.process_time()
        fl.update(snaps, dets)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return np.array(times[20:]) * 1e3, np.array(cpu[20:]) * 1e3, fl


def section_speed(quick: bool):
    from droneshield.tracking.smoothing import smooth_track

    n = 1800 if quick else 36000
    site, dets, rows, X = _long_track(n, 0.1)
    t0, c0 = time.perf_counter(), time.process_time()
    res = smooth_track(site, rows, {d.id: d for d in dets}, motion=ConstantVelocity(0.5), time_limit_s=60.0,
                       **SMOOTHER)
    t_batch, c_batch = time.perf_counter() - t0, time.process_time() - c0
    e = np.array([r.state for r in res.states])[:, :3] - X[:, :3]
    ms, cpu_ms, _ = _fixed_lag_steps(20, 80 if quick else 400)
    import os

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {
        "section": "speed",
        "smoother": _smoother_name(),
        "batch_states": n,
        "batch_s": t_batch,
        "batch_cpu_s": c_batch,
        "batch_iterations": res.solve.iterations,
        "batch_stop": res.solve.stop,
        "batch_rmse_m": float(np.sqrt(np.mean(np.sum(e**2, 1)))),
        "fixed_lag_tracks": 20,
        "fixed_lag_step_median_ms": float(np.median(ms)),
        "fixed_lag_step_p90_ms": float(np.percentile(ms, 90)),
        "fixed_lag_step_max_ms": float(np.max(ms)),
        "fixed_lag_step_cpu_median_ms": float(np.median(cpu_ms)),
        "fixed_lag_step_cpu_p90_ms": float(np.percentile(cpu_ms, 90)),
        "load_average_1min": load,
        "threads_note": "CPU time is the process's (all threads); run with OMP_NUM_THREADS=1 for one core",
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs for CI")
    ap.add_argument("--only", nargs="*", default=None, help="sections to run")
    ap.add_argument("--q-segment-s", type=float, default=Q_SEGMENT_S,
                    help="segment length (s) of the per-segment process-noise scales of the headline smoother, "
                         "used by every section (0: one fixed model)")
    ap.add_argument("--tau-vertical-s", type=float, default=TAU_VERTICAL["s"],
                    help="correlation time (s) of the smoother's OU climb rate (default 5, the library's; "
                         "0: the random-walk climb rate of CV)")
    ap.add_argument("--seed", type=int, default=None,
                    help="seed of the passive-only scenario (passive, bias, outliers; default: the scenario's, 3)")
    a = ap.parse_args(argv)
    TAU_VERTICAL["s"] = a.tau_vertical_s if a.tau_vertical_s and a.tau_vertical_s > 0 else 0.0
    SEED["seed"] = a.seed
    wanted = set(a.only or ["passive", "bias", "outliers", "emitter", "speed"])
    results = {}
    ctx = None
    SMOOTHER["q_segment_s"] = a.q_segment_s if a.q_segment_s and a.q_segment_s > 0 else None
    if "passive" in wanted:
        res, ctx = section_passive(a.quick)
        results["passive"] = res
        print(json.dumps(res))
        sys.stdout.flush()
    elif "bias" in wanted or "outliers" in wanted:
        ctx = _context(a.quick)
    for name, fn in (("bias", section_bias), ("outliers", section_outliers), ("emitter", section_emitter),
                     ("speed", section_speed)):
        if name in wanted:
            res = fn(a.quick, ctx) if name in ("bias", "outliers") else fn(a.quick)
            results[name] = res
            print(json.dumps(res))
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
