"""Cramér–Rao bounds of the sensor geometry on target position.

Frame and units: ENU metres (x east, y north, z up), seconds; sensor sigmas
as in :class:`droneshield.core.types.Sensor` (degrees, metres, pixels),
converted to radians only inside the Jacobians.

Single-scan bound
-----------------
For a static point ``p`` seen once by every sensor that covers it, with
Gaussian noise ``z_s = h_s(p) + w_s``, ``w_s ~ N(0, R_s)``, the Fisher
information is

.. math::
    J(p) = \\sum_s H_s(p)^T R_s^{-1} H_s(p), \\qquad H_s = \\partial h_s / \\partial p,

and any unbiased single-scan estimator has ``Cov >= J^{-1}``; the RMSE bound
is ``sqrt(trace J^{-1})``. Measurement kinds: azimuth (RF without elevation),
azimuth + elevation (RF, acoustic), azimuth + elevation + range (radar),
camera pixel (bbox centre through the pinhole model with distortion) and
ADS-B position. The Jacobians are those of the tracker's own measurement
models (:mod:`droneshield.tracking.measurements`). For a static point the
acoustic propagation delay does not change the geometry (the sound left the
same point); along a moving trajectory (posterior bound) the delay model's
velocity columns enter.

Posterior bound over time
-------------------------
For a trajectory under the constant-velocity model (white-noise acceleration
with spectral density ``q``, exact discrete ``F``, ``Q``), Tichavský,
Muravchik and Nehorai (1998) give the recursion of the Fisher information of
the 6-D state; with additive Gaussian process noise it is

.. math::
    J_{k+1} = (Q_k + F_k J_k^{-1} F_k^T)^{-1} + \\sum_s P_{d,s} \\, H_s^T R_s^{-1} H_s

evaluated along the true trajectory (the expectation over the state replaced
by its value on the truth, the usual practice) and with the information
reduction factor ``P_d`` for missed detections without clutter
(Niu, Willett, Bar-Shalom 2001). The bound on the position RMSE is
``sqrt(trace of the position block of J^{-1})``.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from droneshield.core.types import Sensor, Site

__all__ = [
    "PcrlbResult",
    "crlb_rmse_m",
    "cv_process_noise",
    "cv_transition",
    "fisher_information",
    "horizontal_crlb",
    "measurement_covariance",
    "position_jacobian",
    "posterior_crlb",
    "sensor_sees",
    "single_scan_crlb",
    "state_jacobian",
]

DEFAULT_EXCLUDE = ("adsb",)  # ADS-B reports only cooperative aircraft, never a drone


def _pos(points) -> np.ndarray:
    return np.atleast_2d(np.asarray(points, dtype=float)).reshape(-1, 3)


def sensor_sees(sensor: Sensor, points_enu) -> np.ndarray:
    """Whether ``sensor`` covers each ENU point (n, 3): within ``max_range_m``; cameras also in the image."""
    p = _pos(points_enu)
    d = p - sensor.position_array
    r = np.linalg.norm(d, axis=1)
    ok = (r <= sensor.max_range_m) & (r > 1e-6)
    if sensor.type == "camera":
        if sensor.intrinsics is None or sensor.orientation is None:
            return np.zeros(p.shape[0], bool)
        uv, front = sensor.camera_model().project(p)
        K = sensor.intrinsics
        with np.errstate(invalid="ignore"):
            inimg = front & (uv[:, 0] >= 0) & (uv[:, 0] <= K.width) & (uv[:, 1] >= 0) & (uv[:, 1] <= K.height)
        ok &= inimg
    return ok


def _model(sensor: Sensor):
    """The tracker's own measurement model of this sensor (same Jacobians as the filter uses).

    Built from :mod:`droneshield.tracking.measurements` with the sensor's
    sigmas, so the bound and the tracker share one code path: rf -> azimuth
    (+ elevation), acoustic -> the propagation-delay az(/el) model, radar ->
    az/el/range (az/range without elevation), camera -> bbox-centre pixels,
    adsb -> ENU position.
    """
    from droneshield.tracking import measurements as M

    pos = sensor.position_array
    t = sensor.type
    if t == "rf":
        if sensor.sigma_el_deg is not None:
            return M.AzElModel(pos, _need(sensor, "sigma_az_deg"), sensor.sigma_el_deg)
        return M.AzimuthModel(pos, _need(sensor, "sigma_az_deg"))
    if t == "acoustic":
        c = sensor.speed_of_sound_mps
        if sensor.sigma_el_deg is not None:
            return M.AcousticAzElModel(pos, _need(sensor, "sigma_az_deg"), sensor.sigma_el_deg, c)
        return M.AcousticAzimuthModel(pos, _need(sensor, "sigma_az_deg"), c)
    if t == "radar":
        s_r = _need(sensor, "sigma_range_m")
        if sensor.sigma_el_deg is not None:
            return M.AzElRangeModel(pos, _need(sensor, "sigma_az_deg"), sensor.sigma_el_deg, s_r)
        return M.AzRangeModel(pos, _need(sensor, "sigma_az_deg"), s_r)
    if t == "camera":
        return M.CameraPixelModel(sensor.camera_model(), _need(sensor, "sigma_px"))
    if t == "adsb":
        return M.PositionModel(_need(sensor, "sigma_pos_m"))
    raise ValueError(f"sensor {sensor.id!r} has unknown type {t!r}")


def state_jacobian(sensor: Sensor, states_enu) -> np.ndarray:
    """``dh/dx`` (n, dim, 6) of the sensor's measurement at ENU states [e, n, u, ve, vn, vu] (m, m/s); radians.

    Velocity columns are non-zero only for the acoustic delay model.
    """
    x = np.atleast_2d(np.asarray(states_enu, dtype=float)).reshape(-1, 6)
    return np.asarray(_model(sensor).jacobian(x), float).reshape(x.shape[0], -1, 6)


def position_jacobian(sensor: Sensor, points_enu) -> np.ndarray:
    """``dh/dp`` (n, dim, 3) of the sensor's measurement at static ENU points (m); angles in radians."""
    p = _pos(points_enu)
    x = np.concatenate([p, np.zeros_like(p)], axis=1)
    return state_jacobian(sensor, x)[:, :, :3]


def measurement_covariance(sensor: Sensor) -> np.ndarray:
    """Measurement noise R (dim, dim) of the sensor (rad^2, m^2, px^2), matching :func:`position_jacobian`."""
    R = np.asarray(_model(sensor).R(), float)
    return R.reshape(-1, R.shape[-2], R.shape[-1])[0]


def _need(sensor: Sensor, name: str) -> float:
    v = getattr(sensor, name)
    if v is None or not np.isfinite(v) or v <= 0:
        raise ValueError(f"sensor {sensor.id!r} ({sensor.type}): {name} must be a positive number, got {v!r}")
    return float(v)


def _sensors(site_or_sensors, exclude: Sequence[str]) -> tuple[Sensor, ...]:
    sensors = site_or_sensors.sensors if isinstance(site_or_sensors, Site) else tuple(site_or_sensors)
    return tuple(s for s in sensors if s.type not in exclude)


def fisher_information(
    site_or_sensors: Site | Iterable[Sensor],
    points_enu,
    exclude: Sequence[str] = DEFAULT_EXCLUDE,
    weight_by_pd: bool = False,
) -> np.ndarray:
    """Single-scan Fisher information on position (n, 3, 3), 1/m^2, summed over the sensors that see each point.

    ``weight_by_pd`` multiplies each sensor's term by its ``p_detect`` (the
    expected information of one scan instead of the information given a detection).
    """
    p = _pos(points_enu)
    J = np.zeros((p.shape[0], 3, 3))
    for s in _sensors(site_or_sensors, exclude):
        seen = sensor_sees(s, p)
        if not np.any(seen):
            continue
        H = position_jacobian(s, p[seen])
        Rinv = np.linalg.inv(measurement_covariance(s))
        w = s.p_detect if weight_by_pd else 1.0
        J[seen] += w * np.einsum("nki,kl,nlj->nij", H, Rinv, H)
    return J


def single_scan_crlb(
    site_or_sensors: Site | Iterable[Sensor], points_enu, exclude: Sequence[str] = DEFAULT_EXCLUDE
) -> np.ndarray:
    """Single-scan CRLB on position (n, 3, 3), m^2; ``inf`` where the geometry does not fix the point in 3-D."""
    J = fisher_information(site_or_sensors, points_enu, exclude)
    return _safe_inv(J)


def crlb_rmse_m(site_or_sensors: Site | Iterable[Sensor], points_enu, exclude: Sequence[str] = DEFAULT_EXCLUDE) -> np.ndarray:
    """Bound on 3-D position RMSE (n,), metres: ``sqrt(trace CRLB)``; ``inf`` where unobservable."""
    C = single_scan_crlb(site_or_sensors, points_enu, exclude)
    return np.sqrt(np.trace(C, axis1=1, axis2=2))


def horizontal_crlb(
    site_or_sensors: Site | Iterable[Sensor], points_enu, exclude: Sequence[str] = DEFAULT_EXCLUDE
) -> np.ndarray:
    """CRLB (n, 2, 2) m^2 on the horizontal position (e, n) with the height known (e.g. azimuth-only sensors)."""
    J = fisher_information(site_or_sensors, points_enu, exclude)[:, :2, :2]
    return _safe_inv(J)


def _safe_inv(J: np.ndarray) -> np.ndarray:
    out = np.full_like(J, np.inf)
    if J.shape[0] == 0:
        return out
    d = J.shape[-1]
    scale = np.maximum(np.max(np.abs(J), axis=(1, 2)), 1e-300)
    cond_ok = np.linalg.matrix_rank(J / scale[:, None, None], tol=1e-10) == d
    if np.any(cond_ok):
        out[cond_ok] = np.linalg.inv(J[cond_ok])
    return out


# --------------------------------------------------------------------------- posterior CRLB


def cv_transition(dt_s: float) -> np.ndarray:
    """CV transition F (6, 6) for state [e, n, u, ve, vn, vu]."""
    F = np.eye(6)
    F[:3, 3:] = np.eye(3) * dt_s
    return F


def cv_process_noise(dt_s: float, q_mps2: float) -> np.ndarray:
    """Exact discrete white-noise-acceleration Q (6, 6); ``q_mps2`` spectral density, m^2/s^3."""
    dt = float(dt_s)
    Q = np.zeros((6, 6))
    Q[:3, :3] = np.eye(3) * dt**3 / 3.0
    Q[:3, 3:] = Q[3:, :3] = np.eye(3) * dt**2 / 2.0
    Q[3:, 3:] = np.eye(3) * dt
    return q_mps2 * Q


@dataclass(frozen=True)
class PcrlbResult:
    """Posterior CRLB along a trajectory: times (K,) s, bound covariances (K, 6, 6), position RMSE bound (K,) m."""

    t_s: np.ndarray
    covariance: np.ndarray
    rmse_pos_m: np.ndarray
    rmse_vel_mps: np.ndarray


def posterior_crlb(
    site_or_sensors: Site | Iterable[Sensor],
    t_s,
    states_enu,
    q_mps2: float,
    prior_cov: np.ndarray | None = None,
    exclude: Sequence[str] = DEFAULT_EXCLUDE,
    use_pd: bool = True,
    sensor_of_row: Sequence[str] | None = None,
) -> PcrlbResult:
    """Recursive posterior CRLB (Tichavský 1998) of one trajectory under the CV model.

    ``t_s`` (K,) measurement times in seconds; ``states_enu`` (K, 6) true
    [e, n, u, ve, vn, vu] at those times; every sensor that sees the target at
    ``t_s[k]`` is taken to report then (pass the sensors' own report times to
    model asynchronous rates, or give ``sensor_of_row``: the one sensor id that
    reports at each row, e.g. the merged scan schedule of the site). ``prior_cov`` (6, 6) is the initial bound
    (default: 1e6 m^2 position, 1e4 m^2/s^2 velocity, i.e. nearly no prior).
    """
    t = np.asarray(t_s, float)
    X = np.asarray(states_enu, float).reshape(-1, 6)
    sensors = _sensors(site_or_sensors, exclude)
    P0 = np.diag([1e6] * 3 + [1e4] * 3) if prior_cov is None else np.asarray(prior_cov, float)
    J = np.linalg.inv(P0)
    covs = np.empty((t.size, 6, 6))
    for k in range(t.size):
        if k > 0:
            dt = t[k] - t[k - 1]
            if dt > 0:
                F = cv_transition(dt)
                J = np.linalg.inv(cv_process_noise(dt, q_mps2) + F @ np.linalg.inv(J) @ F.T)
        p = X[k : k + 1, :3]
        for s in sensors:
            if sensor_of_row is not None and s.id != sensor_of_row[k]:
                continue
            if not sensor_sees(s, p)[0]:
                continue
            H = state_jacobian(s, X[k : k + 1])[0]
            w = s.p_detect if use_pd else 1.0
            J = J + w * H.T @ np.linalg.solve(measurement_covariance(s), H)
        J = 0.5 * (J + J.T)
        covs[k] = np.linalg.inv(J)
    rp = np.sqrt(np.trace(covs[:, :3, :3], axis1=1, axis2=2))
    rv = np.sqrt(np.trace(covs[:, 3:, 3:], axis1=1, axis2=2))
    return PcrlbResult(t, covs, rp, rv)
