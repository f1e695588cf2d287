"""Track initiation: triangulation of passive bearings, ghost rejection,
range-parameterised and single-point initiation.

Frame and units: ENU metres about the site origin; angles in radians inside
the kernels (azimuth a compass bearing, clockwise from north); times in s.

How a new track starts, by what sees it:

* **Radar** (az/el/range) and **ADS-B** (position): one detection gives a
  position with a covariance (the Jacobian of the polar-to-ENU map for radar);
  the velocity prior is wide (``velocity_sigma_mps`` per horizontal axis,
  ``velocity_sigma_vertical_mps`` vertically: drones climb and descend at a
  few m/s).
* **Passive bearings** (RF azimuth-only, acoustic az/el, camera bbox centre):
  unassociated bearings wait up to ``window_s`` for partners from other
  sensors. When a scan brings new ones:

  1. every new bearing is intersected with every waiting bearing of another
     sensor in the horizontal plane (two azimuth lines meet in one point;
     the height comes from elevations when present, else from a prior);
  2. each candidate point is tested against the nearest bearing of every
     other sensor that covers it (chi-square on the angle residual, with the
     time misalignment of asynchronous sensors and the acoustic propagation
     delay allowed for as extra angle variance), and scored by the
     log-likelihood ratio of "target" against "clutter", a covering sensor
     without a matching bearing counting :math:`\\ln(1 - P_D)` — so a ghost
     intersection of two sensors' lines is penalised by the third;
  3. candidates supported by at least ``min_sensors`` distinct sensors (or by
     all sensors covering the point when fewer) are chosen greedily in order
     of score, each bearing used at most once: an approximate S-D assignment;
  4. each chosen tuple is refined by Gauss–Newton on the real measurement
     models (:func:`droneshield.tracking.measurements.measurement_for`, so the
     acoustic emission-time geometry is exact) over a 6-D state at the newest
     bearing's time, with a velocity prior (and a height prior when no
     sensor measures elevation); the covariance is the inverse of the
     Gauss–Newton information, and a final chi-square test on the residuals
     rejects inconsistent tuples.

* **One passive sensor only**: a bearing direction that stays unexplained
  for ``rp_delay_s`` starts a *range-parameterised* group: ``rp_hypotheses``
  tracks along the ray at geometrically spaced ranges (Peach's RP-EKF), each
  with an along-ray sigma covering the gap to its neighbours. The tracker
  updates every member with the sensor's bearings, prunes members whose
  score falls ``rp_prune_llr`` below the group's best once other sensors
  see the target, merges members whose posteriors overlap (``rp_merge_overlap``:
  they are one component of the group's mixture), and releases the last member
  as an ordinary track.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from droneshield.core.types import Detection, Sensor, Site
from scipy.stats import chi2

from .config import DEFAULT_INIT, register
from .measurements import range_beyond_sensor

__all__ = [
    "PASSIVE_TYPES",
    "AutoInitiator",
    "Initiator",
    "NewTrack",
    "bearing_of",
    "single_point",
    "triangulate",
    "triangulate_batch",
    "single_points",
]

PASSIVE_TYPES = ("rf", "acoustic", "camera")
_TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class NewTrack:
    """A proposed track: ENU state ``x`` (6,) [e, n, u, ve, vn, vu] (m, m/s) at time ``t`` (s)
    with covariance ``P`` (6, 6); the detections that started it; ``group`` >= 0 marks
    the members of one range-parameterised group."""

    t: float
    x: np.ndarray
    P: np.ndarray
    detections: tuple[Detection, ...]
    group: int = -1

    @property
    def sensors(self) -> tuple[str, ...]:
        return tuple(sorted({d.sensor for d in self.detections}))


class Initiator(Protocol):
    """Proposes new tracks from the detections no track took.

    ``propose`` is called once per scan, in time order, with that scan's
    unassociated detections (all of one sensor, time ``t_s``); it may keep
    state between calls (e.g. waiting bearings). For out-of-sequence rollback
    the tracker saves and restores that state with ``snapshot()`` /
    ``restore(s)`` when present, else with :func:`copy.deepcopy`.
    """

    def propose(self, t_s: float, detections: Sequence[Detection]) -> list[NewTrack]: ...


# ---------------------------------------------------------------------------
# Geometry kernels
# ---------------------------------------------------------------------------


def bearing_of(sensor: Sensor, det: Detection):
    """(az_rad, el_rad or nan, sigma_az_rad, sigma_el_rad or nan) of a passive detection.

    Camera detections are turned into a line of sight through the bbox centre
    (distortion included); their angular sigma is ``sigma_px / fx``.
    """
    if sensor.type == "camera":
        cam = sensor.camera_model()
        ray = cam.back_project(np.asarray(det.bbox_centre, float))
        az = float(np.arctan2(ray[0], ray[1])) % _TWO_PI
        el = float(np.arcsin(np.clip(ray[2], -1.0, 1.0)))
        sig_px = det.sigma_px if det.sigma_px is not None else (sensor.sigma_px if sensor.sigma_px is not None else 2.0)
        s = float(sig_px) / float(sensor.intrinsics.fx)
        return az, el, s, s
    az = np.radians(float(det.az_deg)) % _TWO_PI
    sa = det.sigma_az_deg if det.sigma_az_deg is not None else sensor.sigma_az_deg
    sa = np.radians(float(sa if sa is not None else 2.0))
    if det.el_deg is None or (not sensor.measures_elevation and det.sigma_el_deg is None):
        return az, np.nan, sa, np.nan
    se = det.sigma_el_deg if det.sigma_el_deg is not None else sensor.sigma_el_deg
    return az, np.radians(float(det.el_deg)), sa, np.radians(float(se if se is not None else 2.0))


def single_point(sensor: Sensor, det: Detection, velocity_sigma_mps: float, origin=None,
                 velocity_sigma_vertical_mps: float | None = None):
    """Position and 6x6 covariance from one radar (az/el/range) or ADS-B detection.

    Radar: :math:`p = s + r\\,[\\sin a\\cos e, \\cos a\\cos e, \\sin e]`, covariance
    :math:`J\\,\\mathrm{diag}(\\sigma_r^2, \\sigma_a^2, \\sigma_e^2)\\,J^T` with
    :math:`J = \\partial p / \\partial(r, a, e)`. ADS-B: the reported ENU position
    (or lat/lon/alt converted about the site origin) with ``sigma_pos_m``.
    Velocity: zero mean, ``velocity_sigma_mps`` per horizontal axis and
    ``velocity_sigma_vertical_mps`` (default the same) on the up axis. Returns (x (6,), P (6, 6)).
    """
    if sensor.type == "radar":
        if det.az_deg is None or det.range_m is None:
            raise TypeError(f"radar detection {det.id!r} needs az_deg and range_m")
        xs, Ps = single_points(sensor, [det], velocity_sigma_mps, origin, velocity_sigma_vertical_mps)
        return xs[0], Ps[0]
    P = np.zeros((6, 6))
    sv = velocity_sigma_mps if velocity_sigma_vertical_mps is None else velocity_sigma_vertical_mps
    P[3:, 3:] = np.diag([velocity_sigma_mps**2, velocity_sigma_mps**2, float(sv) ** 2])
    x = np.zeros(6)
    if sensor.type == "adsb":
        if det.position is not None:
            x[:3] = np.asarray(det.position, float)
        else:
            if origin is None:
                raise ValueError(f"ADS-B detection {det.id!r} has lat/lon but the site has no origin")
            from droneshield.core.frames import GeodeticOrigin, geodetic_to_enu

            x[:3] = geodetic_to_enu(det.lat, det.lon, det.alt_m, GeodeticOrigin(*origin))
        sp = det.sigma_pos_m if det.sigma_pos_m is not None else (sensor.sigma_pos_m or 10.0)
        P[:3, :3] = np.eye(3) * float(sp) ** 2
    else:
        raise ValueError(f"single-point initiation needs a radar or adsb sensor, got {sensor.type!r}")
    return x, P


def single_points(sensor: Sensor, detections: Sequence[Detection], velocity_sigma_mps: float, origin=None,
                  velocity_sigma_vertical_mps: float | None = None):
    """:func:`single_point` of many detections of one sensor: ``x`` (n, 6), ``P`` (n, 6, 6).

    Radar reports are mapped in one vectorised pass (:func:`single_point` of a radar
    report is this with one row); other sensors, or a radar report missing its azimuth
    or range, go through :func:`single_point`, which raises for the first bad one.
    """
    dets = list(detections)
    n = len(dets)
    if sensor.type != "radar" or any(d.az_deg is None or d.range_m is None for d in dets):
        pairs = [single_point(sensor, d, velocity_sigma_mps, origin, velocity_sigma_vertical_mps) for d in dets]
        return np.array([q[0] for q in pairs]).reshape(n, 6), np.array([q[1] for q in pairs]).reshape(n, 6, 6)
    a = np.radians(np.array([float(d.az_deg) for d in dets]))
    e = np.radians(np.array([float(d.el_deg or 0.0) for d in dets]))
    r = np.array([float(d.range_m) for d in dets])
    sr = np.array([float(d.sigma_range_m if d.sigma_range_m is not None else (sensor.sigma_range_m or 5.0)) for d in dets])
    s_a = np.radians([float(d.sigma_az_deg if d.sigma_az_deg is not None else (sensor.sigma_az_deg or 1.0)) for d in dets])
    s_e = np.radians([float(d.sigma_el_deg if d.sigma_el_deg is not None else (sensor.sigma_el_deg or 1.0)) for d in dets])
    sa, ca, se, ce = np.sin(a), np.cos(a), np.sin(e), np.cos(e)
    u = np.stack([sa * ce, ca * ce, se], -1)
    J = np.stack([u, r[:, None] * np.stack([ca * ce, -sa * ce, np.zeros(n)], -1),
                  r[:, None] * np.stack([-sa * se, -ca * se, ce], -1)], -1)  # columns d p / d(r, a, e)
    D = np.stack([sr**2, s_a**2, s_e**2], -1)
    x = np.zeros((n, 6))
    P = np.zeros((n, 6, 6))
    x[:, :3] = sensor.position_array + r[:, None] * u
    P[:, :3, :3] = (J * D[:, None, :]) @ np.swapaxes(J, -1, -2)
    sv = velocity_sigma_mps if velocity_sigma_vertical_mps is None else velocity_sigma_vertical_mps
    P[:, 3:, 3:] = np.diag([velocity_sigma_mps**2, velocity_sigma_mps**2, float(sv) ** 2])
    return x, P


#: candidate tuples refined together by the initiator (see AutoInitiator._triangulate_new)
_REFINE_CHUNK = 32


def triangulate(
    site: Site,
    detections: Sequence[Detection],
    t_ref_s: float,
    x0: np.ndarray | None = None,
    velocity_sigma_mps: float = 20.0,
    height_prior: tuple[float, float] | None = None,
    iterations: int = 10,
    velocity_prior_mps: Sequence[float] | None = None,
    velocity_sigma_vertical_mps: float | None = None,
):
    """Least-squares intersection of lines of sight, by Gauss–Newton on the measurement models.

    Estimates the 6-D ENU state ``x = [p, v]`` at ``t_ref_s`` from detections of
    several sensors (possibly at different times: the state at detection time
    :math:`t_k` is :math:`F(t_k - t_{ref})\\,x`, constant velocity), minimising

    .. math::  \\sum_k r_k^T R_k^{-1} r_k + v^T v / \\sigma_v^2
               \\;[+ (u - u_0)^2/\\sigma_u^2],\\quad r_k = z_k \\ominus h_k(F_k x)

    (angles wrapped). Acoustic detections use the emission-time model of
    :mod:`.measurements`. ``height_prior`` ``(u0_m, sigma_m)`` is added when
    given (azimuth-only sets leave the height unobservable); the velocity
    prior's mean is ``velocity_prior_mps`` (ENU m/s, default zero), its sigma
    ``velocity_sigma_mps`` per horizontal axis and ``velocity_sigma_vertical_mps``
    (default the same) on the up axis.

    Returns ``(x, P, chi2_value, dof)``: the estimate, its covariance (inverse
    Gauss–Newton information, priors included), the cost at the solution
    (measurements and priors) and its degrees of freedom (sum of measurement
    dimensions, plus 3 velocity-prior and 1 height-prior pseudo-measurements,
    minus the 6 state dimensions). Raises ``numpy.linalg.LinAlgError`` where the
    information matrix is singular. :func:`triangulate_batch` solves many tuples at once.
    """
    x, P, cost, dof, ok = triangulate_batch(
        site,
        [detections],
        t_ref_s,
        x0=None if x0 is None else np.asarray(x0, float)[None],
        velocity_sigma_mps=velocity_sigma_mps,
        height_prior=[height_prior],
        iterations=iterations,
        velocity_prior_mps=velocity_prior_mps,
        velocity_sigma_vertical_mps=velocity_sigma_vertical_mps,
    )
    if not ok[0]:
        raise np.linalg.LinAlgError("triangulate: singular information matrix")
    return x[0], P[0], float(cost[0]), int(dof[0])


def _pair_chi2_within_ranges(sa, az_a, sig_a, maxr_a, sb, az_b, sig_b, maxr_b, motion_a_m, motion_b_m,
                             n_grid: int = 64) -> np.ndarray:
    """Smallest chi-square (1 dof) of two azimuths at a point inside both sensors' ranges.

    For k pairs: sensor positions ``sa``, ``sb`` (k, 2) ENU m, azimuths (rad, clockwise from
    north), their sigmas (rad), ranges (m), and the target motion allowance across each line
    (m, ``max_speed_mps`` times the report's time offset). Stations ``p(r) = sa + r u_a`` on
    a's ray, ``r`` on a grid up to ``maxr_a``, with ``|p - sb| <= maxr_b`` and ``p`` ahead of
    ``sb`` along b's line; at each, the two lines' separation ``d`` (p's distance from b's
    line) against the summed variances of the two lines there,
    ``chi2 = d^2 / ((sig_a r)^2 + m_a^2 + (sig_b |p - sb|)^2 + m_b^2)``, the chi-square of the
    best point between the lines at that station. ``inf`` where no station is inside both ranges.
    """
    maxr_a = np.asarray(maxr_a, float)
    frac = np.linspace(0.0, 1.0, max(int(n_grid), 2))[None, :]
    r = 1.0 + frac * np.maximum(maxr_a - 1.0, 0.0)[:, None]  # (k, g)
    ua = np.stack([np.sin(az_a), np.cos(az_a)], -1)
    ub = np.stack([np.sin(az_b), np.cos(az_b)], -1)
    # ... and the stations where the minimum may lie between grid points: the lines'
    # intersection (where d, linear in r, is zero) and the two where a's ray crosses the
    # circle of b's range (the end of the feasible stretch nearest the intersection).
    o = sa - sb
    cross_ab = ua[:, 0] * ub[:, 1] - ua[:, 1] * ub[:, 0]
    d0 = o[:, 0] * ub[:, 1] - o[:, 1] * ub[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        r_int = np.where(cross_ab != 0.0, -d0 / cross_ab, 1.0)
    half = np.einsum("ki,ki->k", ua, o)
    disc = half * half - (np.einsum("ki,ki->k", o, o) - np.asarray(maxr_b, float) ** 2)
    root = np.sqrt(np.maximum(disc, 0.0))
    extra = np.stack([r_int, -half - root, -half + root], -1)
    r = np.concatenate([r, np.clip(np.nan_to_num(extra, nan=1.0, posinf=1.0, neginf=1.0), 1.0, np.maximum(maxr_a, 1.0)[:, None])], 1)
    rel = sa[:, None, :] + r[:, :, None] * ua[:, None, :] - sb[:, None, :]  # p - sb, (k, g, 2)
    along = np.einsum("kgi,ki->kg", rel, ub)
    d = rel[..., 0] * ub[:, None, 1] - rel[..., 1] * ub[:, None, 0]
    rb = np.hypot(rel[..., 0], rel[..., 1])
    var = ((np.asarray(sig_a)[:, None] * r) ** 2 + np.asarray(motion_a_m)[:, None] ** 2
           + (np.asarray(sig_b)[:, None] * rb) ** 2 + np.asarray(motion_b_m)[:, None] ** 2)
    c2 = np.where((rb <= np.asarray(maxr_b, float)[:, None] * (1.0 + 1e-9)) & (along > 0.0), d * d / np.maximum(var, 1e-12), np.inf)
    return c2.min(axis=1)


def _solve_rows(A: np.ndarray, b: np.ndarray):
    """``A[i]^-1 b[i]`` for each row (b (n, d) vectors or (n, d, k) matrices), and which
    rows were regular (singular rows give NaN)."""
    vec = b.ndim == A.ndim - 1
    try:
        out = np.linalg.solve(A, b[..., None] if vec else b)
        return (out[..., 0] if vec else out), np.ones(len(A), bool)
    except np.linalg.LinAlgError:
        out, ok = np.full(b.shape, np.nan), np.ones(len(A), bool)
        for i in range(len(A)):
            try:
                out[i] = np.linalg.solve(A[i], b[i])
            except np.linalg.LinAlgError:
                ok[i] = False
        return out, ok


def triangulate_batch(
    site: Site,
    tuples: Sequence[Sequence[Detection]],
    t_ref_s: float,
    x0: np.ndarray | None = None,
    velocity_sigma_mps: float = 20.0,
    height_prior: Sequence[tuple[float, float] | None] | tuple[float, float] | None = None,
    iterations: int = 10,
    velocity_prior_mps: Sequence[float] | None = None,
    velocity_sigma_vertical_mps: float | None = None,
):
    """:func:`triangulate` of n tuples of detections at once, vectorised over the tuples.

    ``x0`` (n, 6) starting states (default zeros); ``height_prior`` one ``(u0_m, sigma_m)``
    for all, or a sequence of n (each a pair or None); ``velocity_prior_mps`` (3,) or
    (n, 3). Each tuple iterates until its own position step is under 0.1 mm (at most
    ``iterations`` Gauss–Newton steps), as :func:`triangulate` does alone.

    Returns ``(x (n, 6), P (n, 6, 6), cost (n,), dof (n,), ok (n,))``; ``ok`` is False
    where a tuple's information matrix was singular (its x and P are then NaN).
    """
    from .measurements import measurement_for

    tuples = [list(t) for t in tuples]
    n = len(tuples)
    x = np.zeros((n, 6)) if x0 is None else np.array(x0, float).reshape(n, 6)
    if height_prior is None or (len(height_prior) == 2 and all(h is not None and np.ndim(h) == 0 for h in height_prior)):
        height_prior = [height_prior] * n
    if len(height_prior) != n:
        raise ValueError(f"triangulate_batch: {len(height_prior)} height priors for {n} tuples")
    sv = velocity_sigma_mps if velocity_sigma_vertical_mps is None else float(velocity_sigma_vertical_mps)
    prior_info = np.zeros((n, 6, 6))
    prior_info[:, 3:, 3:] = np.diag([velocity_sigma_mps**-2, velocity_sigma_mps**-2, sv**-2])
    prior_mean = np.zeros((n, 6))
    if velocity_prior_mps is not None:
        prior_mean[:, 3:] = np.asarray(velocity_prior_mps, float)
    dof = np.full(n, -3, dtype=np.int64)
    for i, hp in enumerate(height_prior):
        if hp is not None:
            prior_info[i, 2, 2] = 1.0 / hp[1] ** 2
            prior_mean[i, 2] = hp[0]
            dof[i] += 1
    # The reports, grouped into one measurement model per (sensor, with elevation or not):
    # each group's model holds its rows' noise; h and the Jacobian are evaluated on all of
    # the group's rows at once.
    sensors = site.sensors_by_id()
    keyed: dict = {}
    for i, dets in enumerate(tuples):
        for det in dets:
            keyed.setdefault((det.sensor, det.el_deg is not None), []).append((i, det))
    groups = []
    for (sid, _), rows in keyed.items():
        model, z = measurement_for(sensors[sid], [d for _, d in rows])
        Ri = np.linalg.inv(np.asarray(model.R(), float))  # the noise does not depend on the state
        owner = np.array([i for i, _ in rows], dtype=np.int64)
        dt = np.array([float(d.t) - t_ref_s for _, d in rows])
        z = np.asarray(z, float).reshape(len(rows), -1)
        np.add.at(dof, owner, z.shape[1])
        groups.append((model, z, Ri, owner, dt))

    def linearise(x, sel):
        """Information, gradient and measurement cost at states x of the tuples ``sel`` (n,) bool
        (the others' rows are left at their priors)."""
        info = prior_info.copy()
        grad = np.einsum("nij,nj->ni", prior_info, prior_mean - x)
        cost = np.zeros(n)
        for model, z, Ri, owner, dt in groups:
            rows = np.flatnonzero(sel[owner])
            if not len(rows):
                continue
            if len(rows) < len(owner):
                model, z, owner, dt = model.take(rows), z[rows], owner[rows], dt[rows]
                Ri = Ri[rows] if len(Ri) > 1 else Ri
            xk = x[owner]  # F(dt) x: constant velocity to each report's time
            xk[:, :3] += dt[:, None] * xk[:, 3:]
            r = model.residual(z, model.h(xk))
            J = np.asarray(model.jacobian(xk), float)
            H = J.copy()  # J F(dt)
            H[..., 3:] += dt[:, None, None] * J[..., :3]
            HtRi = np.swapaxes(H, -1, -2) @ Ri
            np.add.at(info, owner, HtRi @ H)
            np.add.at(grad, owner, np.einsum("kij,kj->ki", HtRi, r))
            np.add.at(cost, owner, np.einsum("ki,kij,kj->k", r, Ri, r))
        return info, grad, cost

    ok = np.ones(n, bool)
    active = np.ones(n, bool)
    for _ in range(iterations):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        info, grad, _ = linearise(x, active)  # only the tuples still iterating
        step, regular = _solve_rows(info[idx], grad[idx])
        ok[idx[~regular]] = False
        x[idx] = x[idx] + step
        active[idx] = regular & ~np.all(np.abs(step[:, :3]) < 1e-4, axis=1)
    # Final cost at the solution, priors included: the velocity prior's 3 and the height
    # prior's 1 pseudo-measurements count in the degrees of freedom as they do in the
    # cost (with only azimuths the height is fixed by its prior alone, so three
    # azimuths leave one degree of freedom, not zero).
    info, _, cost = linearise(x, np.ones(n, bool))
    dx = x - prior_mean
    cost = cost + np.einsum("ni,nij,nj->n", dx, prior_info, dx)
    P = np.full((n, 6, 6), np.nan)
    good = np.flatnonzero(ok)
    eye = np.broadcast_to(np.eye(6), (len(good), 6, 6))
    Pg, regular = _solve_rows(info[good], eye) if len(good) else (eye, np.ones(0, bool))
    ok[good[~regular]] = False
    P[good[regular]] = 0.5 * (Pg[regular] + np.swapaxes(Pg[regular], -1, -2))
    x[~ok] = np.nan
    return x, P, cost, dof, ok


# ---------------------------------------------------------------------------
# The default initiator
# ---------------------------------------------------------------------------


@dataclass
class _Pending:
    """Waiting passive bearings, as parallel arrays (plus the detections)."""

    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    az: np.ndarray = field(default_factory=lambda: np.zeros(0))
    el: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sig_az: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sig_el: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sensor: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    dets: list = field(default_factory=list)

    def take(self, keep: np.ndarray) -> _Pending:
        idx = np.flatnonzero(keep)
        return _Pending(self.t[idx], self.az[idx], self.el[idx], self.sig_az[idx], self.sig_el[idx], self.sensor[idx], [self.dets[i] for i in idx])

    def concat(self, other: _Pending) -> _Pending:
        return _Pending(
            np.concatenate([self.t, other.t]),
            np.concatenate([self.az, other.az]),
            np.concatenate([self.el, other.el]),
            np.concatenate([self.sig_az, other.sig_az]),
            np.concatenate([self.sig_el, other.sig_el]),
            np.concatenate([self.sensor, other.sensor]),
            self.dets + other.dets,
        )

    def __len__(self):
        return len(self.t)


@register("initiator", "auto")
class AutoInitiator:
    """The default initiator: single-point for radar/ADS-B, triangulation with ghost
    rejection for passive bearings, range-parameterised groups for lone bearings.

    Parameters are the ``init`` keys of the tracker config (see
    :data:`droneshield.tracking.config.DEFAULT_INIT`); the tracker passes the
    site and each sensor's false-alarm density. ``stats`` counts what it did.
    """

    def __init__(self, site: Site | None = None, clutter_density: Mapping[str, float] | None = None, **params):
        unknown = sorted(set(params) - set(DEFAULT_INIT))
        if unknown:
            raise ValueError(f"AutoInitiator: unknown parameters {unknown}")
        self.p = {**DEFAULT_INIT, **params}
        self.site = site
        self.clutter_density = dict(clutter_density or {})
        self.pending = _Pending()
        self._next_group = 0
        self.stats = {"triangulated": 0, "single_point": 0, "rp_groups": 0, "rejected_tuples": 0, "births_waiting": 0, "implausible_height": 0, "pending_overflow": 0,
                      "mixed_births": 0}
        if site is not None:
            self.bind(site, clutter_density)

    def bind(self, site: Site, clutter_density: Mapping[str, float] | None = None):
        """Attach the site (sensor geometry) and per-sensor clutter densities."""
        self.site = site
        self.clutter_density = dict(clutter_density or self.clutter_density)
        self._sensors = list(site.sensors)
        self._index = {s.id: i for i, s in enumerate(self._sensors)}
        self._pos = np.array([s.position for s in self._sensors], float).reshape(-1, 3)
        self._pd = np.array([s.p_detect for s in self._sensors], float)
        self._maxr = np.array([s.max_range_m for s in self._sensors], float)
        self._cover_r = np.array([s.coverage_range_m for s in self._sensors], float)
        self._acoustic = np.array([s.type == "acoustic" for s in self._sensors], bool)
        self._c_sound = np.array([s.speed_of_sound_mps for s in self._sensors], float)
        self._last_seen = np.full(len(self._sensors), -np.inf)
        self._last_scan = np.full(len(self._sensors), -np.inf)  # a sensor's last report, not presumed

    # -- rollback support ----------------------------------------------------
    def snapshot(self):
        return (self.pending, self._next_group, self._last_seen.copy(), self._last_scan.copy())

    def restore(self, s):
        self.pending, self._next_group, last, scan = s
        self._last_seen = last.copy()
        self._last_scan = scan.copy()

    # -- main entry ----------------------------------------------------------
    def propose(self, t_s: float, detections: Sequence[Detection], held: Sequence[Detection] = ()) -> list[NewTrack]:
        """New tracks from one scan's unassociated detections at ``t_s`` (s).

        ``held``: passive detections of the scan that only range-parameterised hypotheses
        took; they join triangulation (and wait for partners) but never start a group.
        """
        out: list[NewTrack] = []
        p = self.p
        passive = []
        by_sensor: dict[str, list[int]] = {}
        for k, det in enumerate(detections):
            s = self._sensors[self._index[det.sensor]]
            if s.type in ("radar", "adsb"):
                by_sensor.setdefault(det.sensor, []).append(k)
            elif s.type in PASSIVE_TYPES:
                passive.append(det)
        started: dict[int, NewTrack] = {}
        for sid, ks in by_sensor.items():
            dets = [detections[k] for k in ks]
            xs, Ps = single_points(self._sensors[self._index[sid]], dets, p["velocity_sigma_mps"], self.site.origin,
                                   p["velocity_sigma_vertical_mps"])
            for k, det, x, P in zip(ks, dets, xs, Ps):
                started[k] = NewTrack(float(det.t), x, P, (det,))
        out.extend(started[k] for k in sorted(started))  # in the order given
        self.stats["single_point"] += len(started)
        if not np.any(np.isfinite(self._last_seen)):
            self._last_seen[:] = t_s  # every sensor presumed alive at stream start
        n_free = len(passive)
        passive.extend(d for d in held if self._sensors[self._index[d.sensor]].type in PASSIVE_TYPES)
        if detections or held:
            self._last_seen[self._index[(detections or held)[0].sensor]] = t_s
            self._last_scan[self._index[(detections or held)[0].sensor]] = t_s
        # Drop bearings that waited too long.
        if len(self.pending):
            self.pending = self.pending.take(self.pending.t >= t_s - p["window_s"])
        if passive:
            new = self._as_pending(passive)
            used_new, used_old, held_new, tracks = self._triangulate_new(t_s, new)
            out.extend(tracks)
            if len(self.pending):
                self.pending = self.pending.take(~used_old)
            may_start = ((np.arange(len(passive)) < n_free) & ~held_new)[~used_new]
            new = new.take(~used_new)
            if p["range_parameterised"] and len(new):
                started, consumed_old, rp_tracks = self._range_parameterised(t_s, new, may_start)
                out.extend(rp_tracks)
                if len(self.pending):
                    self.pending = self.pending.take(~consumed_old)
                new = new.take(~started)
            self.pending = self.pending.concat(new)
            self._cap_pending()
        return out

    def _as_pending(self, dets: Sequence[Detection]) -> _Pending:
        rows = [bearing_of(self._sensors[self._index[d.sensor]], d) for d in dets]
        arr = np.array(rows, float).reshape(-1, 4)
        return _Pending(
            np.array([float(d.t) for d in dets]),
            arr[:, 0],
            arr[:, 1],
            arr[:, 2],
            arr[:, 3],
            np.array([self._index[d.sensor] for d in dets], dtype=np.int64),
            list(dets),
        )

    def _cap_pending(self):
        cap = int(self.p["max_pending_per_sensor"])
        counts = np.bincount(self.pending.sensor, minlength=len(self._sensors))
        if np.all(counts <= cap):
            return
        keep = np.ones(len(self.pending), bool)
        for s in np.flatnonzero(counts > cap):
            idx = np.flatnonzero(self.pending.sensor == s)
            newest = idx[np.argsort(self.pending.t[idx], kind="stable")][-cap:]
            drop = np.setdiff1d(idx, newest)
            keep[drop] = False
        self.stats["pending_overflow"] += int((~keep).sum())
        self.pending = self.pending.take(keep)

    # -- passive triangulation ----------------------------------------------
    def _triangulate_new(self, t_s: float, new: _Pending):
        """Births from the new bearings and the pending ones. Returns the new and the old
        bearings the births took (used_new, used_old), the new ones held for a tuple that
        waits for a sensor's scan (held_new: they start nothing else this scan), and the
        births."""
        p = self.p
        old = self.pending
        used_new = np.zeros(len(new), bool)
        used_old = np.zeros(len(old), bool)
        allb = old.concat(new)  # old first; new bearings are indices len(old)...
        n_old = len(old)
        # 1. pairwise horizontal intersections: new x all (other sensors).
        ia = np.repeat(np.arange(len(new)) + n_old, len(allb))
        ib = np.tile(np.arange(len(allb)), len(new))
        ok = allb.sensor[ia] != allb.sensor[ib]
        # each new-new pair once
        ok &= ~((ib >= n_old) & (ib <= ia))
        ia, ib = ia[ok], ib[ok]
        if len(ia) == 0:
            return used_new, used_old, np.zeros(len(new), bool), []
        sa, sb = self._pos[allb.sensor[ia]], self._pos[allb.sensor[ib]]
        ua = np.stack([np.sin(allb.az[ia]), np.cos(allb.az[ia])], -1)
        ub = np.stack([np.sin(allb.az[ib]), np.cos(allb.az[ib])], -1)
        d = sb[:, :2] - sa[:, :2]
        cross_ab = ua[:, 0] * ub[:, 1] - ua[:, 1] * ub[:, 0]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # near-parallel pairs: not good below
            ra = (d[:, 0] * ub[:, 1] - d[:, 1] * ub[:, 0]) / cross_ab
            rb = (d[:, 0] * ua[:, 1] - d[:, 1] * ua[:, 0]) / cross_ab
        good = (np.abs(cross_ab) > np.sin(np.radians(2.0))) & (ra > 1.0) & (rb > 1.0)
        # Each sensor reports only targets within its max_range_m, but the intersection of two
        # azimuths is uncertain along the lines: a target just inside a sensor's range can
        # intersect beyond it (passive seed 9: a drone 2.5 km out, nearly on the extension of
        # the rf1-rf2 baseline, whose rf1-rf3 intersection fell 24 m beyond rf3's range; with
        # its true pair cut, rf3's bearing of a nearer drone made a ghost that held its
        # bearings for 50 s). An azimuth-only pair is kept within the range plus the
        # consistency quantile of that spread (the largest cross-range sigma over the sine of
        # the crossing angle); the tuple's refined point is tested against the members'
        # reach again after triangulation (_within_reach). A pair with an elevation keeps the
        # hard cut: its height is the elevation's, and a false alarm's elevation moves the
        # point out of the other sensors' coverage, lowering the support a tuple needs.
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # near-parallel pairs: not good above
            sig_line = np.maximum(ra * allb.sig_az[ia], rb * allb.sig_az[ib]) / np.abs(cross_ab)
        gate_pair = float(chi2.ppf(p["consistency_probability"], 1))
        k_reach = float(np.sqrt(gate_pair))
        relax = np.where(~np.isfinite(allb.el[ia]) & ~np.isfinite(allb.el[ib]), k_reach * sig_line, 0.0)
        maxr_a, maxr_b = self._maxr[allb.sensor[ia]], self._maxr[allb.sensor[ib]]
        good &= (ra <= maxr_a + relax) & (rb <= maxr_b + relax)
        # That allowance is linear in the angles, and the intersection of two lines is not: two
        # nearly parallel azimuths meet kilometres beyond both ranges with an along-line sigma
        # of kilometres, so the allowance admits lines that pass hundreds of metres apart
        # everywhere inside the ranges (passive seed 37 at t = 0.35 s: rf1's azimuth of one
        # drone and rf2's of another, 2.4 deg apart, met 14 km out; that pair took rf2's
        # bearing of a drone 48 m from rf2, whose triangulation then used another drone's
        # bearing and started 40 m off with a thin covariance, 6-D NEES 8,919). Such a pair is
        # kept only if some point inside both ranges explains both azimuths
        # (_pair_chi2_within_ranges).
        out = good & (relax > 0) & ((ra > maxr_a) | (rb > maxr_b))
        if np.any(out):
            k = np.flatnonzero(out)
            ja, jb = ia[k], ib[k]
            chi2_in = _pair_chi2_within_ranges(
                sa[k, :2], allb.az[ja], allb.sig_az[ja], maxr_a[k],
                sb[k, :2], allb.az[jb], allb.sig_az[jb], maxr_b[k],
                p["max_speed_mps"] * np.abs(allb.t[ja] - t_s), p["max_speed_mps"] * np.abs(allb.t[jb] - t_s))
            good[k] = chi2_in <= gate_pair
        ia, ib, ra, rb, sa, sb, ua, cross_ab = ia[good], ib[good], ra[good], rb[good], sa[good], sb[good], ua[good], cross_ab[good]
        if len(ia) == 0:
            return used_new, used_old, np.zeros(len(new), bool), []
        xy = sa[:, :2] + ra[:, None] * ua
        # Height: inverse-variance mean of the elevation-implied heights, else the prior.
        ha = sa[:, 2] + ra * np.tan(allb.el[ia])
        hb = sb[:, 2] + rb * np.tan(allb.el[ib])
        wa = 1.0 / (ra * allb.sig_el[ia]) ** 2
        wb = 1.0 / (rb * allb.sig_el[ib]) ** 2
        wa = np.where(np.isfinite(ha), wa, 0.0)
        wb = np.where(np.isfinite(hb), wb, 0.0)
        wsum = wa + wb
        with np.errstate(invalid="ignore", divide="ignore"):
            h = np.where(wsum > 0, (np.nan_to_num(ha) * wa + np.nan_to_num(hb) * wb) / wsum, p["height_prior_m"])
        pts = np.column_stack([xy, h])
        # Position spread of the intersection (crossing geometry), as extra angle allowance
        # of the elevation test.
        pos_sig = np.maximum(ra * allb.sig_az[ia], rb * allb.sig_az[ib]) / np.abs(cross_ab)
        # Its 2x2 horizontal covariance: with n = (cos az, -sin az) the normal of a line,
        # n_a . (p - s_a) = r_a da (and likewise for b), so dp = N^-1 [r_a da, r_b db] with
        # N = [n_a; n_b]. A bearing taken dt away from the scan time adds the target's motion
        # (max_speed_mps dt) across its line. The third sensor's azimuth test then uses the
        # spread along *its* cross-range direction, not the worst axis: an intersection
        # elongated along that sensor's line of sight does not loosen its azimuth test.
        vmax = p["max_speed_mps"]

        def _t_emit(j, r):
            return allb.t[j] - np.where(self._acoustic[allb.sensor[j]], r / self._c_sound[allb.sensor[j]], 0.0)

        var_na = (ra * allb.sig_az[ia]) ** 2 + (vmax * np.abs(_t_emit(ia, ra) - t_s)) ** 2
        var_nb = (rb * allb.sig_az[ib]) ** 2 + (vmax * np.abs(_t_emit(ib, rb) - t_s)) ** 2
        na = np.stack([np.cos(allb.az[ia]), -np.sin(allb.az[ia])], -1)
        nb = np.stack([np.cos(allb.az[ib]), -np.sin(allb.az[ib])], -1)
        Ninv = np.linalg.inv(np.stack([na, nb], axis=1))  # (n, 2, 2)
        cov_xy = np.einsum("nij,nj,nkj->nik", Ninv, np.stack([var_na, var_nb], -1), Ninv)
        n_c = len(pts)
        n_s = len(self._sensors)
        # 2. evidence of every sensor for every candidate.
        member = np.full((n_c, n_s), -1, dtype=np.int64)
        member[np.arange(n_c), allb.sensor[ia]] = ia
        member[np.arange(n_c), allb.sensor[ib]] = ib
        llr = np.zeros(n_c)
        n_support = np.full(n_c, 2)
        n_cover = np.zeros(n_c, dtype=np.int64)
        gate1, gate2 = gate_pair, chi2.ppf(p["consistency_probability"], 2)
        active = self._last_seen >= t_s - p["silent_after_s"]
        covered_by = np.zeros((n_c, n_s), bool)
        for s in range(n_s):
            rel = pts - self._pos[s]
            rng = np.linalg.norm(rel, axis=1)
            covers = (rng <= self._cover_r[s]) & active[s]
            covered_by[:, s] = covers
            is_member = member[:, s] >= 0
            n_cover += covers | is_member
            sel = np.flatnonzero(allb.sensor == s)
            # P_D at the candidate point (the sensor's fall-off with range, if any)
            pd = np.clip(self._pd[s] * np.exp(self._sensors[s].log_visibility(rng, range_cut=False)), 1e-12, 1.0 - 1e-12)
            lam = max(self.clutter_density.get(self._sensors[s].id, 1e-3), 1e-300)
            if len(sel) == 0:
                llr += np.where(covers & ~is_member, np.log1p(-pd), 0.0)
                continue
            az_pred = np.arctan2(rel[:, 0], rel[:, 1]) % _TWO_PI
            el_pred = np.arctan2(rel[:, 2], np.hypot(rel[:, 0], rel[:, 1]))
            # Variance of the predicted azimuth from the intersection's spread: g^T C g with
            # g = n / horizontal range the azimuth gradient.
            hr = np.maximum(np.hypot(rel[:, 0], rel[:, 1]), 1.0)
            g = np.stack([np.cos(az_pred), -np.sin(az_pred)], -1) / hr[:, None]
            var_az_pred = np.einsum("ni,nij,nj->n", g, cov_xy, g)
            order = sel[np.argsort(allb.az[sel])]
            saz = allb.az[order]
            k = np.searchsorted(saz, az_pred)
            cand = np.stack([order[(k - 1) % len(order)], order[k % len(order)]], axis=1)
            cand = np.where(is_member[:, None], member[:, s][:, None], cand)
            best_r2 = np.full(n_c, np.inf)
            best_j = np.full(n_c, -1, dtype=np.int64)
            best_ll = np.zeros(n_c)
            best_dim = np.ones(n_c, dtype=np.int64)
            for c in range(2):
                j = cand[:, c]
                t_eff = allb.t[j] - np.where(self._sensors[s].type == "acoustic", rng / self._sensors[s].speed_of_sound_mps, 0.0)
                dt = np.abs(t_eff - t_s)
                extra = ((vmax * dt + pos_sig) / np.maximum(rng, 1.0)) ** 2
                if p["projected_consistency"]:
                    v_az = allb.sig_az[j] ** 2 + (vmax * dt / hr) ** 2 + var_az_pred
                else:
                    v_az = allb.sig_az[j] ** 2 + extra
                r_az = (allb.az[j] - az_pred + np.pi) % _TWO_PI - np.pi
                r2 = r_az**2 / v_az
                ll = -0.5 * r2 - 0.5 * np.log(_TWO_PI * v_az)
                has_el = np.isfinite(allb.el[j])
                v_el = np.where(has_el, allb.sig_el[j] ** 2 + extra, 1.0)
                r_el = np.where(has_el, allb.el[j] - el_pred, 0.0)
                # An azimuth-only candidate height is a prior guess: do not test elevation against
                # it (testing it against the prior's spread, (cos^2(el) height_sigma_m / r)^2,
                # measured: passive seeds 6 / 19 GOSPA 30.73 / 28.96 -> 32.30 / 29.16 m, no seed
                # better; the implausible heights are rejected after triangulation instead).
                test_el = has_el & (wsum > 0)
                r2 = r2 + np.where(test_el, r_el**2 / v_el, 0.0)
                ll = ll + np.where(test_el, -0.5 * r_el**2 / v_el - 0.5 * np.log(_TWO_PI * v_el), 0.0)
                dt_ok = np.abs(allb.t[j] - t_s) <= p["window_s"]
                better = dt_ok & (r2 < best_r2) & ((j == member[:, s]) | ~is_member)
                best_r2 = np.where(better, r2, best_r2)
                best_j = np.where(better, j, best_j)
                best_ll = np.where(better, ll, best_ll)
                best_dim = np.where(better, 1 + test_el, best_dim)
            passes = np.where(best_dim == 2, best_r2 <= gate2, best_r2 <= gate1) & (best_j >= 0)
            passes |= is_member
            joins = passes & ~is_member
            member[joins, s] = best_j[joins]
            n_support += joins
            gain = np.log(pd) + best_ll - np.log(lam)
            llr += np.where(passes, gain, np.where(covers, np.log1p(-pd), 0.0))
        need = np.minimum(int(p["min_sensors"]), np.maximum(n_cover, 2))
        viable = np.flatnonzero((n_support >= need) & (llr > 0.0))
        waits = self._waits_for_a_scan(t_s, member, covered_by, allb) if p["birth_waits_for_scans"] else None
        # 3. greedy S-D assignment: best score first, each bearing once.
        used = np.zeros(len(allb), bool)
        tracks = []
        order = viable[np.argsort(-llr[viable], kind="stable")]
        if p["sd_exact_max"] > 0 and len(order) > 1:
            order = self._sd_order(order, member, llr, int(p["sd_exact_max"]))
        # Each tuple is refined by Gauss-Newton (triangulate_batch) when its turn comes, in
        # chunks: the next tuples whose bearings are still free are refined together. A
        # tuple of a chunk that an earlier one's acceptance blocks was refined in vain, but
        # every result is the one triangulate() gives that tuple alone.
        refined: dict = {}
        accepted = []
        held = np.zeros(len(allb), bool)  # members of tuples that wait for a sensor's scan
        for pos, c in enumerate(order):
            idx = member[c][member[c] >= 0]
            if (used[idx] | held[idx]).any():
                continue
            if c not in refined:
                chunk = [c]
                for c2 in order[pos + 1 :]:
                    if len(chunk) >= _REFINE_CHUNK:
                        break
                    if not used[member[c2][member[c2] >= 0]].any():
                        chunk.append(c2)
                refined.update(self._refine(t_s, chunk, member, pts, allb))
            x, P, cost, dof, regular = refined.pop(c)
            dets = [allb.dets[i] for i in idx]
            has_el = bool(np.isfinite(allb.el[idx]).any())
            if not regular:
                self.stats["rejected_tuples"] += 1
                continue
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))) or (dof > 0 and cost > chi2.ppf(p["consistency_probability"], dof)):
                self.stats["rejected_tuples"] += 1
                continue
            if has_el and (x[2] - p["height_prior_m"]) ** 2 / (p["height_sigma_m"] ** 2 + P[2, 2]) > gate1:
                # A height the birth density (height_prior_m +- height_sigma_m) does not
                # allow: one elevation set it, typically an acoustic false alarm on the
                # azimuths' intersection (a 40 deg elevation 1.3 km out puts it at 1.1 km).
                # Tested apart from the consistency test: as one more pseudo-measurement
                # there, the prior adds a degree of freedom that almost every tuple meets
                # and so loosens the test of the measurements.
                self.stats["rejected_tuples"] += 1
                self.stats["implausible_height"] += 1
                continue
            if not self._within_reach(x, P, allb.sensor[idx]):
                self.stats["rejected_tuples"] += 1
                continue
            if waits is not None and waits[c]:
                # its reports stay pending (and start nothing else this scan): the next
                # tuple formed with the awaited sensor's report, or without it once that
                # sensor has had its scan, is scored on all the evidence
                held[idx] = True
                self.stats["births_waiting"] += 1
                continue
            used[idx] = True
            tracks.append(NewTrack(float(t_s), x, P, tuple(dets)))
            accepted.append((cost, idx))
            self.stats["triangulated"] += 1
        if p["birth_origin_mixture"]:
            # after the whole assignment: a report another birth took is that birth's, so only
            # the reports no tuple took are alternative origins
            mixed = self._origin_mixtures(t_s, [(b.x, b.P, cost, idx) for b, (cost, idx) in zip(tracks, accepted)], allb, used)
            tracks = [NewTrack(b.t, x, P, b.detections) for b, (x, P) in zip(tracks, mixed)]
        used_old[:] = used[:n_old]
        used_new[:] = used[n_old:]
        return used_new, used_old, held[n_old:], tracks

    def _waits_for_a_scan(self, t_s: float, member: np.ndarray, covered_by: np.ndarray, allb: _Pending) -> np.ndarray:
        """(n_c,) bool: candidates covered by a sensor that is not a member and has had no
        scan since the candidate's earliest report, while less than that sensor's scan
        period has passed since (``Sensor.scan_period_s``; a sensor without one is not
        waited for). Such a sensor's miss is not yet evidence, and its report may belong:
        at stream start rf1's and rf2's bearings and one acoustic false alarm on their
        intersection make a three-sensor ghost before rf3 has scanned at all."""
        has = member >= 0
        t_min = np.min(np.where(has, allb.t[np.maximum(member, 0)], np.inf), axis=1)
        waits = np.zeros(len(member), bool)
        for s, sensor in enumerate(self._sensors):
            period = sensor.scan_period_s
            if not period or not np.isfinite(period) or period <= 0:
                continue
            not_heard = self._last_scan[s] < t_min - 1e-9
            waits |= covered_by[:, s] & ~has[:, s] & not_heard & (t_s - t_min < float(period))
        return waits

    def _origin_mixtures(self, t_s: float, births: list, allb: _Pending, used: np.ndarray) -> list:
        """Each accepted birth ``(x, P, cost, idx)`` (tuple ``idx`` refined to ``x``, ``P``,
        ``cost``) as a mixture over the origins of its members; returns the ``(x, P)`` of each.

        Every report of a member's sensor that no tuple took (``used`` after the assignment:
        a report another birth took is that birth's) and whose azimuth fits the refined point
        (1-dof consistency quantile of the bearing's sigma, the point's spread across that line
        and the motion allowance) replaces the member in an alternative tuple, refined from
        the point (all births' alternatives in one batch). Alternatives that pass the
        consistency test weigh their Laplace evidence, exp(-cost / 2) |P_pos|^(1/2), against
        the birth's, and the birth becomes the moment-matched mixture (ENU m, m/s)."""
        p = self.p
        gate = float(chi2.ppf(p["consistency_probability"], 1))
        vmax = p["max_speed_mps"]
        free = ~used & (np.abs(allb.t - t_s) <= p["window_s"])
        alts, owner = [], []
        for k, (x, P, _, idx) in enumerate(births):
            for m, i in enumerate(idx):
                s = int(allb.sensor[i])
                cand = np.flatnonzero(free & (allb.sensor == s))
                if len(cand) == 0:
                    continue
                rel = x[:3] - self._pos[s]
                hr = max(float(np.hypot(rel[0], rel[1])), 1.0)
                az_pred = np.arctan2(rel[0], rel[1])
                g = np.array([np.cos(az_pred), -np.sin(az_pred)]) / hr
                t_eff = allb.t[cand] - (float(np.linalg.norm(rel)) / self._c_sound[s] if self._acoustic[s] else 0.0)
                var = allb.sig_az[cand] ** 2 + g @ P[:2, :2] @ g + (vmax * np.abs(t_eff - t_s) / hr) ** 2
                r = (allb.az[cand] - az_pred + np.pi) % _TWO_PI - np.pi
                for j in cand[r**2 / var <= gate]:
                    alt = idx.copy()
                    alt[m] = j
                    alts.append(alt)
                    owner.append(k)
        out = [(x, P) for x, P, _, _ in births]
        if not alts:
            return out
        owner = np.asarray(owner)
        heights = [None if np.isfinite(allb.el[a]).any() else (p["height_prior_m"], p["height_sigma_m"]) for a in alts]
        with np.errstate(over="ignore", invalid="ignore"):
            xa, Pa, ca, da, ok = triangulate_batch(
                self.site, [[allb.dets[i] for i in a] for a in alts], t_s, x0=np.stack([births[k][0] for k in owner]),
                velocity_sigma_mps=p["velocity_sigma_mps"], velocity_sigma_vertical_mps=p["velocity_sigma_vertical_mps"],
                height_prior=heights)
        fin = ok & np.all(np.isfinite(xa), axis=1) & np.all(np.isfinite(Pa), axis=(1, 2))
        fin &= (da <= 0) | (ca <= chi2.ppf(p["consistency_probability"], np.maximum(da, 1)))
        for k in np.unique(owner[fin]):
            sel = fin & (owner == k)
            x, P, cost, _ = births[k]
            xs = np.concatenate([x[None], xa[sel]])
            Ps = np.concatenate([P[None], Pa[sel]])
            lw = -0.5 * np.concatenate([[cost], ca[sel]]) + 0.5 * np.linalg.slogdet(Ps[:, :3, :3])[1]
            w = np.exp(lw - lw.max())
            w /= w.sum()
            xm = w @ xs
            dx = xs - xm
            Pm = np.einsum("k,kij->ij", w, Ps) + np.einsum("k,ki,kj->ij", w, dx, dx)
            out[k] = (xm, 0.5 * (Pm + Pm.T))
            self.stats["mixed_births"] += 1
        return out

    def _refine(self, t_s: float, cands, member: np.ndarray, pts: np.ndarray, allb: _Pending) -> dict:
        """Gauss-Newton refinement of candidate tuples ``cands``, from their intersection points."""
        p = self.p
        tuples, heights = [], []
        for c in cands:
            idx = member[c][member[c] >= 0]
            tuples.append([allb.dets[i] for i in idx])
            heights.append(None if np.isfinite(allb.el[idx]).any() else (p["height_prior_m"], p["height_sigma_m"]))
        x0 = np.concatenate([pts[np.asarray(cands)], np.zeros((len(cands), 3))], axis=1)
        # (a candidate whose Gauss-Newton iterate runs off to infinity overflows on the
        # way; its non-finite result is rejected by the caller)
        with np.errstate(over="ignore", invalid="ignore"):
            x, P, cost, dof, ok = triangulate_batch(
                self.site,
                tuples,
                t_s,
                x0=x0,
                velocity_sigma_mps=p["velocity_sigma_mps"],
                velocity_sigma_vertical_mps=p["velocity_sigma_vertical_mps"],
                height_prior=heights,
            )
        return {c: (x[k], P[k], float(cost[k]), int(dof[k]), bool(ok[k])) for k, c in enumerate(cands)}

    @staticmethod
    def _sd_order(order: np.ndarray, member: np.ndarray, llr: np.ndarray, max_exact: int) -> np.ndarray:
        """Candidates in the order the refinement tries them: the exact S-D assignment first.

        Candidates that share a bearing conflict; within each connected group of
        conflicting candidates (up to ``max_exact`` of them) the set of disjoint
        candidates with the largest summed log-likelihood ratio is found exactly
        (a set-packing integer programme, :func:`scipy.optimize.milp`) and put first,
        best score first; the rest follow in score order, so a chosen tuple that the
        refinement rejects leaves its bearings to the next best. Greedy by score
        alone lets one ghost tuple whose lines of three different targets happen to
        meet well take a bearing of each of them and block all three real tuples.
        """
        from scipy.optimize import Bounds, LinearConstraint, milp
        from scipy.sparse import csr_matrix

        rows, cols = [], []
        for k, c in enumerate(order):
            b = member[c][member[c] >= 0]
            rows.extend(b.tolist())
            cols.extend([k] * len(b))
        rows, cols = np.asarray(rows), np.asarray(cols)
        # Connected groups of candidates through shared bearings (union-find).
        parent = np.arange(len(order))

        def find(i):
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        first_of = {}
        for b, k in zip(rows.tolist(), cols.tolist()):
            if b in first_of:
                ra, rb = find(first_of[b]), find(k)
                if ra != rb:
                    parent[max(ra, rb)] = min(ra, rb)
            else:
                first_of[b] = k
        comp = np.array([find(k) for k in range(len(order))])
        chosen = np.zeros(len(order), bool)
        for g in np.unique(comp):
            ks = np.flatnonzero(comp == g)
            if len(ks) == 1:
                chosen[ks] = True
                continue
            if len(ks) > max_exact:
                continue  # greedy for this group
            sel = np.isin(cols, ks)
            loc = np.searchsorted(ks, cols[sel])
            _, brow = np.unique(rows[sel], return_inverse=True)
            A = csr_matrix((np.ones(sel.sum()), (brow, loc)), shape=(brow.max() + 1, len(ks)))
            res = milp(-llr[order[ks]], constraints=LinearConstraint(A, -np.inf, 1.0),
                       integrality=np.ones(len(ks)), bounds=Bounds(0, 1))
            if res.success and res.x is not None:
                chosen[ks[res.x > 0.5]] = True
        return np.concatenate([order[chosen], order[~chosen]])

    def _within_reach(self, x: np.ndarray, P: np.ndarray, sensors: np.ndarray) -> bool:
        """Whether the refined point may lie inside the range of every sensor that reported it.

        Sensors report only targets within ``max_range_m``: a tuple whose least-squares point
        is beyond a member's range by more than the consistency quantile of its range sigma
        (``sqrt(u^T P u)`` along that sensor's line of sight) explains that member's bearing
        by a target it cannot see -- typically a false alarm's elevation lifting an
        azimuth-only intersection kilometres up.
        """
        k = float(np.sqrt(chi2.ppf(self.p["consistency_probability"], 1)))
        for s in np.unique(sensors):
            excess, sig = range_beyond_sensor(x[None, :3], P[None, :3, :3], self._pos[s], self._maxr[s])
            if excess[0] > k * sig[0]:
                return False
        return True

    # -- range-parameterised initiation --------------------------------------
    def _range_parameterised(self, t_s: float, new: _Pending, may_start: np.ndarray | None = None):
        """Groups along the rays of new bearings whose direction persisted for rp_delay_s."""
        p = self.p
        old = self.pending
        started = np.zeros(len(new), bool)
        consumed = np.zeros(len(old), bool)
        tracks: list[NewTrack] = []
        if len(old) == 0:
            return started, consumed, tracks
        rate = np.radians(p["max_speed_mps"] / max(p["rp_min_range_m"], 1.0))
        for a in range(len(new)):
            if may_start is not None and not may_start[a]:
                continue
            same = np.flatnonzero((old.sensor == new.sensor[a]) & ~consumed)
            if len(same) == 0:
                continue
            dt = new.t[a] - old.t[same]
            dz = np.abs((old.az[same] - new.az[a] + np.pi) % _TWO_PI - np.pi)
            tol = 3.0 * np.hypot(old.sig_az[same], new.sig_az[a]) + rate * dt
            near = dz <= tol
            if not np.any(near & (dt >= p["rp_delay_s"])):
                continue
            consumed[same[near]] = True
            started[a] = True
            tracks.extend(self._rp_group(new, a))
            self.stats["rp_groups"] += 1
        return started, consumed, tracks

    def _rp_group(self, new: _Pending, a: int) -> list[NewTrack]:
        p = self.p
        s = int(new.sensor[a])
        sensor = self._sensors[s]
        K = int(p["rp_hypotheses"])
        rmin, rmax = float(p["rp_min_range_m"]), float(sensor.max_range_m)
        rho = (rmax / rmin) ** (1.0 / max(K - 1, 1))
        ranges = rmin * rho ** np.arange(K)
        az, el = new.az[a], new.el[a]
        has_el = np.isfinite(el)
        group = self._next_group
        self._next_group += 1
        out = []
        east = np.array([np.cos(az), -np.sin(az), 0.0])  # horizontal cross-range direction
        for r in ranges:
            P = np.zeros((6, 6))
            sv = p["velocity_sigma_mps"] if p["velocity_sigma_vertical_mps"] is None else p["velocity_sigma_vertical_mps"]
            P[3:, 3:] = np.diag([p["velocity_sigma_mps"] ** 2, p["velocity_sigma_mps"] ** 2, float(sv) ** 2])
            sig_along = 0.5 * r * (rho - 1.0)
            if has_el:
                u = np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
                up = np.array([-np.sin(az) * np.sin(el), -np.cos(az) * np.sin(el), np.cos(el)])
                pos = sensor.position_array + r * u
                P[:3, :3] = (
                    sig_along**2 * np.outer(u, u)
                    + (r * new.sig_az[a] * np.cos(el)) ** 2 * np.outer(east, east)
                    + (r * new.sig_el[a]) ** 2 * np.outer(up, up)
                )
            else:
                u = np.array([np.sin(az), np.cos(az), 0.0])
                pos = np.array([*(sensor.position_array[:2] + r * u[:2]), p["height_prior_m"]])
                P[:3, :3] = sig_along**2 * np.outer(u, u) + (r * new.sig_az[a]) ** 2 * np.outer(east, east)
                P[2, 2] = p["height_sigma_m"] ** 2
            out.append(NewTrack(float(new.t[a]), np.concatenate([pos, np.zeros(3)]), P, (new.dets[a],), group=group))
        return out


def detections_by_sensor(detections: Iterable[Detection]) -> Mapping[str, list[Detection]]:
    """Group detections by sensor id (insertion order kept)."""
    out: dict = {}
    for d in detections:
        out.setdefault(d.sensor, []).append(d)
    return out


__all__.append("detections_by_sensor")
