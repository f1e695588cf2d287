r"""Per-track batch smoothing: a factor graph over every update of a recorded track.

What is estimated: the 6-D ENU state ``[e, n, u, ve, vn, vu]`` (m, m/s) of a
track at every time it was updated (each snapshot time of ``tracks.jsonl``
and each time of a detection it used). What constrains it:

* a weak prior on the first state (the tracker's first snapshot, its
  covariance inflated by ``prior_inflation`` so the detections are not counted
  twice in effect), and the motion model's own prior on it where it has one
  (:func:`first_state_prior`: the stationary climb rate of the default model);
* a motion factor between consecutive states (:func:`factors.motion_rows`:
  exact discrete, by default CV horizontally and an Ornstein–Uhlenbeck climb
  rate, :class:`~.flight_models.VerticalOUVelocity`; any 6-D linear motion model);
* one measurement factor for every detection id the track's snapshots list,
  of every kind (azimuth, az/el, az/el/range, camera pixel, ADS-B position,
  acoustic with the propagation delay), through the tracker's own models, with
  a robust kernel (Huber by default, Cauchy optional) against multipath and
  outlier bearings.

Solved by Levenberg–Marquardt with iteration and wall-clock limits
(:class:`engine.LeastSquaresProblem`); the marginal covariance of every state
comes from GTSAM's ``Marginals``. Output rows are :class:`TrackState` at the
snapshot times, same track id, detections and sensors, with
``extra["smoothed"] = True``.

Bad input never raises: a track with fewer than two usable detections, an id
that is in no detections file, an unknown sensor, a detection its sensor's
model cannot use, or a geometry that leaves the state unobservable (all
bearings parallel) each give a :class:`SmoothingIssue`; the track's filter
rows are then passed through unchanged and the other tracks are smoothed.
"""
from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from droneshield.core.types import Detection, Site, TrackState

from ..measurements import measurement_for
from ..motion import ConstantVelocity
from .engine import KERNELS, LeastSquaresProblem, SolveResult
from .factors import motion_rows
from .flight_models import VerticalOUVelocity
from .gating import DEFAULT_GATE_PROBABILITY

__all__ = [
    "DEFAULT_REASSOCIATE",
    "DEFAULT_TAU_VERTICAL_S",
    "MERGE_TOL_S",
    "SmoothedTrack",
    "SmoothingIssue",
    "SmoothingReport",
    "StepScaledMotion",
    "TrackGraph",
    "add_track_graph",
    "cv_motion",
    "first_state_prior",
    "segment_q_em",
    "smooth_track",
    "smooth_tracks",
]

#: detections closer in time than this share one state variable (s)
MERGE_TOL_S = 1e-6
# s: default segment length of the per-segment process-noise scales (``q_segment_s``); the acceptance
# figures of docs/smoothing.md are measured with it. ``q_segment_s=None`` selects one fixed model per run.
DEFAULT_Q_SEGMENT_S = 4.0
#: smoothing-time re-association of contested scans (:mod:`.reassociation`) is on by default
DEFAULT_REASSOCIATE = True


# s: correlation time of the climb rate of the smoother's default flight model (VerticalOUVelocity)
DEFAULT_TAU_VERTICAL_S = 5.0


def cv_motion():
    """CV with 3 m^2/s^3 horizontally and 0.3 vertically: drones hold altitude far better than heading,
    and height is the axis bearings observe worst (``benchmarks/smoothing.py`` measures the effect).
    The default of the RTS baseline and of the fixed-lag smoother."""
    return ConstantVelocity(3.0, q_vertical_mps2=0.3)


def default_motion():
    """The batch smoother's default flight model: CV 3 m^2/s^3 horizontally; vertically the same
    short-term density 0.3 m^2/s^3 with a climb rate that reverts to level flight with time constant
    :data:`DEFAULT_TAU_VERTICAL_S` (:class:`~.flight_models.VerticalOUVelocity`, docs/smoothing.md)."""
    return VerticalOUVelocity(3.0, q_vertical_mps2=0.3, tau_vertical_s=DEFAULT_TAU_VERTICAL_S)


@dataclass(frozen=True)
class SmoothingIssue:
    """Something the smoother could not use; ``str()`` is one line naming track, detection, sensor."""

    message: str
    track: Any = None
    detection: Any = None
    sensor: str | None = None

    def __str__(self) -> str:
        where = []
        if self.track is not None:
            where.append(f"track {self.track}")
        if self.sensor is not None:
            where.append(f"sensor {self.sensor}")
        if self.detection is not None:
            where.append(f"detection {self.detection!r}")
        return (": ".join([", ".join(where), self.message]) if where else self.message)


@dataclass(frozen=True)
class SmoothedTrack:
    """One track's smoothed rows (or its filter rows when ``smoothed`` is False) and solver outcome."""

    track: Any
    states: list[TrackState]
    smoothed: bool
    solve: SolveResult | None = None
    n_detections: int = 0
    issues: tuple = ()
    q_scale: float | None = None
    q_vertical_scale: float | None = None
    #: the solution at every state time (not only the snapshots): times (K,) s, means (K, 6), marginal
    #: covariances (K, 6, 6), ENU m and m/s; None when not smoothed. Used by smoothing-time re-association.
    state_t: np.ndarray | None = field(default=None, repr=False, compare=False)
    state_x: np.ndarray | None = field(default=None, repr=False, compare=False)
    state_P: np.ndarray | None = field(default=None, repr=False, compare=False)
    #: the motion model of the final graph (per-step scales included), to re-solve the same graph
    final_motion: Any = field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class SmoothingReport:
    """All tracks: rows in input order per track, per-track results, every issue.

    ``reassociation``: what smoothing-time re-association did (:mod:`.reassociation`), or None when it was
    off: ``{"passes", "candidate_scans", "reassigned_detections", "reassigned_scans", "resmoothed_tracks",
    "seconds", "changes": [...]}``.
    """

    tracks: list[TrackState]
    results: dict[Any, SmoothedTrack]
    issues: list[SmoothingIssue] = field(default_factory=list)
    reassociation: dict | None = None
    #: what smoothing-time gating did (:mod:`.gating`), or None when it was off: ``{"gate_probability",
    #: "rejected_detections", "resmoothed_tracks", "rejected": {track: [ids]}, "seconds"}``
    gating: dict | None = None


@dataclass
class TrackGraph:
    """Variables one track added to a :class:`LeastSquaresProblem`.

    ``state_vars`` (K,) variable index of each state time ``t_s`` (K,);
    ``snap_vars`` (S,) the variable of each snapshot (in ``snaps`` order).
    """

    track: Any
    t_s: np.ndarray
    state_vars: np.ndarray
    snaps: list[TrackState]
    snap_vars: np.ndarray
    n_detections: int
    sensors_used: set
    issues: list[SmoothingIssue]


def _spd(P: np.ndarray, floor: float = 1e-6) -> np.ndarray:
    P = 0.5 * (P + P.T)
    w, V = np.linalg.eigh(P)
    return (V * np.maximum(w, floor)) @ V.T


def _detection_index(detections: Iterable[Detection], site: Site | None = None) -> dict[Any, Detection]:
    """Detections by id; with ``site``, ADS-B lat/lon/alt reports get their ENU position (as the tracker does)."""
    if site is None:
        return {d.id: d for d in detections}
    from droneshield.core.frames import with_enu_position

    sensors = site.sensors_by_id()
    return {d.id: with_enu_position(d, site, sensors) for d in detections}


def _initial_states(snaps: Sequence[TrackState], t_s: np.ndarray) -> np.ndarray:
    """Filter state propagated (constant velocity) from the nearest earlier snapshot (or the first)."""
    ts = np.array([s.t for s in snaps])
    X = np.array([s.state for s in snaps])
    j = np.clip(np.searchsorted(ts, t_s, side="right") - 1, 0, len(ts) - 1)
    out = X[j].copy()
    out[:, :3] += (t_s - ts[j])[:, None] * out[:, 3:]
    return out


def add_track_graph(
    problem: LeastSquaresProblem,
    site: Site,
    snaps: Sequence[TrackState],
    det_by_id: Mapping[Any, Detection],
    motion=None,
    kernel: str = "huber",
    prior_inflation: float = 100.0,
    bias_vars: Mapping[str, int] | None = None,
    offset_vars: Mapping[str, int] | None = None,
    q_step_scales: np.ndarray | None = None,
) -> TrackGraph | None:
    """Add one track's states and factors to ``problem``; None (with issues) when nothing can be smoothed.

    ``q_step_scales``: (K - 1, 2) horizontal / vertical process-noise scale of
    every motion step between the K state times (see :class:`StepScaledMotion`);
    K is known from a first build of the same track.

    ``snaps``: the track's rows sorted by time (ENU m, m/s, s). ``bias_vars``
    / ``offset_vars``: sensor id -> shared azimuth-bias (1-D, rad) or position
    offset (3-D, m) variables (calibration); sensors without one use their
    nominal values.
    """
    motion = default_motion() if motion is None else motion
    track = snaps[0].track
    issues: list[SmoothingIssue] = []
    sensors = site.sensors_by_id()
    dets: list[Detection] = []
    seen = set()
    for s in snaps:
        for did in s.detections:
            if did in seen:
                continue
            seen.add(did)
            d = det_by_id.get(did)
            if d is None:
                issues.append(SmoothingIssue("detection id not found in the detections file", track, did))
                continue
            if d.sensor not in sensors:
                issues.append(SmoothingIssue("unknown sensor", track, did, d.sensor))
                continue
            if not np.isfinite(float(d.t)):
                issues.append(SmoothingIssue("detection time is not finite", track, did, d.sensor))
                continue
            dets.append(d)
    if len(dets) < 2:
        issues.append(SmoothingIssue(f"only {len(dets)} usable detection(s): nothing to smooth, filter rows kept", track))
        return TrackGraph(track, np.zeros(0), np.zeros(0, np.int64), list(snaps), np.zeros(0, np.int64), len(dets), set(), issues)

    # state times: every snapshot and every detection, merged within MERGE_TOL_S
    times = np.unique(np.concatenate([[s.t for s in snaps], [float(d.t) for d in dets]]))
    keep = np.concatenate([[True], np.diff(times) > MERGE_TOL_S])
    t_s = times[keep]

    def var_of(t):
        return np.clip(np.searchsorted(t_s, np.asarray(t) + MERGE_TOL_S, side="right") - 1, 0, len(t_s) - 1)

    x0 = _initial_states(snaps, t_s)
    vars_ = problem.add_variables(x0)
    P0 = _spd(snaps[0].covariance_array * prior_inflation)
    problem.add_prior(vars_[var_of([snaps[0].t])], snaps[0].state[None], P0[None])
    own = first_state_prior(motion)
    if own is not None:
        # the motion model's own (stationary) prior on the first state, e.g. the climb rate of
        # VerticalOUVelocity: without it an OU velocity extrapolated back from a diffuse start grows as e^(t/tau)
        H, m, C = own
        Wp = np.linalg.inv(np.linalg.cholesky(C))
        problem.add_linear(vars_[:1], (Wp @ H)[None], (Wp @ m)[None])
    if len(t_s) > 1:
        mo = motion if q_step_scales is None else StepScaledMotion(motion, np.asarray(q_step_scales, float))
        Aa, Ab = motion_rows(mo, np.diff(t_s))
        problem.add_linear(vars_[:-1], Aa, np.zeros((len(t_s) - 1, 6)), vars_[1:], Ab)

    by_sensor: dict[str, list[Detection]] = defaultdict(list)
    for d in dets:
        by_sensor[d.sensor].append(d)
    n_used = 0
    used_sensors = set()
    for sid, group in by_sensor.items():
        sensor = sensors[sid]
        try:
            model, z = measurement_for(sensor, group)
            good = group
        except ValueError:
            # find the offending detections one by one; keep the rest
            good = []
            for d in group:
                try:
                    measurement_for(sensor, [d])
                    good.append(d)
                except ValueError as exc:
                    issues.append(SmoothingIssue(str(exc), track, d.id, sid))
            if not good:
                continue
            model, z = measurement_for(sensor, good)
        tv = vars_[var_of([float(d.t) for d in good])]
        bias = None
        if bias_vars is not None and sid in bias_vars:
            bias = bias_vars[sid]
        offset = None
        if offset_vars is not None and sid in offset_vars:
            offset = offset_vars[sid]
        problem.add_measurements(model, z, tv, kernel=kernel, bias_var=bias, offset_var=offset, tag=(track, sid))
        n_used += len(good)
        used_sensors.add(sid)
    if n_used < 2:
        issues.append(SmoothingIssue(f"only {n_used} usable detection(s): nothing to smooth, filter rows kept", track))
    snap_vars = vars_[var_of([s.t for s in snaps])]
    return TrackGraph(track, t_s, vars_, list(snaps), snap_vars, n_used, used_sensors, issues)


def first_state_prior(motion):
    """The motion model's own prior on a track's first state, ``(H (m, 6), mean (m,), cov (m, m))``, or None.

    A model whose state is stationary on some components (the OU climb rate of
    :class:`~.flight_models.VerticalOUVelocity`) says how those components are
    distributed before any detection: ``H x ~ N(mean, cov)``. It is a property
    of the configured model, so the process-noise scales (:class:`ScaledMotion`,
    :class:`StepScaledMotion`, fitted to the data) do not change it. CV has none.
    """
    base = motion
    while isinstance(base, (ScaledMotion, StepScaledMotion)):
        base = base.motion
    f = getattr(base, "first_state_prior", None)
    return None if f is None else f()


def _first_state_cov(snaps, motion, prior_inflation: float) -> np.ndarray:
    """Covariance (6, 6) of all priors on the first state: the inflated first row and the model's own."""
    P0 = _spd(snaps[0].covariance_array * prior_inflation)
    own = first_state_prior(motion)
    if own is None:
        return P0
    H, _, C = own
    info = np.linalg.inv(P0) + H.T @ np.linalg.solve(C, H)
    return _spd(np.linalg.inv(0.5 * (info + info.T)))


def _rows(graph: TrackGraph, X: np.ndarray, P: np.ndarray, var_pos: Mapping[int, int]) -> list[TrackState]:
    out = []
    for s, v in zip(graph.snaps, graph.snap_vars):
        i = var_pos[int(v)]
        extra = dict(s.extra)
        extra["smoothed"] = True
        out.append(replace(
            s,
            position=tuple(float(a) for a in X[i, :3]),
            velocity=tuple(float(a) for a in X[i, 3:6]),
            covariance=tuple(tuple(float(a) for a in row) for row in _spd(P[i], 1e-12)),
            extra=extra,
        ))
    return out


@dataclass(frozen=True)
class ScaledMotion:
    """A motion model with its process noise scaled (same F).

    ``Q' = scale * Q``; with ``vertical_scale`` the up axis (state components
    2 and 5, ENU) is scaled by ``vertical_scale`` instead: ``Q' = S Q S`` with
    ``S = diag(sqrt(s_h), sqrt(s_h), sqrt(s_v), sqrt(s_h), sqrt(s_h), sqrt(s_v))``
    (for CV that is exactly the white-noise acceleration density of each axis
    times its scale).
    """

    motion: Any
    scale: float
    vertical_scale: float | None = None

    @property
    def state_dim(self) -> int:
        return self.motion.state_dim

    @property
    def name(self) -> str:
        base = f"{getattr(self.motion, 'name', 'motion')}*{self.scale:g}"
        return base if self.vertical_scale is None else f"{base}/v*{self.vertical_scale:g}"

    def transition(self, dt_s):
        return self.motion.transition(dt_s)

    def process_noise(self, dt_s):
        Q = np.asarray(self.motion.process_noise(dt_s), dtype=float)
        if self.vertical_scale is None:
            return self.scale * Q
        s = np.full(Q.shape[-1], np.sqrt(self.scale))
        s[[2, 5]] = np.sqrt(self.vertical_scale)
        return Q * s[:, None] * s[None, :]


@dataclass(frozen=True)
class StepScaledMotion:
    """A motion model whose process noise of step ``k`` is scaled per axis group: ``Q_k' = S_k Q_k S_k``.

    ``scales`` (n, 2): horizontal and vertical scale of each of the n steps,
    in the order of the ``dt_s`` array later passed to :meth:`process_noise`
    (``S_k = diag(sqrt(h), sqrt(h), sqrt(v), sqrt(h), sqrt(h), sqrt(v))``, ENU).
    """

    motion: Any
    scales: np.ndarray

    @property
    def state_dim(self) -> int:
        return self.motion.state_dim

    def transition(self, dt_s):
        return self.motion.transition(dt_s)

    def process_noise(self, dt_s):
        Q = np.asarray(self.motion.process_noise(dt_s), dtype=float)
        sc = np.sqrt(np.asarray(self.scales, dtype=float))
        if sc.shape[0] != Q.shape[0]:
            raise ValueError(f"{sc.shape[0]} step scales for {Q.shape[0]} steps")
        s = sc[:, [0, 0, 1, 0, 0, 1]]
        return Q * s[:, :, None] * s[:, None, :]


#: whitened motion-residual components of each axis group (W = chol(Q)^-1 keeps the axes apart for CV)
_H_COMPONENTS, _V_COMPONENTS = [0, 1, 3, 4], [2, 5]


def _disturbance_shares(Y, F, Q, P0, Wbar, lam_comp):
    r"""Share of each base-whitened process-noise component that the data determine, per step.

    The linearised system at the solution (measurement information ``Y``
    (K, 6, 6) per state, motion ``F``, ``Q`` (K-1, 6, 6) of the current
    scales, prior covariance ``P0`` on the first state) is run through a
    covariance-form RTS pass; the posterior variance of the disturbance
    :math:`w_k = x_{k+1} - F_k x_k` is then (the RTS argument: given
    :math:`x_{k+1}` and the past, :math:`w_k` is independent of the future)

    .. math::
        \operatorname{Var}(w_k \mid z) = Q_k - Q_k M_k (P_{k+1|k} - P_{k+1|N}) M_k Q_k,
        \qquad M_k = P_{k+1|k}^{-1},

    computed without subtracting two nearly equal joint covariances (which
    10 ms steps would make meaningless). Returned: :math:`g_{k,c} = 1 -
    \operatorname{Var}(\bar r_{k,c} \mid z) / \lambda_{k,c}` with
    :math:`\bar r = \bar W w` the base-whitened disturbance (K-1, 6).
    """
    K = Y.shape[0]
    Pf = np.empty((K, 6, 6))
    Pp = np.empty((K, 6, 6))
    P = np.linalg.inv(np.linalg.inv(P0) + Y[0])
    Pf[0] = Pp[0] = P
    for k in range(K - 1):
        pp = F[k] @ Pf[k] @ F[k].T + Q[k]
        pp = 0.5 * (pp + pp.T)
        Pp[k + 1] = pp
        info = np.linalg.inv(pp) + Y[k + 1]
        pf = np.linalg.inv(0.5 * (info + info.T))
        Pf[k + 1] = 0.5 * (pf + pf.T)
    PN = Pf.copy()
    M = np.linalg.inv(Pp[1:])  # (K-1, 6, 6)
    for k in range(K - 2, -1, -1):
        G = Pf[k] @ F[k].T @ M[k]
        PN[k] = Pf[k] + G @ (PN[k + 1] - Pp[k + 1]) @ G.T
    B = Wbar @ Q @ M  # (K-1, 6, 6)
    D = np.einsum("nij,njk,nlk->nil", B, Pp[1:] - PN[1:], B)
    return np.einsum("nii->ni", D) / lam_comp


def segment_q_em(
    site: Site,
    snaps: Sequence[TrackState],
    det_by_id: Mapping[Any, Detection],
    motion,
    kernel: str,
    prior_inflation: float,
    segment_s: float,
    max_iterations: int,
    time_limit_s: float,
    em_iterations: int = 12,
    tol: float = 0.05,
    prior_weight: float = 2.0,
    min_dt_s: float = 1e-3,
    warm: tuple | None = None,
):
    r"""Per-segment process-noise scales of maximum marginal likelihood (type-II ML, fixed-point iteration).

    The track is cut into segments of ``segment_s`` seconds; in segment
    :math:`s` every step's process noise is :math:`\lambda_{h,s}` (east,
    north) and :math:`\lambda_{v,s}` (up) times the motion model's. With the
    base whitening :math:`\bar W_k` (``chol(Q_k)^-1``, which keeps the axes
    apart for CV), the residual :math:`\bar r_k = \bar W_k (x_{k+1} - F x_k)`
    at the solution and :math:`g_{k,c}` the share of component ``c`` the data
    determine (:func:`_disturbance_shares`), the stationarity condition of
    the marginal likelihood gives MacKay's fixed point

    .. math::
        \lambda_{h,s} = \frac{\nu_0 + \sum_{k \in s} \sum_{c \in h} \bar r_{k,c}^2}
                              {\nu_0 + \sum_{k \in s} \sum_{c \in h} g_{k,c}}

    (likewise up): the maximum of the marginal likelihood times a weak
    conjugate (inverse-gamma) prior worth ``prior_weight`` = :math:`\nu_0`
    effective components centred on the configured motion model
    (:math:`\lambda = 1`), so that a segment the data hardly see keeps the
    configured model instead of collapsing to zero process noise (which the
    unregularised fixed point does on a straight, poorly observed flight:
    measured on the passive-only scenario). Steps shorter than
    ``min_dt_s`` (simultaneous detections) are left out of the sums.
    ``warm``: ``(scales (K-1, 2), x (K*6,))`` of an earlier run on the same
    state times (re-smoothing after re-association): the iteration starts
    from those scales and that solution instead of scale 1 and the rows.

    Returns ``(problem, graph, result, scales (K-1, 2), iterations)`` or None
    when the track cannot be smoothed this way.
    """
    start = time.perf_counter()
    problem = LeastSquaresProblem()
    graph = add_track_graph(problem, site, snaps, det_by_id, motion, kernel, prior_inflation)
    if graph.n_detections < 2 or len(graph.t_s) < 3:
        return None
    lam = np.ones((len(graph.t_s) - 1, 2))
    x_start = None
    if warm is not None and np.shape(warm[0]) == lam.shape and np.size(warm[1]) == problem.flat_initial().size:
        lam = np.asarray(warm[0], float).copy()
        x_start = np.asarray(warm[1], float).ravel()
        problem = LeastSquaresProblem()
        graph = add_track_graph(problem, site, snaps, det_by_id, motion, kernel, prior_inflation, q_step_scales=lam)
    result = problem.solve(x0=x_start, max_iterations=max_iterations, time_limit_s=time_limit_s)
    dt = np.diff(graph.t_s)
    Aa, Ab = motion_rows(motion, dt)
    Wbar = Ab
    F = np.asarray(motion.transition(dt), dtype=float)[:, :6, :6]
    Qbar = np.asarray(motion.process_noise(dt), dtype=float)[:, :6, :6]
    P0 = _first_state_cov(snaps, motion, prior_inflation)
    seg = np.floor((graph.t_s[:-1] - graph.t_s[0]) / float(segment_s)).astype(np.int64)
    use = (dt >= min_dt_s).astype(float)
    n_seg = int(seg.max()) + 1
    it = 0
    for it in range(1, em_iterations + 1):
        if time.perf_counter() - start > time_limit_s or result.stop == "time_limit":
            break
        X = problem.value(result.x, graph.state_vars)
        r = np.einsum("nij,nj->ni", Aa, X[:-1]) + np.einsum("nij,nj->ni", Ab, X[1:])
        lam_comp = lam[:, [0, 0, 1, 0, 0, 1]]
        s6 = np.sqrt(lam_comp)
        Q = Qbar * s6[:, :, None] * s6[:, None, :]
        Y = problem.state_information(result.x, graph.state_vars)
        g = _disturbance_shares(Y, F, Q, P0, Wbar, lam_comp)
        new = np.empty_like(lam)
        for col, comps in ((0, _H_COMPONENTS), (1, _V_COMPONENTS)):
            rr = use * (r[:, comps] ** 2).sum(axis=1)
            gg = use * np.clip(g[:, comps], 0.0, 1.0).sum(axis=1)
            sr, sg = np.bincount(seg, weights=rr, minlength=n_seg), np.bincount(seg, weights=gg, minlength=n_seg)
            new[:, col] = ((prior_weight + sr) / (prior_weight + sg))[seg]
        new = np.clip(new, 1e-3, 1e3)
        change = float(np.max(np.abs(np.log(new / lam))))
        lam = new
        problem = LeastSquaresProblem()
        graph = add_track_graph(problem, site, snaps, det_by_id, motion, kernel, prior_inflation, q_step_scales=lam)
        left = max(time_limit_s - (time.perf_counter() - start), 1e-9)
        result = problem.solve(x0=result.x, max_iterations=max_iterations, time_limit_s=left)
        if change < np.log1p(tol):
            break
    return problem, graph, result, lam, it


def log_evidence(problem: LeastSquaresProblem, x: np.ndarray, graph: TrackGraph, motion, prior_cov) -> float:
    r"""Laplace approximation of :math:`\log p(z \mid \text{motion model})` at the optimum ``x`` (up to a constant).

    .. math::
        \log p(z) \approx -c(x^*) + \log\lvert\det W_{prior}\rvert - \log\lvert\det R_{post}\rvert

    :math:`c` the (robust) cost, :math:`W_{prior}` the square-root information of
    the prior and motion factors (block triangular: :math:`\det W_0 \prod \det W_k`),
    :math:`R_{post}` the QR factor of the linearised system at ``x`` (GTSAM
    sequential elimination). Terms that do not depend on the motion model
    (measurement normalisers) are dropped, so values compare models of one track.
    """
    import gtsam

    bn = problem.linearise(x).eliminateSequential(function=gtsam.EliminateQR)
    ld_post = sum(float(np.sum(np.log(np.abs(np.diag(bn.at(i).R()))))) for i in range(bn.size()))
    Q = np.asarray(motion.process_noise(np.diff(graph.t_s)), dtype=float)[:, :6, :6] if len(graph.t_s) > 1 else None
    ld_prior = -0.5 * float(np.linalg.slogdet(prior_cov)[1])
    own = first_state_prior(motion)
    if own is not None:  # the normaliser of the model's own first-state prior factor
        ld_prior -= 0.5 * float(np.linalg.slogdet(own[2])[1])
    if Q is not None:
        ld_prior -= 0.5 * float(np.sum(np.linalg.slogdet(Q + np.eye(6)[None] * 1e-12)[1]))
    return -problem.cost(x) + ld_prior - ld_post


def smooth_track(
    site: Site,
    snaps: Sequence[TrackState],
    det_by_id: Mapping[Any, Detection],
    motion=None,
    kernel: str = "huber",
    max_iterations: int = 30,
    time_limit_s: float = 30.0,
    prior_inflation: float = 100.0,
    q_scales: Sequence[float] | None = None,
    q_vertical_scales: Sequence[float] | None = None,
    q_segment_s: float | None = DEFAULT_Q_SEGMENT_S,
) -> SmoothedTrack:
    """Smooth one track (its rows, any order) against the detections it used; never raises on bad data.

    ``q_scales``: try the motion model with its process noise scaled by each
    factor and keep the one of highest Laplace evidence (:func:`log_evidence`):
    an empirical-Bayes choice of the track's manoeuvrability (costs one solve
    per scale). ``q_vertical_scales``: scale the up axis separately (a drone
    that climbs and descends needs a vertical density of its own, one that
    cruises level almost none): coordinate ascent on the evidence — the
    horizontal scale (``q_scales``, default 1 only) with the vertical one at 1,
    then the vertical scale, then the horizontal again. The chosen scales are
    in each row's ``extra["q_scale"]`` (and ``extra["q_vertical_scale"]``).

    ``q_segment_s`` (the default, :data:`DEFAULT_Q_SEGMENT_S` = 4 s): let the
    process noise vary along the track — horizontal and vertical scales per
    segment of this many seconds, by regularised marginal likelihood
    (:func:`segment_q_em`); each row's ``extra["q_segment_scales"]`` is the
    ``[horizontal, vertical]`` scale of the step that ends at it.
    ``q_segment_s=None``: one fixed model (``motion`` as given, or scaled per
    track by ``q_scales`` / ``q_vertical_scales``, which need ``None`` here).
    """
    if kernel not in KERNELS:
        raise ValueError(f"unknown robust kernel {kernel!r}; known: {sorted(KERNELS)}")
    if q_segment_s is not None:
        if not (float(q_segment_s) > 0):
            raise ValueError(f"q_segment_s must be > 0 s or None (one fixed model), got {q_segment_s!r}")
        if q_scales or q_vertical_scales:
            raise ValueError("q_scales / q_vertical_scales choose one scale per track: pass q_segment_s=None "
                             "(the default is per-segment scales)")
    snaps = sorted(snaps, key=lambda s: s.t)
    track = snaps[0].track
    motion = default_motion() if motion is None else motion
    if q_segment_s is not None:
        return _smooth_track_segments(site, snaps, det_by_id, motion, kernel, max_iterations, time_limit_s,
                                      prior_inflation, float(q_segment_s))
    adaptive = bool(q_scales) or bool(q_vertical_scales)
    h_grid = [float(a) for a in (q_scales or [1.0])]
    v_grid = [float(a) for a in q_vertical_scales] if q_vertical_scales else None
    tried: dict[tuple, tuple] = {}
    best = None
    start = time.perf_counter()
    prior_cov = _spd(snaps[0].covariance_array * prior_inflation)

    def attempt(h, v):
        """Solve with scales (h, v) (cached); returns the entry or None when the track cannot be smoothed."""
        nonlocal best
        if (h, v) in tried:
            return tried[(h, v)]
        if not adaptive:
            m = motion
        else:
            m = ScaledMotion(motion, h) if v is None else ScaledMotion(motion, h, v)
        problem = LeastSquaresProblem()
        graph = add_track_graph(problem, site, snaps, det_by_id, m, kernel, prior_inflation)
        if graph.n_detections < 2:
            return None
        left = max(time_limit_s - (time.perf_counter() - start), 1e-9)
        # warm start from the best solution so far (same graph layout, only Q differs)
        x0 = best[4].x if best is not None else None
        result = problem.solve(x0=x0, max_iterations=max_iterations, time_limit_s=left)
        ev = 0.0
        if adaptive:
            try:
                ev = log_evidence(problem, result.x, graph, m, prior_cov)
            except (RuntimeError, ValueError):
                ev = -np.inf
            if not np.isfinite(ev):
                ev = -np.inf
        entry = (ev, (h, v), problem, graph, result)
        tried[(h, v)] = entry
        if best is None or ev > best[0]:
            best = entry
        return entry

    def sweep(pairs):
        for h, v in pairs:
            e = attempt(h, v)
            if e is None:
                return False
            if e[4].stop == "time_limit":
                return False
        return True

    if not adaptive:
        if attempt(None, None) is None:
            graph = add_track_graph(LeastSquaresProblem(), site, snaps, det_by_id, motion, kernel, prior_inflation)
            return SmoothedTrack(track, list(snaps), False, None, graph.n_detections, tuple(graph.issues))
    else:
        v0 = None if v_grid is None else 1.0
        ok = sweep([(h, v0) for h in h_grid])
        if best is None:
            graph = add_track_graph(LeastSquaresProblem(), site, snaps, det_by_id, motion, kernel, prior_inflation)
            return SmoothedTrack(track, list(snaps), False, None, graph.n_detections, tuple(graph.issues))
        if ok and v_grid is not None:
            ok = sweep([(best[1][0], v) for v in v_grid])
            if ok and len(h_grid) > 1:
                sweep([(h, best[1][1]) for h in h_grid])
    _, (scale, vscale), problem, graph, result = best
    rows, issues, sol = _finish(track, problem, graph, result, time_limit_s, snaps)
    if rows is None:
        return SmoothedTrack(track, list(snaps), False, result, graph.n_detections, tuple(issues))
    if scale is not None:
        add = {"q_scale": float(scale)}
        if vscale is not None:
            add["q_vertical_scale"] = float(vscale)
        rows = [replace(r, extra={**r.extra, **add}) for r in rows]
    final = motion if scale is None else (ScaledMotion(motion, scale) if vscale is None
                                          else ScaledMotion(motion, scale, vscale))
    return SmoothedTrack(track, rows, True, result, graph.n_detections, tuple(issues), q_scale=scale,
                         q_vertical_scale=vscale, final_motion=final, **sol)


def _finish(track, problem, graph, result, time_limit_s, snaps):
    """Marginals and rows of a solved track graph (or the filter rows with an issue)."""
    issues = list(graph.issues)
    if result.stop == "time_limit":
        issues.append(SmoothingIssue(f"time limit {time_limit_s:g} s reached after {result.iterations} iterations; "
                                     "best estimate so far kept", track))
    try:
        P = problem.marginals(result.x, graph.state_vars)
        ok = np.all(np.isfinite(P)) and np.all(np.linalg.eigvalsh(0.5 * (P + np.swapaxes(P, 1, 2))) > 0)
        if not ok:
            raise ValueError("marginal covariances are not positive definite")
    except ValueError as exc:
        issues.append(SmoothingIssue(f"degenerate geometry ({exc}): filter rows kept", track))
        return None, issues, {}
    X = problem.value(result.x, graph.state_vars)
    var_pos = {int(v): i for i, v in enumerate(graph.state_vars)}
    return _rows(graph, X, P, var_pos), issues, {"state_t": np.asarray(graph.t_s, float), "state_x": X,
                                                 "state_P": P}


def _smooth_track_segments(site, snaps, det_by_id, motion, kernel, max_iterations, time_limit_s, prior_inflation,
                           segment_s, warm=None):
    track = snaps[0].track
    try:
        out = segment_q_em(site, snaps, det_by_id, motion, kernel, prior_inflation, segment_s, max_iterations,
                           time_limit_s, warm=warm)
    except ValueError as exc:
        graph = add_track_graph(LeastSquaresProblem(), site, snaps, det_by_id, motion, kernel, prior_inflation)
        issues = list(graph.issues) + [SmoothingIssue(f"degenerate geometry ({exc}): filter rows kept", track)]
        return SmoothedTrack(track, list(snaps), False, None, graph.n_detections, tuple(issues))
    if out is None:
        # too little to adapt: the plain smoother (which reports why, or smooths a two-state track)
        return smooth_track(site, snaps, det_by_id, motion, kernel, max_iterations, time_limit_s, prior_inflation,
                            q_segment_s=None)
    problem, graph, result, lam, _its = out
    rows, issues, sol = _finish(track, problem, graph, result, time_limit_s, snaps)
    if rows is None:
        return SmoothedTrack(track, list(snaps), False, result, graph.n_detections, tuple(issues))
    step = np.clip(np.searchsorted(graph.t_s, [r.t for r in rows], side="right") - 2, 0, len(lam) - 1)
    rows = [replace(r, extra={**r.extra, "q_segment_scales": [float(lam[k, 0]), float(lam[k, 1])]})
            for r, k in zip(rows, step)]
    return SmoothedTrack(track, rows, True, result, graph.n_detections, tuple(issues),
                         final_motion=StepScaledMotion(motion, lam), **sol)


def smooth_tracks(
    site: Site,
    detections: Iterable[Detection],
    tracks: Iterable[TrackState],
    motion=None,
    kernel: str = "huber",
    max_iterations: int = 30,
    time_limit_s: float = 30.0,
    total_time_limit_s: float | None = None,
    prior_inflation: float = 100.0,
    q_scales: Sequence[float] | None = None,
    q_vertical_scales: Sequence[float] | None = None,
    q_segment_s: float | None = DEFAULT_Q_SEGMENT_S,
    reassociate: bool = DEFAULT_REASSOCIATE,
    reassociation_margin: float | None = None,
    reassociation_passes: int = 4,
    gate_probability: float | None = DEFAULT_GATE_PROBABILITY,
) -> SmoothingReport:
    """Smooth every track of a ``tracks.jsonl`` recording (ENU m, m/s, s).

    The process noise is per segment of ``q_segment_s`` seconds by default
    (4 s, see :func:`smooth_track`); ``q_segment_s=None`` uses one fixed model.

    ``reassociate`` (default on, :data:`DEFAULT_REASSOCIATE`): after smoothing
    every track, re-solve the scans whose detections several smoothed tracks
    use against the smoothed (leave-one-out) states, accept a re-assignment of
    a run of scans when the tracks' evidence rises by at least
    ``reassociation_margin`` (natural log; default
    :data:`reassociation.DEFAULT_MARGIN` = ln 19), re-smooth the tracks that
    changed, and repeat (at most ``reassociation_passes`` passes) until nothing
    changes (:mod:`.reassociation`). Changed rows list the detection ids they
    now use and ``extra["reassociated"]`` the ``[filter id, smoothed id]``
    pairs; ``SmoothingReport.reassociation`` counts what was done.

    ``gate_probability`` (default 0.999, the tracker's association gate; None: off): after
    re-association, drop every detection whose leave-one-out normalised innovation
    against its own smoothed track is outside that chi-square gate and re-smooth the tracks that lost one
    (:mod:`.gating`); the row's ``extra["gated_out"]`` lists them, ``SmoothingReport.gating`` counts them.

    Rows with status ``deleted`` are passed through. Output keeps the input
    row order. ``total_time_limit_s`` bounds the whole run: tracks left when
    it is spent keep their filter rows (with an issue each).
    """
    det_by_id = _detection_index(detections, site)
    rows = list(tracks)
    per_track: dict[Any, list[int]] = defaultdict(list)
    for i, r in enumerate(rows):
        if r.status != "deleted":
            per_track[r.track].append(i)
    out = list(rows)
    results: dict[Any, SmoothedTrack] = {}
    issues: list[SmoothingIssue] = []
    start = time.perf_counter()
    for track, idx in per_track.items():
        if total_time_limit_s is not None and time.perf_counter() - start > total_time_limit_s:
            issues.append(SmoothingIssue(f"total time limit {total_time_limit_s:g} s spent: filter rows kept", track))
            continue
        order = sorted(idx, key=lambda i: rows[i].t)
        res = smooth_track(site, [rows[i] for i in order], det_by_id, motion, kernel, max_iterations,
                           time_limit_s, prior_inflation, q_scales, q_vertical_scales, q_segment_s)
        results[track] = res
        issues.extend(res.issues)
        for i, s in zip(order, res.states):
            out[i] = s
    stats = None
    cur_rows: dict = {}
    if reassociate:
        from .reassociation import DEFAULT_MARGIN, reassociation_pass

        margin = DEFAULT_MARGIN if reassociation_margin is None else float(reassociation_margin)
        t_re = time.perf_counter()
        orders = {track: sorted(idx, key=lambda i: rows[i].t) for track, idx in per_track.items() if track in results}
        rows_by_track = {track: [rows[i] for i in o] for track, o in orders.items()}
        stats = {"passes": 0, "margin": margin, "contested_scans": 0, "proposals": 0, "runs": 0, "runs_tested": 0,
                 "runs_accepted": 0, "reassigned_detections": 0, "reassigned_scans": 0, "resmoothed_tracks": [],
                 "changes": []}
        scans_changed = set()
        only = None
        for _ in range(int(reassociation_passes)):
            if total_time_limit_s is not None and time.perf_counter() - start > total_time_limit_s:
                stats["stopped"] = f"total time limit {total_time_limit_s:g} s spent"
                break
            if sum(1 for r in results.values() if r.smoothed) < 2:
                break  # nothing two tracks could share
            new_rows, changes, st = reassociation_pass(site, det_by_id, rows_by_track, results, kernel,
                                                       prior_inflation, margin, time_limit_s=time_limit_s,
                                                       only_tracks=only)
            stats["passes"] += 1
            if stats["passes"] == 1:
                stats["contested_scans"] = st["contested_scans"]
            for k in ("proposals", "runs", "runs_tested", "runs_accepted"):
                stats[k] += st[k]
            if not new_rows:
                break
            stats["reassigned_detections"] += len(changes)
            stats["changes"].extend(c.to_dict() for c in changes)
            scans_changed.update((c.sensor, c.t) for c in changes)
            only = set(new_rows)
            for track, trows in new_rows.items():
                rows_by_track[track] = trows
                prev = results[track]
                if q_segment_s is not None and isinstance(prev.final_motion, StepScaledMotion):
                    # warm: from the first smoothing's segment scales and solution (same state times)
                    res = _smooth_track_segments(site, sorted(trows, key=lambda r: r.t), det_by_id,
                                                 default_motion() if motion is None else motion, kernel,
                                                 max_iterations, time_limit_s, prior_inflation, float(q_segment_s),
                                                 warm=(prev.final_motion.scales, prev.state_x))
                else:
                    res = smooth_track(site, trows, det_by_id, motion, kernel, max_iterations, time_limit_s,
                                       prior_inflation, q_scales, q_vertical_scales, q_segment_s)
                if not res.smoothed:
                    # keep the tracker's association for a track that cannot be smoothed with the new one
                    issues.append(SmoothingIssue("not smoothed after re-association: its first smoothing kept",
                                                 track))
                    rows_by_track[track] = [rows[i] for i in orders[track]]
                    continue
                results[track] = res
                if track not in stats["resmoothed_tracks"]:
                    stats["resmoothed_tracks"].append(track)
                for i, s in zip(orders[track], res.states):
                    out[i] = s
        stats["reassigned_scans"] = len(scans_changed)
        stats["seconds"] = time.perf_counter() - t_re
        cur_rows = rows_by_track
    gating = None
    if gate_probability is not None:
        from .gating import gate_pass

        t_g = time.perf_counter()
        g_orders = {track: sorted(idx, key=lambda i: rows[i].t) for track, idx in per_track.items()
                    if track in results}
        current = {track: [rows[i] for i in o] for track, o in g_orders.items()}
        current.update(cur_rows)  # the re-associated rows
        g_rows, rejected = gate_pass(site, det_by_id, current, results, kernel, float(gate_probability))
        gating = {"gate_probability": float(gate_probability), "rejected_detections": 0, "resmoothed_tracks": [],
                  "rejected": {}}
        for track, trows in g_rows.items():
            prev = results[track]
            if q_segment_s is not None and isinstance(prev.final_motion, StepScaledMotion):
                # warm: from the first smoothing's segment scales and solution (same state times)
                res = _smooth_track_segments(site, trows, det_by_id, default_motion() if motion is None else motion,
                                             kernel, max_iterations, time_limit_s, prior_inflation,
                                             float(q_segment_s), warm=(prev.final_motion.scales, prev.state_x))
            else:
                res = smooth_track(site, trows, det_by_id, motion, kernel, max_iterations, time_limit_s,
                                   prior_inflation, q_scales, q_vertical_scales, q_segment_s)
            if not res.smoothed:
                issues.append(SmoothingIssue("not smoothed after gating: its first smoothing kept", track))
                continue
            results[track] = res
            gating["resmoothed_tracks"].append(track)
            gating["rejected_detections"] += len(rejected[track])
            gating["rejected"][track] = list(rejected[track])
            for i, s_out in zip(g_orders[track], res.states):
                out[i] = s_out
        gating["seconds"] = time.perf_counter() - t_g
    return SmoothingReport(out, results, issues, stats, gating)
