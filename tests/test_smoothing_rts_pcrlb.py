"""RTS baseline against filterpy; the smoothing PCRLB against the full-trajectory information matrix."""
import numpy as np
from _smoothing_helpers import passive_site, recording
from droneshield.tracking.motion import ConstantVelocity
from droneshield.tracking.smoothing import rts_smooth, rts_smooth_tracks
from filterpy.kalman import rts_smoother

from droneshield.evaluation.crlb import (
    measurement_covariance,
    posterior_crlb,
    state_jacobian,
)
from droneshield.evaluation.pcrlb import trajectory_pcrlb


def test_rts_equals_filterpy_rts_smoother_on_a_constant_step():
    rng = np.random.default_rng(0)
    cv = ConstantVelocity(0.7)
    dt = 0.5
    K = 30
    x = rng.normal(0, 10, (K, 6))
    A = rng.normal(0, 1, (K, 6, 6))
    P = A @ np.swapaxes(A, 1, 2) + np.eye(6)[None]
    F, Q = cv.transition([dt])[0], cv.process_noise([dt])[0]
    xs, Ps = rts_smooth(x, P, np.arange(K) * dt, cv)
    xf, Pf, _, _ = rts_smoother(x, P, np.broadcast_to(F, (K, 6, 6)), np.broadcast_to(Q, (K, 6, 6)))
    assert np.allclose(xs, xf, atol=1e-8) and np.allclose(Ps, Pf, atol=1e-8)


def test_rts_rows_keep_order_ids_and_detections():
    site = passive_site()
    _dets, _X, rows = recording(site, duration_s=5.0, seed=1)
    out = rts_smooth_tracks(rows, ConstantVelocity(1.0))
    assert [r.t for r in out] == [r.t for r in rows] and [r.detections for r in out] == [r.detections for r in rows]
    assert np.allclose(out[-1].state, rows[-1].state)  # the last row has no future: unchanged
    assert all(r.extra["rts"] for r in out)


def test_filtering_bound_equals_the_evaluation_posterior_crlb_for_cv():
    site = passive_site()
    dets, X, _rows = recording(site, duration_s=10.0, seed=2)
    t = np.array([d.t for d in dets])
    sched = [[d.sensor] for d in dets]
    mine = trajectory_pcrlb(site, t, X, sched, ConstantVelocity(1.0))
    theirs = posterior_crlb(site, t, X, 1.0, use_pd=False, sensor_of_row=[d.sensor for d in dets])
    assert np.allclose(mine.filter_cov, theirs.covariance, rtol=1e-6, atol=1e-9)


def test_smoothing_bound_is_the_diagonal_of_the_inverse_trajectory_information():
    site = passive_site()
    dets, X, _rows = recording(site, duration_s=4.0, seed=3)
    t = np.array([d.t for d in dets])
    cv = ConstantVelocity(1.0)
    B0 = np.diag([1e4] * 3 + [1e2] * 3)
    b = trajectory_pcrlb(site, t, X, [[d.sensor] for d in dets], cv, prior_cov=B0)
    K = len(t)
    J = np.zeros((6 * K, 6 * K))
    J[:6, :6] += np.linalg.inv(B0)
    sens = site.sensors_by_id()
    for k in range(K):
        H = state_jacobian(sens[dets[k].sensor], X[k:k + 1])[0]
        J[6 * k:6 * k + 6, 6 * k:6 * k + 6] += H.T @ np.linalg.solve(measurement_covariance(sens[dets[k].sensor]), H)
        if k:
            F, Q = cv.transition([t[k] - t[k - 1]])[0], cv.process_noise([t[k] - t[k - 1]])[0]
            Qi = np.linalg.inv(Q)
            G = np.hstack([-F, np.eye(6)])
            J[6 * (k - 1):6 * k + 6, 6 * (k - 1):6 * k + 6] += G.T @ Qi @ G
    C = np.linalg.inv(J)
    for k in (0, K // 2, K - 1):
        assert np.allclose(b.smooth_cov[k], C[6 * k:6 * k + 6, 6 * k:6 * k + 6], rtol=1e-5, atol=1e-8)
    assert np.all(b.smooth_rmse_pos_m <= b.filter_rmse_pos_m + 1e-9)
    assert np.isclose(b.smooth_rmse_pos_m[-1], b.filter_rmse_pos_m[-1])
