"""Simulated sensor reports from truth: RF DF, acoustic DOA, camera, radar, ADS-B.

Frame and units: ENU metres about the site origin, compass azimuth and
elevation in degrees, range m, time s, pixels for camera boxes (top-left
origin). Each sensor scans at ``t_k = phase_s + k * scan_period_s`` (phase from
``sensor.extra["phase_s"]``, default drawn from the sensor's stream), so
sensors are asynchronous. Per scan: each visible object is detected with the
modality's probability, measured with the site's Gaussian noise, and
``Poisson(clutter_per_scan)`` false reports fall uniformly in the field of
view / range. ``sensor.extra["dropouts"] = {"rate_per_min", "mean_s"}`` makes
the sensor silent for exponential-length spells.

Acoustic DOA has the propagation delay: a report at reception time ``t``
points where the drone was at emission time ``t_e`` solving
``t_e = t - |p(t_e) - s| / c`` (fixed-point iteration; it contracts by
``|v|/c`` per step). An object already flying when the scenario begins was
flying before it: the sound an array receives in the first ``r / c`` seconds
left it before ``t = 0``, at its starting state extrapolated back at its
starting velocity. (Without that prehistory an array 300 m from a drone hears
nothing of it for 0.9 s after the recording starts, which no deployment sees:
the arrays were listening before the tracker started.) An object that appears
later emits from its first sample on.

Confidence scores (Beta-distributed, mean ``mu``, concentration 12) follow the
paper's modality weaknesses: RF is lower for FHSS/encrypted links and absent for
autonomous drones with no link; acoustic falls with urban noise and range, and
is low for birds (no rotor harmonics); visual falls at night and in fog;
clutter draws from lower but overlapping distributions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from droneshield.core.angles import az_el_range_from_enu
from droneshield.core.frames import GeodeticOrigin, enu_to_geodetic
from droneshield.core.types import Sensor

from .environment import Environment

__all__ = [
    "OCCLUSION_P",
    "ObjectInfo",
    "RawDetection",
    "acoustic_emission_times",
    "acoustic_pd",
    "scan_times",
    "simulate_sensor",
]

OCCLUSION_P = 0.08  # camera occlusion probability per step (paper Section VI.B)
_KAPPA = 12.0
_ACOUSTIC_R50_M = {"rural": 700.0, "suburban": 450.0, "urban": 250.0}
_ACOUSTIC_MU = {"rural": 0.80, "suburban": 0.70, "urban": 0.50}
_VISUAL_MU = {("day", "clear"): 0.85, ("day", "rain"): 0.70, ("day", "fog"): 0.50,
              ("night", "clear"): 0.45, ("night", "rain"): 0.40, ("night", "fog"): 0.30}
_VISUAL_PD = {("day", "clear"): 1.0, ("day", "rain"): 0.85, ("day", "fog"): 0.6,
              ("night", "clear"): 0.55, ("night", "rain"): 0.45, ("night", "fog"): 0.35}


@dataclass
class ObjectInfo:
    """Per-object arrays the sensors need (n,): ``kind`` (drone/aircraft/bird),
    ``rf_link`` (standard/fhss/none), ``size_m`` physical span, ``ids`` truth ids,
    ``icao24``/``callsign`` (aircraft, else None)."""

    ids: np.ndarray
    kind: np.ndarray
    rf_link: np.ndarray
    size_m: np.ndarray
    icao24: np.ndarray
    callsign: np.ndarray


@dataclass
class RawDetection:
    """A detection before ids are given: dict of Detection fields plus ``truth_id``."""

    t: float
    fields: dict
    truth_id: str | None


def _beta(rng, mu, size=None):
    mu = np.clip(mu, 0.02, 0.98)
    return rng.beta(mu * _KAPPA, (1.0 - mu) * _KAPPA, size=size)


def scan_times(sensor: Sensor, duration_s: float, rng: np.random.Generator) -> np.ndarray:
    """Scan times (s) of ``sensor`` in [0, duration], with its phase and dropouts removed."""
    period = float(sensor.scan_period_s)
    phase = float(sensor.extra.get("phase_s", rng.uniform(0.0, period)))
    t = phase + period * np.arange(int(np.floor((duration_s - phase) / period)) + 1)
    t = t[(t >= 0) & (t <= duration_s + 1e-9)]
    drop = sensor.extra.get("dropouts")
    if drop:
        rate = float(drop.get("rate_per_min", 0.0)) / 60.0
        mean = float(drop.get("mean_s", 5.0))
        silent = np.zeros(t.size, dtype=bool)
        s = rng.exponential(1.0 / rate) if rate > 0 else np.inf
        while s < duration_s:
            length = rng.exponential(mean)
            silent |= (t >= s) & (t < s + length)
            s += length + rng.exponential(1.0 / rate)
        t = t[~silent]
    return t


def acoustic_emission_times(traj, sensor_pos, t_rx_s, c_mps: float, iterations: int = 8):
    """Emission times (n, m) for reception times ``t_rx_s`` (m,) at ``sensor_pos`` (ENU m).

    Solves ``t_e = t - |p(t_e) - s| / c`` per object by fixed-point iteration on
    the interpolated trajectory. Returns ``(t_e, pos_e, alive_e)``.
    """
    t_rx = np.asarray(t_rx_s, float)
    n = traj.position.shape[0]
    te = np.repeat(t_rx[None, :], n, axis=0)
    s = np.asarray(sensor_pos, float)
    for _ in range(iterations):
        pos, _, alive = _state_at_per_object(traj, te)
        rng_m = np.linalg.norm(pos - s, axis=-1)
        # where the object did not exist at the current guess, keep it (not the reception
        # time: the iteration would then alternate between the two, and an object that appears
        # mid-run would be heard at the instant it appears, r / c too early)
        te = np.where(np.isfinite(rng_m), t_rx[None, :] - rng_m / c_mps, te)
    pos, _, alive = _state_at_per_object(traj, te)
    return te, pos, alive


def _state_at_per_object(traj, t_nm):
    """Interpolated state at per-object times ``t_nm`` (n, m)."""
    t0 = traj.t_s[0]
    dt = traj.t_s[1] - traj.t_s[0]
    k = traj.t_s.size
    f = (t_nm - t0) / dt
    i0 = np.clip(np.floor(f).astype(int), 0, k - 1)
    i1 = np.clip(i0 + 1, 0, k - 1)
    w = np.clip(f - i0, 0.0, 1.0)[..., None]
    rows = np.arange(t_nm.shape[0])[:, None]
    P, V, A = traj.position, traj.velocity, traj.alive
    pos = P[rows, i0] * (1 - w) + P[rows, i1] * w
    vel = V[rows, i0] * (1 - w) + V[rows, i1] * w
    alive = A[rows, i0] & A[rows, i1] & (f >= -1e-9) & (f <= k - 1 + 1e-9)
    # before the first sample: an object alive at it was flying already, at its starting velocity
    before = (f < 0.0) & A[:, :1]
    if np.any(before):
        back = (t_nm - t0)[..., None] * V[:, None, 0]
        pos = np.where(before[..., None], P[:, None, 0] + back, pos)
        vel = np.where(before[..., None], V[:, None, 0], vel)
        alive = alive | before
    return pos, vel, alive


def acoustic_half_range_m(sensor: Sensor, env: Environment) -> float:
    """Range (m) at which an acoustic array detects with half its ``p_detect``: the
    sensor's ``pd_half_range_m`` where the site states it, else set by the ambient noise
    (rural 700 m, suburban 450 m, urban 250 m), at most ``max_range_m``."""
    if sensor.pd_half_range_m is not None:
        return float(sensor.pd_half_range_m)
    return float(min(_ACOUSTIC_R50_M[env.acoustic_noise], sensor.max_range_m))


def acoustic_pd(sensor: Sensor, range_m, env: Environment):
    """Acoustic detection probability at ``range_m``: ``p_detect`` times a logistic
    fall-off with 50 % point ``r50`` (:func:`acoustic_half_range_m`) and scale
    ``pd_falloff_m`` (default 0.1 r50); none beyond ``max_range_m`` (the caller's cut).
    The same law as :meth:`Sensor.log_detection_probability`."""
    r50 = acoustic_half_range_m(sensor, env)
    w = sensor.pd_falloff_m if sensor.pd_falloff_m is not None else 0.1 * r50
    return sensor.p_detect / (1.0 + np.exp((np.asarray(range_m, float) - r50) / w))


def simulate_sensor(sensor: Sensor, traj, info: ObjectInfo, env: Environment, duration_s: float,
                    rng: np.random.Generator, origin=None) -> list[RawDetection]:
    """All reports of one sensor over the run, as :class:`RawDetection` (time order)."""
    t = scan_times(sensor, duration_s, rng)
    if t.size == 0:
        return []
    s = sensor.position_array
    kind = info.kind
    if sensor.type == "acoustic":
        _, pos, alive = acoustic_emission_times(traj, s, t, sensor.speed_of_sound_mps)
    else:
        pos, _, alive = traj.state_at(t)
    az, el, rng_m = az_el_range_from_enu(pos - s)
    visible = alive & (rng_m <= sensor.max_range_m)
    n, m = visible.shape
    out: list[RawDetection] = []
    is_drone = (kind == "drone")[:, None]
    is_bird = (kind == "bird")[:, None]
    is_air = (kind == "aircraft")[:, None]
    u = rng.random((n, m))
    typ = sensor.type

    if typ == "rf":
        link = info.rf_link[:, None]
        pd = np.where(is_drone & (link != "none"), sensor.p_detect, 0.0)
        det = visible & (u < pd)
        mu = np.where(link == "fhss", 0.55, 0.85) * (1.0 - 0.2 * rng_m / sensor.max_range_m)
    elif typ == "acoustic":
        pd = acoustic_pd(sensor, rng_m, env) * np.where(is_air, 0.5, 1.0)
        det = visible & (u < pd)
        base = _ACOUSTIC_MU[env.acoustic_noise]
        r50 = acoustic_half_range_m(sensor, env)
        mu = np.where(is_drone, base * (1.0 - 0.3 * np.clip(rng_m / r50, 0, 1)), np.where(is_bird, 0.2, 0.3))
    elif typ == "radar":
        pd = sensor.p_detect * np.where(is_bird, 0.7, 1.0)
        pd = np.where(is_air, max(sensor.p_detect, 0.99), pd)
        det = visible & (u < pd) & (el > -1.0)
        mu = np.where(is_air, 0.95, np.where(is_bird, 0.5, 0.75))
    elif typ == "adsb":
        det = visible & is_air & (u < sensor.p_detect)
        mu = np.ones((n, m))
    elif typ == "camera":
        cam = sensor.camera_model()
        uv, front = cam.project(pos)
        pc = cam.to_camera(pos)
        depth = pc[..., 2]
        K = sensor.intrinsics
        # field of view on undistorted rays too, so a strong distortion cannot fold far-off-axis points back in
        with np.errstate(divide="ignore", invalid="ignore"):
            in_fov = (np.abs(pc[..., 0] / depth) <= 1.1 * max(K.cx, K.width - K.cx) / K.fx) & \
                     (np.abs(pc[..., 1] / depth) <= 1.1 * max(K.cy, K.height - K.cy) / K.fy)
        inimg = front & in_fov & cam.in_image(np.where(np.isfinite(uv), uv, -1.0))
        w_px = K.fx * info.size_m[:, None] / np.maximum(depth, 1e-6)
        key = (env.time_of_day, env.weather)
        pd = sensor.p_detect * _VISUAL_PD[key] * (1.0 - OCCLUSION_P)
        det = visible & inimg & (w_px >= float(sensor.min_object_px)) & (u < pd)
        mu = np.where(is_air, 0.9, np.where(is_bird, 0.7, 1.0)) * _VISUAL_MU[key]
    else:
        raise ValueError(f"sensor {sensor.id!r}: unknown type {typ!r}")

    mu = np.broadcast_to(mu, (n, m))
    idx_o, idx_s = np.nonzero(det)
    order = np.lexsort((idx_o, idx_s))
    idx_o, idx_s = idx_o[order], idx_s[order]
    k = idx_o.size
    conf = _beta(rng, mu[idx_o, idx_s], size=k) if k else np.zeros(0)
    if typ in ("rf", "acoustic", "radar"):
        a = np.mod(az[idx_o, idx_s] + rng.normal(0, sensor.sigma_az_deg or 0.0, k), 360.0)
        e = el[idx_o, idx_s]
        if sensor.sigma_el_deg is not None:
            e = np.clip(e + rng.normal(0, sensor.sigma_el_deg, k), -90.0, 90.0)
        r = rng_m[idx_o, idx_s]
        if typ == "radar":
            r = np.maximum(r + rng.normal(0, sensor.sigma_range_m, k), 0.1)
        for j in range(k):
            f = {"az_deg": float(a[j]), "confidence": float(conf[j])}
            if sensor.sigma_el_deg is not None:
                f["el_deg"] = float(e[j])
            if typ == "radar":
                f["range_m"] = float(r[j])
            out.append(RawDetection(float(t[idx_s[j]]), f, str(info.ids[idx_o[j]])))
    elif typ == "adsb":
        sig = sensor.sigma_pos_m or 0.5
        p = pos[idx_o, idx_s] + rng.normal(0, sig, (k, 3))  # GPS noise on the cooperative report
        geo = enu_to_geodetic(p, GeodeticOrigin(*origin)) if origin is not None else None
        for j in range(k):
            o = idx_o[j]
            f = {"confidence": 1.0, "icao24": info.icao24[o], "callsign": info.callsign[o]}
            if geo is not None:
                f.update(lat=float(geo[0][j]), lon=float(geo[1][j]), alt_m=float(geo[2][j]))
            else:
                f["position"] = tuple(float(x) for x in p[j])
            out.append(RawDetection(float(t[idx_s[j]]), f, str(info.ids[o])))
    else:  # camera
        sig = sensor.sigma_px or 1.0
        c = uv[idx_o, idx_s] + rng.normal(0, sig, (k, 2))
        w = w_px[idx_o, idx_s] * rng.uniform(0.95, 1.05, k)
        h = w * np.where(kind[idx_o] == "drone", 0.6, np.where(kind[idx_o] == "bird", 0.5, 0.35))
        truth_cls = kind[idx_o]
        flip = rng.random(k)
        cls = np.where(truth_cls == "drone", np.where(flip < 0.9, "drone", "bird"),
                       np.where(truth_cls == "bird", np.where(flip < 0.85, "bird", "drone"), "aircraft"))
        for j in range(k):
            f = {"bbox": (float(c[j, 0] - w[j] / 2), float(c[j, 1] - h[j] / 2), float(c[j, 0] + w[j] / 2),
                          float(c[j, 1] + h[j] / 2)), "confidence": float(conf[j]), "cls": str(cls[j])}
            out.append(RawDetection(float(t[idx_s[j]]), f, str(info.ids[idx_o[j]])))
    out.extend(_clutter(sensor, t, env, rng))
    return out


def _clutter(sensor: Sensor, t: np.ndarray, env: Environment, rng: np.random.Generator) -> list[RawDetection]:
    """Poisson(clutter_per_scan) false reports per scan, uniform in the field of view."""
    lam = float(sensor.clutter_per_scan)
    if lam <= 0 or sensor.type == "adsb":
        return []
    counts = rng.poisson(lam, t.size)
    k = int(counts.sum())
    times = np.repeat(t, counts)
    out: list[RawDetection] = []
    typ = sensor.type
    if typ == "camera":
        K = sensor.intrinsics
        cu, cv = rng.uniform(0, K.width, k), rng.uniform(0, K.height, k)
        w = rng.uniform(3.0, 30.0, k)
        conf = _beta(rng, 0.3 * _VISUAL_MU[(env.time_of_day, env.weather)] / 0.85 + 0.05, size=k)
        cls = np.where(rng.random(k) < 0.5, "drone", "bird")
        for j in range(k):
            out.append(RawDetection(float(times[j]), {"bbox": (float(cu[j] - w[j] / 2), float(cv[j] - w[j] / 4),
                                                               float(cu[j] + w[j] / 2), float(cv[j] + w[j] / 4)),
                                                      "confidence": float(conf[j]), "cls": str(cls[j])}, None))
        return out
    az = rng.uniform(0.0, 360.0, k)
    el = rng.uniform(0.0, 30.0 if typ == "radar" else 60.0, k)
    r = rng.uniform(50.0, sensor.max_range_m, k)
    mu = {"rf": 0.35, "acoustic": 0.35 if env.acoustic_noise == "urban" else 0.3, "radar": 0.35}[typ]
    conf = _beta(rng, mu, size=k)
    for j in range(k):
        f: dict = {"az_deg": float(az[j]), "confidence": float(conf[j])}
        if sensor.sigma_el_deg is not None:
            f["el_deg"] = float(el[j])
        if typ == "radar":
            f["range_m"] = float(r[j])
        out.append(RawDetection(float(times[j]), f, None))
    return out
