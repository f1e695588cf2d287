"""Small hand-built recordings for the smoothing tests (no simulator, no tracker needed).

Frame: ENU metres, m/s, seconds. A target follows a white-noise-acceleration
(CV) trajectory of known spectral density; sensors report in round robin;
bearings are the exact geometry plus Gaussian noise of the sensor's sigma
(acoustic bearings at the emission time). The "tracker rows" come from the
library's own EKF (one update per detection), so the smoother sees exactly
what it sees in production: filtered rows with detection ids.
"""
from __future__ import annotations

import numpy as np
from droneshield.core.angles import az_el_range_from_enu
from droneshield.core.types import Detection, Sensor, Site, TrackState
from droneshield.tracking.filters import EKF
from droneshield.tracking.measurements import acoustic_delay_s, measurement_for
from droneshield.tracking.motion import ConstantVelocity


def passive_site(rf_el=False):
    """Three RF direction finders (az only unless ``rf_el``) and one acoustic az/el array."""
    return Site(sensors=(
        Sensor("rf1", "rf", (0.0, 0.0, 2.0), sigma_az_deg=1.0, sigma_el_deg=1.0 if rf_el else None),
        Sensor("rf2", "rf", (800.0, 0.0, 2.0), sigma_az_deg=1.0, sigma_el_deg=1.0 if rf_el else None),
        Sensor("rf3", "rf", (400.0, 700.0, 2.0), sigma_az_deg=1.0, sigma_el_deg=1.0 if rf_el else None),
        Sensor("ac1", "acoustic", (300.0, 300.0, 1.0), sigma_az_deg=2.0, sigma_el_deg=2.0),
    ))


def cv_truth(t_s, x0, q_mps2, rng):
    """Exact discrete CV trajectory (K, 6) at times ``t_s``."""
    cv = ConstantVelocity(q_mps2)
    X = np.empty((len(t_s), 6))
    X[0] = x0
    for k in range(1, len(t_s)):
        dt = t_s[k] - t_s[k - 1]
        F, Q = cv.transition([dt])[0], cv.process_noise([dt])[0]
        X[k] = F @ X[k - 1] + np.linalg.cholesky(Q + 1e-15 * np.eye(6)) @ rng.standard_normal(6)
    return X


def observe(sensor: Sensor, x, t, det_id, rng, bias_deg=0.0, outlier=False):
    """One noisy detection of state ``x`` (6,) at time ``t``."""
    p = np.asarray(x[:3], float)
    if sensor.type == "acoustic":
        tau = float(acoustic_delay_s(np.asarray(x, float)[None], sensor.position_array[None], sensor.speed_of_sound_mps)[0])
        p = p - np.asarray(x[3:], float) * tau
    az, el, _rng_m = az_el_range_from_enu(p - sensor.position_array)
    az = float(az) + bias_deg + rng.normal(0.0, sensor.sigma_az_deg)
    if outlier:
        az = rng.uniform(0.0, 360.0)
    kw = {}
    if sensor.sigma_el_deg is not None:
        kw["el_deg"] = float(el) + rng.normal(0.0, sensor.sigma_el_deg)
    return Detection(t=float(t), sensor=sensor.id, id=det_id, az_deg=az % 360.0, **kw)


def recording(site, duration_s=30.0, dt_s=0.25, q_mps2=1.0, seed=0, x0=(300.0, 250.0, 80.0, 6.0, 3.0, 0.0),
              bias_deg=None, outlier_fraction=0.0, track_id=1, id_offset=0, sensors=None):
    """(detections, truth (K, 6) at the detection times, EKF rows) of one target.

    ``bias_deg``: {sensor id: azimuth bias}; ``outlier_fraction``: share of bearings
    replaced by uniform ones; ``sensors``: ids reporting in round robin (default all).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, dt_s)
    X = cv_truth(t, np.asarray(x0, float), q_mps2, rng)
    ids = list(sensors or site.sensor_ids)
    sens = site.sensors_by_id()
    dets = []
    for k, tk in enumerate(t):
        s = sens[ids[k % len(ids)]]
        b = (bias_deg or {}).get(s.id, 0.0)
        dets.append(observe(s, X[k], tk, id_offset + k, rng, b, rng.random() < outlier_fraction))
    rows = ekf_rows(site, dets, X[0], q_mps2, track_id)
    return dets, X, rows


def ekf_rows(site, dets, x_init, q_mps2, track_id=1, init_sigma=(30.0, 30.0, 30.0, 5.0, 5.0, 5.0), seed=99):
    """The library EKF over ``dets`` (one update each), started near ``x_init``: TrackState rows."""
    rng = np.random.default_rng(seed)
    ekf, cv = EKF(), ConstantVelocity(q_mps2)
    P = np.diag(np.square(init_sigma))[None]
    x = (np.asarray(x_init, float) + rng.normal(0, 1, 6) * np.asarray(init_sigma) * 0.5)[None]
    sens = site.sensors_by_id()
    rows, t_prev = [], dets[0].t
    for d in dets:
        x, P = ekf.predict(cv, x, P, np.array([d.t - t_prev]))
        model, z = measurement_for(sens[d.sensor], [d])
        u = ekf.update(model, x, P, z)
        x, P = u.x, u.P
        t_prev = d.t
        rows.append(TrackState(t=d.t, track=track_id, status="confirmed", position=tuple(x[0, :3]),
                               velocity=tuple(x[0, 3:]), covariance=tuple(map(tuple, P[0])),
                               detections=(d.id,), sensors=(d.sensor,)))
    return rows


def errors(rows, truth):
    """Position errors (K, 3) and state errors (K, 6) of rows against truth at the same times."""
    X = np.array([r.state for r in rows])
    return X[:, :3] - truth[:, :3], X - truth
