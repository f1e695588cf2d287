"""Small hand-built scenarios for the tracker tests (no simulator needed).

Frame: ENU metres about the site origin; targets move at constant velocity;
angles are generated from the exact geometry (acoustic bearings at the
emission time) plus Gaussian noise of the sensor's sigma.
"""
from __future__ import annotations

import numpy as np
from droneshield.core.angles import az_el_range_from_enu
from droneshield.core.types import Detection, Sensor, Site


def radar(sid="r1", pos=(0.0, 0.0, 0.0), pd=0.999, clutter=0.0, max_range_m=3000.0):
    return Sensor(sid, "radar", pos, sigma_az_deg=0.3, sigma_el_deg=0.3, sigma_range_m=3.0, p_detect=pd,
                  clutter_per_scan=clutter, max_range_m=max_range_m)


def rf(sid, pos, sigma=1.0, el=False, pd=0.95, max_range_m=3000.0):
    return Sensor(sid, "rf", pos, sigma_az_deg=sigma, sigma_el_deg=(sigma if el else None), p_detect=pd,
                  max_range_m=max_range_m)


def acoustic(sid, pos, sigma=2.0, pd=0.9, max_range_m=3000.0):
    return Sensor(sid, "acoustic", pos, sigma_az_deg=sigma, sigma_el_deg=sigma, p_detect=pd, max_range_m=max_range_m)


def passive_site():
    """Three azimuth-only RF sensors and two acoustic az/el arrays around a 1.5 km box."""
    return Site(sensors=(
        rf("rf1", (0.0, 0.0, 2.0)), rf("rf2", (1500.0, 0.0, 2.0)), rf("rf3", (700.0, 1300.0, 2.0)),
        acoustic("ac1", (300.0, 500.0, 1.0)), acoustic("ac2", (1100.0, 600.0, 1.0)),
    ))


def observe(sensor: Sensor, p: np.ndarray, v: np.ndarray, t: float, rng, noise=True):
    """Measurement fields of a target at position p (ENU m, time t) moving at v, or None if out of range."""
    s = sensor.position_array
    q = np.asarray(p, float)
    if sensor.type == "acoustic":  # emission time: |p(t - tau) - s| = c tau
        tau = 0.0
        for _ in range(8):
            tau = np.linalg.norm(q - v * tau - s) / sensor.speed_of_sound_mps
        q = q - v * tau
    az, el, r = az_el_range_from_enu(q - s)
    if r > sensor.max_range_m:
        return None
    k = 1.0 if noise else 0.0
    out = {"az_deg": float((az + k * rng.normal() * sensor.sigma_az_deg) % 360.0)}
    if sensor.sigma_el_deg is not None:
        out["el_deg"] = float(el + k * rng.normal() * sensor.sigma_el_deg)
    if sensor.sigma_range_m is not None:
        out["range_m"] = float(r + k * rng.normal() * sensor.sigma_range_m)
    return out


def simulate(site: Site, targets, duration_s, period_s=1.0, clutter=0, seed=0, start=None, stop=None, offsets=None):
    """Detections of constant-velocity ``targets`` [(p0, v), ...] by every sensor.

    Each sensor scans every ``period_s`` from its own phase offset (asynchronous);
    ``clutter`` false detections per scan, uniform in the sensor's measurement space;
    ``start``/``stop`` (dict sensor id -> s) limit when a sensor reports.
    Returns detections sorted by time, ids unique strings.
    """
    rng = np.random.default_rng(seed)
    dets = []
    for k, s in enumerate(site.sensors):
        off = offsets[k] if offsets is not None else rng.uniform(0.0, period_s)
        t0 = (start or {}).get(s.id, 0.0)
        t1 = (stop or {}).get(s.id, duration_s)
        for t in np.arange(off, duration_s, period_s):
            if not (t0 <= t < t1):
                continue
            for j, (p0, v) in enumerate(targets):
                p = np.asarray(p0, float) + np.asarray(v, float) * t
                if rng.random() > s.p_detect:
                    continue
                fields = observe(s, p, np.asarray(v, float), t, rng)
                if fields is not None:
                    dets.append(Detection(t=float(t), sensor=s.id, id=f"{s.id}-{t:.3f}-{j}", **fields))
            for c in range(clutter):
                f = {"az_deg": float(rng.uniform(0, 360))}
                if s.sigma_el_deg is not None:
                    f["el_deg"] = float(rng.uniform(0, 45))
                if s.sigma_range_m is not None:
                    f["range_m"] = float(rng.uniform(50, s.max_range_m))
                dets.append(Detection(t=float(t), sensor=s.id, id=f"{s.id}-{t:.3f}-c{c}", **f))
    dets.sort(key=lambda d: (d.t, d.sensor))
    return dets


def by_time(dets):
    """Batches of detections sharing one time stamp, in time order."""
    out = {}
    for d in dets:
        out.setdefault(d.t, []).append(d)
    return [out[t] for t in sorted(out)]
