"""Multi-target tracking metrics: GOSPA, OSPA, CLEAR-MOT (MOTA, MOTP, ID switches), RMSE, NEES.

Frame and units: positions ENU metres, velocities ENU m/s, times seconds.
Distances are Euclidean position distances in metres.

How tracks meet truth
---------------------
Truth is sampled on its own time grid (the simulator writes every object at
every truth step). Evaluation happens at those truth times. At evaluation time
``t`` the *track set* is every track whose latest ``confirmed`` snapshot at or
before ``t`` is at most ``max_age_s`` old and is not followed by a ``deleted``
record; tentative records are ignored. A track is compared with truth
**interpolated to the track's own snapshot time** (linear in position and
velocity between truth samples), so a track is never extrapolated and never
penalised for being reported between truth samples.

Metrics
-------
GOSPA (Rahmathullah, García-Fernández, Svensson 2017) with ``p = 2``,
``alpha = 2``, cutoff ``c``:

.. math::
    d^{(c,2)}_2(X, Y) = \\Big( \\min_\\gamma \\sum_{(i,j)\\in\\gamma} d(x_i, y_j)^2
        + \\tfrac{c^2}{2} (|X| - |\\gamma|) + \\tfrac{c^2}{2} (|Y| - |\\gamma|) \\Big)^{1/2}

over assignments ``gamma`` of pairs closer than ``c``; solved with
:func:`scipy.optimize.linear_sum_assignment` on ``min(d, c)^2``. Its three
terms (localisation ``sum d^2``, missed ``c^2/2 * n_missed``, false
``c^2/2 * n_false``) are reported in m^2, averaged over time; the per-step
GOSPA (m) is the square root of their sum and ``gospa_mean`` its time mean.

OSPA (Schuhmacher, Vo, Vo 2008), order 2, same cutoff: normalised by
``max(|X|, |Y|)``.

CLEAR-MOT (Bernardin & Stiefelhagen 2008) with a distance threshold
(default: the cutoff): correspondences of the previous step are kept while
closer than the threshold, the rest are assigned by the Hungarian method;
an ID switch is counted when a truth object is matched to a track other than
the one it was last matched to. ``MOTA = 1 - (FN + FP + IDSW) / GT``,
``MOTP`` = mean matched distance (m), ``rmse_m`` = RMS matched distance (m).

NEES: 6-D (position and velocity) ``e^T P^{-1} e`` over each distinct matched
track snapshot, with ``e`` the snapshot state minus truth at the snapshot
time; also the 3-D position NEES. For ``N`` independent samples of dimension
``d`` the mean NEES lies in ``[chi2_{0.025}(N d), chi2_{0.975}(N d)] / N``
with 95% probability (Bar-Shalom, Li, Kirubarajan, *Estimation with
Applications to Tracking and Navigation*, 5.4.2): ``nees_interval_95``.
That interval assumes independent samples (Monte Carlo runs at one time).
Snapshots of one track are correlated in time (each shares most of its
detections with the one before), so over a time average it is far too
narrow: a matched-model Kalman filter's time-averaged 6-D NEES falls inside
it in only about 40% of runs (``tests/test_tracking_metrics.py``).
``nees_interval_95_correlated`` replaces ``N`` by the effective sample size
``sum_t n_t / tau_t`` (``tau_t`` the integrated autocorrelation time of
track ``t``'s NEES series, Geyer's initial positive sequence; only the
*shape* of the correlation is taken from the data, the level is the
chi-square one), the same interval the smoothing benchmark uses
(:mod:`droneshield.tracking.smoothing.consistency`); its coverage of a
matched-model filter is about 95%.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from droneshield.core.types import TrackState, TruthState

__all__ = [
    "GospaTerms",
    "TrackTable",
    "TrackingScores",
    "TruthTable",
    "evaluate_tracks",
    "gospa",
    "nees_interval",
    "ospa",
]


# --------------------------------------------------------------------------- truth / tracks


@dataclass(frozen=True)
class TruthTable:
    """Dense truth: ``state[k, j]`` = ENU [e, n, u, ve, vn, vu] of object ``ids[j]`` at ``t_s[k]``.

    NaN where the object does not exist. Built by :meth:`from_states`.
    """

    t_s: np.ndarray  # (K,)
    ids: tuple[Any, ...]
    state: np.ndarray  # (K, N, 6)
    kinds: tuple[str | None, ...] = ()

    @classmethod
    def from_states(
        cls, truth: Iterable[TruthState], kinds: Sequence[str] | None = None, max_gap_s: float = 5.0
    ) -> TruthTable:
        """Collect truth records (ENU m, m/s; t in s) onto the union of their times.

        An object's state at a grid time between two of its own samples is
        linearly interpolated; grid times more than ``max_gap_s`` from its
        nearest own sample, or outside its span, are NaN. ``kinds`` keeps only
        objects of those kinds (e.g. ``["drone"]``).
        """
        per_id: dict[Any, list[TruthState]] = {}
        kind_of: dict[Any, str | None] = {}
        for s in truth:
            if kinds is not None and s.kind not in kinds:
                continue
            per_id.setdefault(s.id, []).append(s)
            kind_of.setdefault(s.id, s.kind)
        ids = tuple(per_id)
        if not ids:
            return cls(np.zeros(0), (), np.zeros((0, 0, 6)), ())
        grid = np.unique(np.concatenate([np.array([s.t for s in v], float) for v in per_id.values()]))
        state = np.full((grid.size, len(ids), 6), np.nan)
        for j, oid in enumerate(ids):
            recs = sorted(per_id[oid], key=lambda s: s.t)
            t = np.array([s.t for s in recs], float)
            x = np.array([tuple(s.position) + tuple(s.velocity) for s in recs], float)
            t, first = np.unique(t, return_index=True)
            x = x[first]
            inside = (grid >= t[0] - 1e-9) & (grid <= t[-1] + 1e-9)
            k = np.clip(np.searchsorted(t, grid), 0, t.size - 1)
            near = np.minimum(np.abs(t[k] - grid), np.abs(t[np.maximum(k - 1, 0)] - grid))
            ok = inside & (near <= max_gap_s)
            for c in range(6):
                state[ok, j, c] = np.interp(grid[ok], t, x[:, c])
        return cls(grid, ids, state, tuple(kind_of[i] for i in ids))

    @property
    def n_objects(self) -> int:
        return len(self.ids)

    def at(self, t_s) -> np.ndarray:
        """Truth of every object at times ``t_s`` (m,) -> (m, N, 6); NaN where absent.

        Linear interpolation between grid times; exact at grid times (an
        object that appears at a grid time is present there).
        """
        t = np.atleast_1d(np.asarray(t_s, float))
        K = self.t_s.size
        out = np.full((t.size, self.n_objects, 6), np.nan)
        if K == 0:
            return out
        if K == 1:
            hit = np.abs(t - self.t_s[0]) <= 1e-9
            out[hit] = self.state[0]
            return out
        k = np.clip(np.searchsorted(self.t_s, t, side="right"), 1, K - 1)
        t0, t1 = self.t_s[k - 1], self.t_s[k]
        w = ((t - t0) / (t1 - t0))[:, None, None]
        a, b = self.state[k - 1], self.state[k]
        with np.errstate(invalid="ignore"):
            val = (1.0 - w) * a + w * b
        val = np.where(w <= 1e-12, a, np.where(w >= 1.0 - 1e-12, b, val))
        inside = (t >= self.t_s[0] - 1e-9) & (t <= self.t_s[-1] + 1e-9)
        out[inside] = val[inside]
        return out


@dataclass(frozen=True)
class TrackTable:
    """Track snapshots sorted by time: state (S, 6) ENU, covariance (S, 6, 6), track index (S,)."""

    t_s: np.ndarray
    track_index: np.ndarray
    state: np.ndarray
    covariance: np.ndarray
    deleted: np.ndarray  # (S,) bool: a deletion record
    track_ids: tuple[Any, ...]

    @classmethod
    def from_states(cls, tracks: Iterable[TrackState]) -> TrackTable:
        """Keep ``confirmed`` snapshots and ``deleted`` records (tentative ones are not reported tracks)."""
        rows = [s for s in tracks if s.status in ("confirmed", "deleted")]
        rows.sort(key=lambda s: s.t)
        index: dict[Any, int] = {}
        tidx = np.array([index.setdefault(_hashable(s.track), len(index)) for s in rows], dtype=int)
        n = len(rows)
        state = np.array([s.state for s in rows], float).reshape(n, 6)
        cov = np.array([s.covariance_array for s in rows], float).reshape(n, 6, 6)
        return cls(
            t_s=np.array([s.t for s in rows], float),
            track_index=tidx,
            state=state,
            covariance=cov,
            deleted=np.array([s.status == "deleted" for s in rows], bool),
            track_ids=tuple(index),
        )

    @property
    def n_tracks(self) -> int:
        return len(self.track_ids)


def _hashable(x):
    return tuple(x) if isinstance(x, list) else x


# --------------------------------------------------------------------------- set distances


@dataclass(frozen=True)
class GospaTerms:
    """One GOSPA evaluation (p = 2, alpha = 2): terms in m^2, ``distance_m`` in m."""

    distance_m: float
    localisation_m2: float
    missed_m2: float
    false_m2: float
    n_missed: int
    n_false: int
    assignment: tuple[tuple[int, int], ...]  # (truth index, estimate index) pairs closer than c


def _assign(D: np.ndarray, c: float):
    """Hungarian assignment on min(D, c)^2; returns (rows, cols) of the optimum (min(m, n) pairs)."""
    cost = np.minimum(np.nan_to_num(D, nan=np.inf, posinf=np.inf), c) ** 2
    return linear_sum_assignment(cost)


def _distance_matrix(truth_xyz, est_xyz, distances=None) -> np.ndarray:
    """(n, m) Euclidean distances (m) between truth and estimate positions, unless given."""
    if distances is not None:
        return np.asarray(distances, float)
    X = np.asarray(truth_xyz, float).reshape(-1, 3)
    Y = np.asarray(est_xyz, float).reshape(-1, 3)
    return np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=-1)


def gospa(truth_xyz, est_xyz, cutoff_m: float = 50.0, distances: np.ndarray | None = None) -> GospaTerms:
    """GOSPA (p = 2, alpha = 2) between truth positions (n, 3) and estimates (m, 3), ENU m.

    ``distances`` (n, m) may be given instead of computing Euclidean ones
    (the evaluator passes distances to truth at each track's own time).
    """
    c = float(cutoff_m)
    D = _distance_matrix(truth_xyz, est_xyz, distances)
    n, m = D.shape
    pairs: list[tuple[int, int]] = []
    loc = 0.0
    if n and m:
        r, k = _assign(D, c)
        d = D[r, k]
        good = np.isfinite(d) & (d < c)
        loc = float(np.sum(d[good] ** 2))
        pairs = [(int(a), int(b)) for a, b in zip(r[good], k[good])]
    a = len(pairs)
    missed = 0.5 * c * c * (n - a)
    false = 0.5 * c * c * (m - a)
    return GospaTerms(float(np.sqrt(loc + missed + false)), loc, missed, false, n - a, m - a, tuple(pairs))


def ospa(truth_xyz, est_xyz, cutoff_m: float = 50.0, distances: np.ndarray | None = None) -> float:
    """OSPA of order 2 (m) between truth (n, 3) and estimates (m, 3), ENU m; 0 when both are empty."""
    c = float(cutoff_m)
    D = _distance_matrix(truth_xyz, est_xyz, distances)
    n, m = D.shape
    if n == 0 and m == 0:
        return 0.0
    if n == 0 or m == 0:
        return c
    r, k = _assign(D, c)
    d = np.minimum(np.nan_to_num(D[r, k], nan=np.inf), c)
    return float(np.sqrt((np.sum(d**2) + c * c * abs(n - m)) / max(n, m)))


def nees_interval(n_samples: int, dim: int, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided interval of the mean NEES of ``n_samples`` independent ``dim``-D errors."""
    if n_samples <= 0:
        return (float("nan"), float("nan"))
    a = (1.0 - probability) / 2.0
    N = n_samples
    return (float(chi2.ppf(a, N * dim) / N), float(chi2.ppf(1.0 - a, N * dim) / N))


# --------------------------------------------------------------------------- evaluation over time


@dataclass
class TrackingScores:
    """Result of :func:`evaluate_tracks`; :meth:`summary` is the JSON object of ``droneshield evaluate``."""

    cutoff_m: float
    match_threshold_m: float
    t_s: np.ndarray
    gospa_t: np.ndarray
    gospa_loc_t: np.ndarray
    gospa_missed_t: np.ndarray
    gospa_false_t: np.ndarray
    ospa_t: np.ndarray
    n_truth_t: np.ndarray
    n_tracks_t: np.ndarray
    n_matched_t: np.ndarray
    false_tracks_t: np.ndarray  # CLEAR-MOT false positives per step
    id_switches: int
    motp_sum_m: float
    sq_err_sum_m2: float
    n_matches: int
    nees6: np.ndarray
    nees3: np.ndarray
    n_truth_objects: int
    n_track_ids: int
    track_time_s: float
    first_match_t: dict[Any, float] = field(default_factory=dict)  # truth id -> first matched time (s)
    truth_first_t: dict[Any, float] = field(default_factory=dict)  # truth id -> first appearance (s)
    vel_sq_err_sum: float = 0.0
    # (t_s, truth id, track id, distance_m, truth ENU position) of every CLEAR-MOT match; filled when
    # evaluate_tracks(record_matches=True)
    matches: list[tuple] = field(default_factory=list)
    # track index of each nees6 / nees3 sample (samples of one track are in time order)
    nees6_track: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    nees3_track: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    # snapshot time (s) and truth column (TruthTable index) of each nees6 sample
    nees6_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    nees6_truth: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    # of each nees6 sample, the NEES of its 3-D position and of its 3-D velocity marginal (chi-square 3 each
    # under a matched filter; they do not add up to the 6-D value where position and velocity errors correlate)
    nees6_position: np.ndarray = field(default_factory=lambda: np.zeros(0))
    nees6_velocity: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def nees_interval_correlated(self, dim: int = 6, probability: float = 0.95) -> tuple[float, float, float]:
        """Interval of the mean NEES with the effective sample size of the tracks' time-correlated
        samples (see the module docstring): ``(lo, hi, n_eff)``; NaNs when the samples' track indices
        were not recorded (scores not built by :func:`evaluate_tracks`)."""
        from droneshield.tracking.smoothing.consistency import nees_interval_correlated

        x, trk = (self.nees6, self.nees6_track) if dim == 6 else (self.nees3, self.nees3_track)
        if trk.size != x.size or x.size == 0:
            return (float("nan"), float("nan"), 0.0)
        series = [x[trk == i] for i in np.unique(trk)]
        return nees_interval_correlated(series, dim, probability)

    @property
    def mota(self) -> float:
        gt = float(np.sum(self.n_truth_t))
        if gt == 0:
            return float("nan")
        fn = float(np.sum(self.n_truth_t - self.n_matched_t))
        fp = float(np.sum(self.false_tracks_t))
        return 1.0 - (fn + fp + self.id_switches) / gt

    @property
    def rmse_m(self) -> float:
        return float(np.sqrt(self.sq_err_sum_m2 / self.n_matches)) if self.n_matches else float("nan")

    @property
    def motp_m(self) -> float:
        return self.motp_sum_m / self.n_matches if self.n_matches else float("nan")

    @property
    def id_switches_per_10_track_min(self) -> float:
        minutes = self.track_time_s / 60.0
        return 10.0 * self.id_switches / minutes if minutes > 0 else float("nan")

    def summary(self) -> dict[str, Any]:
        """Scalar figures (JSON-ready; NaN becomes None)."""
        lo, hi = nees_interval(self.nees6.size, 6)
        lo3, hi3 = nees_interval(self.nees3.size, 3)
        clo, chi, neff = self.nees_interval_correlated(6)
        clo3, chi3, neff3 = self.nees_interval_correlated(3)
        dur = float(self.t_s[-1] - self.t_s[0]) if self.t_s.size else 0.0
        out = {
            "gospa_mean": _mean(self.gospa_t),
            "gospa_loc": _mean(self.gospa_loc_t),
            "gospa_missed": _mean(self.gospa_missed_t),
            "gospa_false": _mean(self.gospa_false_t),
            "gospa_terms_unit": "m^2 (p=2 terms; gospa_mean in m)",
            "ospa_mean": _mean(self.ospa_t),
            "mota": self.mota,
            "motp_m": float(self.motp_m),
            "id_switches": int(self.id_switches),
            "id_switches_per_10_track_min": self.id_switches_per_10_track_min,
            "track_minutes": self.track_time_s / 60.0,
            "rmse_m": self.rmse_m,
            "velocity_rmse_mps": float(np.sqrt(self.vel_sq_err_sum / self.n_matches)) if self.n_matches else None,
            "nees_mean": _mean(self.nees6),
            "nees_dim": 6,
            "nees_interval_95": [lo, hi],
            "nees_interval_95_correlated": [clo, chi],
            "nees_pos_mean": _mean(self.nees3),
            "nees_pos_interval_95": [lo3, hi3],
            "nees_pos_interval_95_correlated": [clo3, chi3],
            "nees_samples": int(self.nees6.size),
            "nees_effective_samples": float(neff),
            "nees_pos_effective_samples": float(neff3),
            "false_tracks_per_step": _mean(self.false_tracks_t),
            "missed_per_step": _mean(self.n_truth_t - self.n_matched_t),
            "n_truth": int(self.n_truth_objects),
            "n_tracks": int(self.n_track_ids),
            "n_steps": int(self.t_s.size),
            "duration_s": dur,
            "cutoff_m": self.cutoff_m,
            "match_threshold_m": self.match_threshold_m,
        }
        return {k: _finite_or_none(v) for k, v in out.items()}


def _finite_or_none(v):
    """JSON-ready: NaN/inf (also inside lists) become None."""
    if isinstance(v, (list, tuple)):
        return [_finite_or_none(x) for x in v]
    if isinstance(v, float) and not np.isfinite(v):
        return None
    return v


def _mean(a) -> float:
    a = np.asarray(a, float)
    return float(np.mean(a)) if a.size else float("nan")


def evaluate_tracks(
    truth: Iterable[TruthState] | TruthTable,
    tracks: Iterable[TrackState] | TrackTable,
    cutoff_m: float = 50.0,
    match_threshold_m: float | None = None,
    max_age_s: float = 2.0,
    eval_times_s: np.ndarray | None = None,
    kinds: Sequence[str] | None = None,
    record_matches: bool = False,
) -> TrackingScores:
    """Score tracks against truth over time (ENU m, s). See the module docstring for the rules.

    ``match_threshold_m``: CLEAR-MOT distance threshold (default ``cutoff_m``).
    ``max_age_s``: a track without a snapshot for longer is no longer reported.
    ``eval_times_s``: evaluation times (default: the truth grid).
    ``kinds``: restrict truth to these object kinds.
    ``record_matches``: keep every CLEAR-MOT match in ``TrackingScores.matches``.
    """
    TT = truth if isinstance(truth, TruthTable) else TruthTable.from_states(truth, kinds=kinds)
    TK = tracks if isinstance(tracks, TrackTable) else TrackTable.from_states(tracks)
    c = float(cutoff_m)
    thr = c if match_threshold_m is None else float(match_threshold_m)
    times = TT.t_s if eval_times_s is None else np.sort(np.asarray(eval_times_s, float))
    K = times.size
    dt_next = np.diff(times, append=times[-1] + (np.median(np.diff(times)) if K > 1 else 0.0)) if K else times
    truth_now_all = TT.at(times) if K else np.zeros((0, TT.n_objects, 6))

    g, gl, gm, gf, os_, nt, nk, nm, fp = (np.zeros(K) for _ in range(9))
    latest = np.full(TK.n_tracks, -1, dtype=int)
    ptr = 0
    prev_match: dict[int, int] = {}  # truth j -> track i matched at the previous step
    last_match: dict[int, int] = {}  # truth j -> track i last ever matched
    idsw = 0
    motp_sum = sq_sum = vel_sq = 0.0
    n_match = 0
    track_time = 0.0
    nees_seen = set()
    nees6: list[float] = []
    nees3: list[float] = []
    nees6_trk: list[int] = []
    nees3_trk: list[int] = []
    nees6_t: list[float] = []
    nees6_truth: list[int] = []
    nees6_pos: list[float] = []
    nees6_vel: list[float] = []
    first_match: dict[Any, float] = {}
    matches_out: list[tuple] = []
    truth_first: dict[Any, float] = {}
    alive_any = ~np.all(np.isnan(TT.state[..., 0]), axis=0) if TT.n_objects else np.zeros(0, bool)
    for j in np.flatnonzero(alive_any):
        truth_first[TT.ids[j]] = float(TT.t_s[np.flatnonzero(~np.isnan(TT.state[:, j, 0]))[0]])

    for k, t in enumerate(times):
        # advance the latest-snapshot pointer of every track up to t
        end = int(np.searchsorted(TK.t_s, t + 1e-9, side="right"))
        if end > ptr:
            idx = np.arange(ptr, end)
            np.maximum.at(latest, TK.track_index[idx], idx)
            ptr = end
        have = latest >= 0
        live_tracks = np.flatnonzero(have)
        if live_tracks.size:
            snaps = latest[live_tracks]
            ok = (~TK.deleted[snaps]) & (t - TK.t_s[snaps] <= max_age_s + 1e-9)
            live_tracks, snaps = live_tracks[ok], snaps[ok]
        else:
            snaps = live_tracks
        truth_now = truth_now_all[k]
        tj = np.flatnonzero(~np.isnan(truth_now[:, 0]))
        n, m = tj.size, snaps.size
        # truth at each track's own snapshot time: (m, n, 6)
        if n and m:
            tr_at = TT.at(TK.t_s[snaps])[:, tj, :]
            D = np.linalg.norm(tr_at[..., :3] - TK.state[snaps][:, None, :3], axis=-1).T  # (n, m)
            D = np.where(np.isnan(D), np.inf, D)
        else:
            tr_at = np.zeros((m, n, 6))
            D = np.zeros((n, m))
        terms = gospa(None, None, c, distances=D)
        g[k], gl[k], gm[k], gf[k] = terms.distance_m, terms.localisation_m2, terms.missed_m2, terms.false_m2
        os_[k] = ospa(None, None, c, distances=D)
        nt[k], nk[k] = n, m

        # CLEAR-MOT: keep previous correspondences that are still valid, assign the rest
        col_of_track = {int(i): q for q, i in enumerate(live_tracks)}
        row_of_truth = {int(j): r for r, j in enumerate(tj)}
        matches: list[tuple[int, int]] = []  # (row, col)
        used_r, used_c = set(), set()
        for j, i in prev_match.items():
            r, q = row_of_truth.get(j), col_of_track.get(i)
            if r is not None and q is not None and D[r, q] < thr:
                matches.append((r, q))
                used_r.add(r)
                used_c.add(q)
        free_r = [r for r in range(n) if r not in used_r]
        free_c = [q for q in range(m) if q not in used_c]
        if free_r and free_c:
            sub = D[np.ix_(free_r, free_c)]
            big = thr * 1e3 + 1.0
            rr, cc = linear_sum_assignment(np.where(sub < thr, sub, big))
            for a, b in zip(rr, cc):
                if sub[a, b] < thr:
                    matches.append((free_r[a], free_c[b]))
        new_prev: dict[int, int] = {}
        for r, q in matches:
            j, i = int(tj[r]), int(live_tracks[q])
            if j in last_match and last_match[j] != i:
                idsw += 1
            last_match[j] = i
            new_prev[j] = i
            d = D[r, q]
            motp_sum += d
            sq_sum += d * d
            s = snaps[q]
            vel_sq += float(np.sum((TK.state[s, 3:] - tr_at[q, r, 3:]) ** 2))
            n_match += 1
            first_match.setdefault(TT.ids[j], float(t))
            if record_matches:
                matches_out.append((float(t), TT.ids[j], TK.track_ids[i], float(d), tr_at[q, r, :3].copy()))
            if s not in nees_seen:
                nees_seen.add(s)
                e = TK.state[s] - tr_at[q, r]
                P = TK.covariance[s]
                v6, v3, vv = _nees(e, P)
                if v6 is not None:
                    nees6.append(v6)
                    nees6_trk.append(i)
                    nees6_t.append(float(TK.t_s[s]))
                    nees6_truth.append(j)
                    nees6_pos.append(v3)
                    nees6_vel.append(vv)
                if v3 is not None:
                    nees3.append(v3)
                    nees3_trk.append(i)
        prev_match = new_prev
        nm[k] = len(matches)
        fp[k] = m - len(matches)
        track_time += len(matches) * float(dt_next[k])

    return TrackingScores(
        cutoff_m=c,
        match_threshold_m=thr,
        t_s=times,
        gospa_t=g,
        gospa_loc_t=gl,
        gospa_missed_t=gm,
        gospa_false_t=gf,
        ospa_t=os_,
        n_truth_t=nt,
        n_tracks_t=nk,
        n_matched_t=nm,
        false_tracks_t=fp,
        id_switches=idsw,
        motp_sum_m=motp_sum,
        sq_err_sum_m2=sq_sum,
        n_matches=n_match,
        nees6=np.asarray(nees6, float),
        nees3=np.asarray(nees3, float),
        n_truth_objects=int(np.sum(alive_any)),
        n_track_ids=TK.n_tracks,
        track_time_s=track_time,
        first_match_t=first_match,
        truth_first_t=truth_first,
        vel_sq_err_sum=vel_sq,
        matches=matches_out,
        nees6_track=np.asarray(nees6_trk, int),
        nees3_track=np.asarray(nees3_trk, int),
        nees6_t=np.asarray(nees6_t, float),
        nees6_truth=np.asarray(nees6_truth, int),
        nees6_position=np.asarray(nees6_pos, float),
        nees6_velocity=np.asarray(nees6_vel, float),
    )


def _nees(e: np.ndarray, P: np.ndarray):
    """(6-D NEES, 3-D position NEES, 3-D velocity NEES) via Cholesky; None for a covariance (block)
    that is not positive definite."""
    out = []
    for sl in (slice(0, 6), slice(0, 3), slice(3, 6)):
        try:
            L = np.linalg.cholesky(0.5 * (P[sl, sl] + P[sl, sl].T))
            y = np.linalg.solve(L, e[sl])
            out.append(float(y @ y))
        except np.linalg.LinAlgError:
            out.append(None)
    return out[0], out[1], out[2]
