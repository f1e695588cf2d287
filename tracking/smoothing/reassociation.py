r"""Smoothing-time re-association: re-solve contested sensor scans against the smoothed tracks.

The online tracker assigns each scan's detections to tracks with the past
only; when two targets are close in a sensor's measurement space it can give
track A the detection of target B and the other way round, for several scans
in a row. The batch smoother re-estimates every state from the associations
it is given, so it fits such a swap. Offline the analyst also has the future:
this module re-solves those scans against the *smoothed* tracks.

What is decided: for every **scan** (one sensor, one timestamp) whose
detections are used by two or more smoothed tracks (each using exactly one of
them), the one-to-one assignment of those detections to those tracks. What
scores it: the tracker's own association likelihood (``association.py``),

.. math::
    c_{ij} = \tfrac12\bigl(y_{ij}^T S_{ij}^{-1} y_{ij} + \ln\det(2\pi S_{ij})\bigr), \qquad
    y_{ij} = z_j \ominus h(\hat x_i^{(-)}), \quad S_{ij} = H P_i^{(-)} H^T + R_j

(wrapped angle residuals, the log-det term), with :math:`\hat x_i^{(-)}`,
:math:`P_i^{(-)}` track *i*'s smoothed state at the scan time **with its own
detection of that scan left out** (a leave-one-out, "smoothed prediction"
state). Why leave it out: the smoothed state at that time was fitted to the
detection the tracker gave it, so that detection's residual is shrunk
(covariance :math:`R - H P_s H^T`) while every other detection's is not
(:math:`R + H P_s H^T`); scoring against :math:`P_s` would favour the
current assignment by construction. With the scan's detection removed, every
candidate detection is scored against the same predictive density
:math:`p(z \mid \text{all of track } i\text{'s other detections})`, past and
future, which is exactly the quantity whose product over tracks is the
likelihood of an assignment. The removal is exact for the linearised
problem and costs no re-solve: the detection's factor touches one state, so

.. math::
    A = R/w - H P_s H^T, \quad \hat x^{(-)} = \hat x_s - P_s H^T A^{-1} y, \quad
    P^{(-)} = P_s + P_s H^T A^{-1} H P_s

(:math:`y = z \ominus h(\hat x_s)`, :math:`w` the detection's robust
weight in the final fit, so what is removed is the information the fit
actually took from it). The detection-probability and clutter terms of the
tracker's log-likelihood ratio are the same for every permutation of the same
detections among the same tracks (each track keeps one detection, each
detection stays used), so they cancel; only permutations are considered
(unused detections of the scan are not brought in, used ones are not dropped).
Pairs outside the tracker's chi-square gate (``gate_probability``) are not
allowed; a scan with no gated cross pair is not contested.

Each scan's assignment is solved with
:func:`scipy.optimize.linear_sum_assignment`; a scan whose best assignment
is cheaper than the current one is a **proposal**. Whether to accept is not
decided scan by scan: a swap by the tracker lasts several scans, and while
the other swapped scans stay in the tracks each scan's leave-one-out state is
pulled towards the wrong target, so one scan's gain understates the evidence
(measured on the passive-only scenario: 1.39, 0.79 and 0.56 for the three
swapped rf3 scans, 3.11 for the three together). Proposals of the same sensor
that move detections between the same tracks, consecutive among that
sensor's scans those tracks share, form a **run**; a run is accepted when the
tracks' Laplace log-evidence (:func:`track_evidence`: every detection of the
track, its final motion model including the per-segment scales of the first
smoothing, the measurement normalisers) rises by at least ``margin`` with the
run's assignments in place of the current ones:

.. math::
    \sum_{i \in \text{run's tracks}} \ln p(Z_i^{new}) - \ln p(Z_i^{cur}) \ge \text{margin}
    \quad (\text{default } \ln 19)

i.e. the new association of the run is at least 19 times as likely as the
current one (posterior probability 0.95 with equal priors on the two; the
motion model's scales were fitted to the current association, which only
favours keeping it). The joint evidence accounts for the correlation between
the scans of a run that a sum of per-scan gains would ignore. Runs are tested
in order of decreasing summed per-scan gain, each against the associations
accepted so far in the pass; a run whose summed per-scan gain is below
``SCREEN`` (0.5) times the margin is not tested (a cost screen, see
:data:`SCREEN`). The tracks that changed are re-smoothed from scratch (with
their new associations) and the next pass scores only the scans those tracks
use, until a pass changes nothing.

Frame and units: ENU m, m/s, s; measurements in the models' units (radians,
metres, pixels).
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from droneshield.core.types import Detection, Site, TrackState
from scipy.optimize import linear_sum_assignment

from ..association import chi2_gate
from ..measurements import measurement_for
from .engine import robust_weight

__all__ = [
    "DEFAULT_MARGIN",
    "ScanChange",
    "ScanDecision",
    "contested_scans",
    "leave_one_out",
    "leave_one_out_rows",
    "reassociation_pass",
    "scan_costs",
    "track_evidence",
]

#: natural-log margin by which a run's new association must raise the tracks' evidence: a likelihood ratio of at
#: least 19, i.e. a posterior probability of 0.95 for the new association against the current one (equal priors)
DEFAULT_MARGIN = float(np.log(19.0))
#: runs whose summed per-scan (leave-one-out) gain is below this share of the margin are not tested by
#: evidence, to save the re-solves: measured on the passive-only scenario, the summed per-scan gain is within
#: 0.4 of the evidence gain for each of the 15 runs proposed there (docs/smoothing.md)
SCREEN = 0.5


@dataclass(frozen=True)
class ScanDecision:
    """One contested scan: its tracks, the detections they use (current assignment: ``dets[i]`` on
    ``tracks[i]``), the cost matrix ``cost[i, j]`` (track i, detection j; inf outside the gate), the best
    assignment ``best[i]`` (column of track i) and the costs of the current and best assignments."""

    sensor: str
    t: float
    tracks: tuple
    dets: tuple
    cost: np.ndarray
    best: np.ndarray
    current_cost: float
    best_cost: float


@dataclass(frozen=True)
class ScanChange:
    """A detection moved from one track to another at one scan (``track_from`` used it before)."""

    sensor: str
    t: float
    detection: Any
    track_from: Any
    track_to: Any
    gain: float  # log-evidence gain of the run of scans this change was accepted with (natural log)

    def to_dict(self) -> dict:
        return {"sensor": self.sensor, "t": self.t, "detection": self.detection, "from_track": self.track_from,
                "to_track": self.track_to, "gain": round(float(self.gain), 4)}


def _used_detections(rows: Sequence[TrackState]) -> list:
    seen, out = set(), []
    for r in rows:
        for d in r.detections:
            if d not in seen:
                seen.add(d)
                out.append(d)
    return out


def contested_scans(rows_by_track: Mapping[Any, Sequence[TrackState]], det_by_id: Mapping[Any, Detection],
                    tracks: Sequence) -> list[tuple]:
    """Scans ``(sensor, t, ((track, detection id), ...))`` whose detections two or more of ``tracks`` use.

    A track that uses two detections of one scan, or a detection that two tracks use, makes the scan
    ambiguous for a permutation: such scans are left out.
    """
    users: dict[Any, list] = defaultdict(list)
    for trk in tracks:
        for did in _used_detections(rows_by_track[trk]):
            users[did].append(trk)
    scans: dict[tuple, list] = defaultdict(list)
    shared = set()
    for did, trks in users.items():
        d = det_by_id.get(did)
        if d is None:
            continue
        key = (d.sensor, float(d.t))
        if len(trks) > 1:
            shared.add(key)
        for trk in trks:
            scans[key].append((trk, did))
    out = []
    for key, pairs in scans.items():
        trks = [p[0] for p in pairs]
        if len(set(trks)) < 2 or key in shared or len(set(trks)) != len(trks):
            continue
        out.append((key[0], key[1], tuple(sorted(pairs, key=lambda p: str(p[0])))))
    out.sort(key=lambda s: (s[1], s[0]))
    return out


def leave_one_out_rows(model, z: np.ndarray, X: np.ndarray, P: np.ndarray, kernel: str = "huber"):
    """States with each row's own detection removed, vectorised: ``(X_loo (n, 6), P_loo (n, 6, 6), ok (n,))``.

    ``model`` the measurement model of n detections (one row each), ``z`` (n, dim) their values, ``X`` (n, 6)
    / ``P`` (n, 6, 6) the smoothed means and marginal covariances of the states they were fitted to (ENU m,
    m/s). The information removed is each detection's robust-weighted one (weight of its whitened residual
    at ``X``). ``ok`` is False where ``R / w - H P H^T`` is not positive definite (the detection's
    information exceeds the posterior's); those rows' outputs are meaningless.
    """
    R = np.broadcast_to(np.asarray(model.R(), float), (len(X), model.dim, model.dim))
    zh = np.asarray(model.h(X), float)
    H = np.asarray(model.jacobian(X), float)
    y = model.residual(z, zh)
    sig = np.sqrt(np.einsum("nii->ni", R))
    w = np.maximum(robust_weight(np.linalg.norm(y / sig, axis=1), kernel, None, model.dim), 1e-12)
    PH = P @ np.swapaxes(H, 1, 2)  # (n, 6, dim)
    A = R / w[:, None, None] - H @ PH
    A = 0.5 * (A + np.swapaxes(A, 1, 2))
    ok = np.linalg.eigvalsh(A)[:, 0] > 0.0
    A[~ok] = np.eye(model.dim)
    G = np.linalg.solve(A, np.concatenate([y[..., None], np.swapaxes(PH, 1, 2)], axis=2))
    Xl = X - np.einsum("nij,nj->ni", PH, G[:, :, 0])
    Pl = P + PH @ G[:, :, 1:]
    return Xl, 0.5 * (Pl + np.swapaxes(Pl, 1, 2)), ok


def leave_one_out(model, z, x, P, kernel: str = "huber"):
    """Track state at a scan with its own detection removed: ``(x (6,), P (6, 6))``.

    ``model`` a one-row measurement model of the detection, ``z`` (dim,) its value, ``x`` / ``P`` the
    smoothed mean and marginal covariance of the state it was fitted to (ENU m, m/s); one row of
    :func:`leave_one_out_rows`. Raises ``numpy.linalg.LinAlgError`` when ``R / w - H P H^T`` is not
    positive definite.
    """
    Xl, Pl, ok = leave_one_out_rows(model, np.asarray(z, float)[None], np.asarray(x, float)[None],
                                    np.asarray(P, float)[None], kernel)
    if not ok[0]:
        raise np.linalg.LinAlgError("leave-one-out: the detection's information exceeds the posterior's")
    return Xl[0], Pl[0]


def _states_at(res, t: np.ndarray):
    """Indices into ``res.state_t`` of times ``t`` (-1 where no state variable is at that time)."""
    ts = res.state_t
    if ts is None or not len(ts):
        return np.full(len(t), -1)
    k = np.clip(np.searchsorted(ts, t + 1e-6, side="right") - 1, 0, len(ts) - 1)
    return np.where(np.abs(ts[k] - t) <= 1e-6, k, -1)


def scan_costs(site: Site, det_by_id: Mapping[Any, Detection], results: Mapping[Any, Any], scans: Sequence[tuple],
               kernel: str = "huber", gate_probability: float = 0.999) -> list:
    """Cost matrix and best assignment of every scan in ``scans`` (see module doc), vectorised per sensor.

    Returns one :class:`ScanDecision` or None per scan (None when a track has no smoothed state at the scan
    time, a detection cannot be modelled, or a leave-one-out state is not defined).
    """
    sensors = site.sensors_by_id()
    out: list = [None] * len(scans)
    by_sensor: dict[str, list] = defaultdict(list)
    for k, sc in enumerate(scans):
        by_sensor[sc[0]].append(k)
    for sid, ks in by_sensor.items():
        sensor = sensors.get(sid)
        if sensor is None:
            continue
        # one entry per (scan, track): the track, its detection, its smoothed state at the scan time
        ent_scan, ent_i, ent_trk, ent_det = [], [], [], []
        for k in ks:
            for i, (trk, did) in enumerate(scans[k][2]):
                ent_scan.append(k)
                ent_i.append(i)
                ent_trk.append(trk)
                ent_det.append(did)
        ent_scan = np.asarray(ent_scan)
        t = np.array([scans[k][1] for k in ent_scan], float)
        N = len(ent_scan)
        X = np.zeros((N, 6))
        P = np.tile(np.eye(6), (N, 1, 1))
        ok = np.ones(N, bool)
        by_trk: dict[Any, list] = defaultdict(list)
        for e, trk in enumerate(ent_trk):
            by_trk[trk].append(e)
        for trk, es in by_trk.items():
            es = np.asarray(es)
            res = results[trk]
            idx = _states_at(res, t[es])
            good = idx >= 0
            ok[es[~good]] = False
            X[es[good]] = res.state_x[idx[good]]
            P[es[good]] = res.state_P[idx[good]]
        try:
            model, z = measurement_for(sensor, [det_by_id[d] for d in ent_det])
        except (ValueError, KeyError):
            continue
        R = np.broadcast_to(np.asarray(model.R(), float), (N, model.dim, model.dim))
        # leave-one-out: remove each entry's own detection (its robust-weighted information) from its state
        Xl, Pl, ok_loo = leave_one_out_rows(model, z, X, P, kernel)
        ok &= ok_loo
        # every (track entry a, detection entry b) pair of the same scan
        first = {}
        for e in range(N):
            first.setdefault(int(ent_scan[e]), e)
        pa, pb = [], []
        for k in ks:
            e0, n = first[k], len(scans[k][2])
            for a in range(n):
                for b in range(n):
                    pa.append(e0 + a)
                    pb.append(e0 + b)
        pa, pb = np.asarray(pa), np.asarray(pb)
        mb = model.take(pb) if model.n_rows > 1 else model
        Xa = Xl[pa]
        zh = np.asarray(mb.h(Xa), float)
        Hb = np.asarray(mb.jacobian(Xa), float)
        S = Hb @ Pl[pa] @ np.swapaxes(Hb, 1, 2) + R[pb]
        yb = mb.residual(z[pb], zh)
        sign, logdet = np.linalg.slogdet(2.0 * np.pi * S)
        good = sign > 0
        S[~good] = np.eye(model.dim)
        nis = np.einsum("ni,ni->n", yb, np.linalg.solve(S, yb[..., None])[..., 0])
        gate = chi2_gate(model.dim, gate_probability)
        allowed = good & np.isfinite(nis) & ((nis <= gate) | (pa == pb))
        c = np.where(allowed, 0.5 * (nis + np.where(good, logdet, 0.0)), np.inf)
        pos = 0
        for k in ks:
            e0, n = first[k], len(scans[k][2])
            cost = c[pos:pos + n * n].reshape(n, n)
            pos += n * n
            if not np.all(ok[e0:e0 + n]) or not np.all(np.isfinite(np.diag(cost))):
                continue
            tracks = tuple(p[0] for p in scans[k][2])
            dets = tuple(p[1] for p in scans[k][2])
            best = np.arange(n)
            if np.isfinite(cost).sum() > n:
                r_, c_ = linear_sum_assignment(np.where(np.isfinite(cost), cost, 1e12))
                cand = np.empty(n, dtype=np.int64)
                cand[r_] = c_
                if np.all(np.isfinite(cost[np.arange(n), cand])):
                    best = cand
            out[k] = ScanDecision(sid, float(scans[k][1]), tracks, dets, cost, best, float(np.trace(cost)),
                                  float(np.sum(cost[np.arange(n), best])))
    return out


def _apply(rows: Sequence[TrackState], mapping: Mapping[Any, Any]) -> list[TrackState]:
    """Rows with detection ids replaced by ``mapping`` (old -> new); ``extra["reassociated"]`` keeps the
    ``[filter id, smoothed id]`` pairs of each row (a chain A -> B -> C is A -> C; back to A is no change)."""
    out = []
    for r in rows:
        if not any(d in mapping for d in r.detections):
            out.append(r)
            continue
        hist = [list(p) for p in r.extra.get("reassociated", [])]
        for d in r.detections:
            if d in mapping:
                prev = next((p for p in hist if p[1] == d), None)
                if prev is not None:
                    hist.remove(prev)
                    if prev[0] != mapping[d]:
                        hist.append([prev[0], mapping[d]])
                else:
                    hist.append([d, mapping[d]])
        extra = {k: v for k, v in r.extra.items() if k != "reassociated"}
        if hist:
            extra["reassociated"] = hist
        out.append(replace(r, detections=tuple(mapping.get(d, d) for d in r.detections), extra=extra))
    return out


def _runs(decisions: Sequence[ScanDecision], scans: Sequence[tuple]) -> list[list[ScanDecision]]:
    """Proposals grouped into runs: same sensor, same set of tracks whose detection moves, consecutive
    among that sensor's scans that all of those tracks use (a scan none of them can be wrong about does not
    break a run; one of theirs where the best assignment is the current one does)."""
    by_key: dict[tuple, list] = defaultdict(list)
    for d in decisions:
        moved = frozenset(d.tracks[i] for i in range(len(d.tracks)) if d.best[i] != i)
        by_key[(d.sensor, moved)].append(d)
    out = []
    for (sensor, moved), props in by_key.items():
        shared = [sc[1] for sc in scans if sc[0] == sensor and moved <= {p[0] for p in sc[2]}]
        pos = {t: k for k, t in enumerate(shared)}
        props = sorted(props, key=lambda d: d.t)
        run = [props[0]]
        for d in props[1:]:
            if pos.get(d.t, -10) == pos.get(run[-1].t, -20) + 1:
                run.append(d)
            else:
                out.append(run)
                run = [d]
        out.append(run)
    return out


def reassociation_pass(site: Site, det_by_id: Mapping[Any, Detection], rows_by_track: Mapping[Any, list],
                       results: Mapping[Any, Any], kernel: str = "huber", prior_inflation: float = 100.0,
                       margin: float = DEFAULT_MARGIN, gate_probability: float = 0.999,
                       time_limit_s: float = 30.0, only_tracks=None) -> tuple:
    """One pass: propose per scan, group into runs, accept runs by evidence (see module doc).

    ``only_tracks``: score only the scans that involve one of these tracks (the ones re-smoothed by the
    previous pass; the other scans' states have not changed).

    Returns ``(new_rows_by_track, changes, stats)``: the rows of every track whose detections changed,
    one :class:`ScanChange` per moved detection, and counts ``{"scans_scored", "contested_scans",
    "proposals", "runs_tested", "runs_accepted"}``.
    """
    smoothed = [trk for trk, res in results.items() if res.smoothed and res.state_t is not None]
    scans = contested_scans(rows_by_track, det_by_id, smoothed)
    if only_tracks is not None:
        scans_scored = [sc for sc in scans if any(p[0] in only_tracks for p in sc[2])]
    else:
        scans_scored = scans
    decisions, n_scored, n_contested = [], 0, 0
    for dec in scan_costs(site, det_by_id, results, scans_scored, kernel, gate_probability):
        if dec is None:
            continue
        n_scored += 1
        n = len(dec.tracks)
        if np.isfinite(dec.cost).sum() > n:
            n_contested += 1  # a cross pair inside the gate: the tracks are close in this sensor's space
        if np.any(dec.best != np.arange(n)) and dec.best_cost < dec.current_cost:
            decisions.append(dec)
    runs = _runs(decisions, scans)
    runs.sort(key=lambda run: -sum(d.current_cost - d.best_cost for d in run))
    current = {trk: list(rows_by_track[trk]) for trk in smoothed}
    evidence: dict[Any, tuple] = {}

    def ev(trk, rows):
        res = results[trk]
        return track_evidence(site, rows, det_by_id, res.final_motion, kernel, prior_inflation,
                              x0=res.state_x.ravel(), time_limit_s=time_limit_s)

    def maps_of(run):
        maps: dict[Any, dict] = defaultdict(dict)
        for d in run:
            for i, trk in enumerate(d.tracks):
                if d.best[i] != i:
                    maps[trk][d.dets[i]] = d.dets[int(d.best[i])]
        return maps

    def gain_of(run, moved):
        maps, gain, trial = maps_of(run), 0.0, {}
        for trk in moved:
            if trk not in evidence:
                evidence[trk] = ev(trk, current[trk])
            new_rows = _apply(current[trk], maps.get(trk, {}))
            e1 = ev(trk, new_rows)
            trial[trk] = (new_rows, e1)
            gain += e1[0] - evidence[trk][0]
        return gain, trial

    changed, changes, accepted, n_tested = set(), [], 0, 0
    for run in runs:
        moved = sorted({d.tracks[i] for d in run for i in range(len(d.tracks)) if d.best[i] != i}, key=str)
        # the run's detections must still be where the proposals found them (an earlier run may have moved them)
        if any(old not in {x for r in current[trk] for x in r.detections}
               for trk, m in maps_of(run).items() for old in m):
            continue
        if sum(d.current_cost - d.best_cost for d in run) < SCREEN * margin:
            continue  # cost screen: the summed per-scan gain is far below the margin (see SCREEN)
        n_tested += 1
        gain, trial = gain_of(run, moved)
        if not np.isfinite(gain) or gain < margin:
            continue
        accepted += 1
        for trk in moved:
            current[trk], evidence[trk] = trial[trk][0], trial[trk][1]
            changed.add(trk)
        for d in run:
            for i, trk in enumerate(d.tracks):
                j = int(d.best[i])
                if j != i:
                    changes.append(ScanChange(d.sensor, d.t, d.dets[j], d.tracks[j], trk, gain))
    stats = {"scans_scored": n_scored, "contested_scans": n_contested, "proposals": len(decisions),
             "runs": len(runs), "runs_tested": n_tested, "runs_accepted": accepted}
    return {trk: current[trk] for trk in changed}, changes, stats


def track_evidence(site: Site, snaps: Sequence[TrackState], det_by_id: Mapping[Any, Detection], motion,
                   kernel: str = "huber", prior_inflation: float = 100.0, x0: np.ndarray | None = None,
                   max_iterations: int = 30, time_limit_s: float = 30.0):
    """Laplace log-evidence of one track's detections under its rows' associations, with ``motion`` fixed
    (the final motion model of a first smoothing, per-step scales included); returns ``(evidence, x)``.

    The measurement normalisers :math:`-\\tfrac12 \\ln\\det(2\\pi R_j)` are included, so tracks whose detection
    sets differ by a permutation within scans compare on the same footing.
    """
    from .batch import _spd, add_track_graph, log_evidence
    from .engine import LeastSquaresProblem

    snaps = sorted(snaps, key=lambda s: s.t)
    problem = LeastSquaresProblem()
    graph = add_track_graph(problem, site, snaps, det_by_id, motion, kernel, prior_inflation)
    if graph.n_detections < 2:
        return -np.inf, None
    if x0 is not None and len(x0) != len(problem.flat_initial()):
        x0 = None
    result = problem.solve(x0=x0, max_iterations=max_iterations, time_limit_s=time_limit_s)
    prior_cov = _spd(snaps[0].covariance_array * prior_inflation)
    ev = log_evidence(problem, result.x, graph, motion, prior_cov)
    norm = 0.0
    for g in problem._groups:
        R = np.asarray(g.model.R(), float)
        ld = np.linalg.slogdet(2.0 * np.pi * R)[1]
        norm -= 0.5 * float(np.sum(np.broadcast_to(ld, (len(g.var),))))
    return float(ev + norm), result.x
