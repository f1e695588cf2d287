"""EKF and UKF: the same numbers as filterpy's reference filters, Joseph-form
covariances that stay symmetric positive definite, jitter only when S cannot
be factored, statistically consistent on Monte Carlo runs (NEES and NIS inside
their chi-square intervals) and fast when vectorised over 1,000 tracks."""

import time

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter
from scipy.stats import binom, chi2

from droneshield.tracking.filters import EKF, UKF, cholesky_with_jitter, filter_from_config
from droneshield.tracking.measurements import AcousticAzElModel, AzElModel, AzElRangeModel, AzimuthModel, PositionModel
from droneshield.tracking.motion import ConstantAcceleration, ConstantVelocity


def spd(rng, d, scale=1.0):
    A = rng.normal(size=(d, d))
    return scale * (A @ A.T + d * np.eye(d))


def test_ekf_equals_filterpy_kalman_filter_on_a_linear_position_update():
    rng = np.random.default_rng(1)
    x = np.array([100.0, 200.0, 50.0, 5.0, -3.0, 1.0])
    P = spd(rng, 6, 20.0)
    cv = ConstantVelocity(1.3)
    z = np.array([103.0, 195.0, 52.0])
    kf = KalmanFilter(6, 3)
    kf.x, kf.P = x.copy(), P.copy()
    kf.F, kf.Q = cv.transition(np.array([0.8]))[0], cv.process_noise(np.array([0.8]))[0]
    kf.H, kf.R = np.hstack([np.eye(3), np.zeros((3, 3))]), 4.0 * np.eye(3)
    kf.predict()
    kf.update(z)
    ekf = EKF()
    xp, Pp = ekf.predict(cv, x[None], P[None], np.array([0.8]))
    res = ekf.update(PositionModel(2.0), xp, Pp, z[None])
    np.testing.assert_allclose(res.x[0], kf.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.P[0], kf.P, rtol=0, atol=1e-9)
    assert res.log_likelihood[0] == pytest.approx(kf.log_likelihood, abs=1e-9)
    assert res.nis[0] == pytest.approx(float(kf.y @ np.linalg.solve(kf.S, kf.y)), abs=1e-9)


def test_ekf_equals_filterpy_extended_kalman_filter_on_a_radar_update():
    rng = np.random.default_rng(2)
    model = AzElRangeModel([10.0, -20.0, 3.0], 0.5, 0.7, 4.0)
    x = np.array([800.0, 600.0, 120.0, 5.0, -3.0, 1.0])
    P = spd(rng, 6, 10.0)
    z = model.h(x[None]) + np.array([[0.004, -0.003, 6.0]])
    ref = ExtendedKalmanFilter(6, 3)
    ref.x, ref.P, ref.R = x.copy(), P.copy(), model.R()[0]

    def residual(a, b):
        return model.residual(a[None], b[None])[0]

    ref.update(z[0], lambda s: model.jacobian(s[None])[0], lambda s: model.h(s[None])[0], residual=residual)
    res = EKF().update(model, x[None], P[None], z)
    np.testing.assert_allclose(res.x[0], ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.P[0], ref.P, rtol=0, atol=1e-9)


def test_ukf_equals_filterpy_ukf_with_circular_mean_and_wrapped_residual():
    rng = np.random.default_rng(3)
    # Target almost due north of the sensor, so azimuth sigma points straddle 0/2 pi.
    model = AzElRangeModel([0.0, 0.0, 0.0], 0.5, 0.5, 3.0)
    x = np.array([0.5, 900.0, 120.0, 5.0, -3.0, 1.0])
    P = spd(rng, 6, 30.0)
    z = model.h(x[None]) + np.array([[-0.002, 0.001, 4.0]])
    pts = MerweScaledSigmaPoints(6, alpha=1.0, beta=2.0, kappa=0.0)

    def z_mean(sig, Wm):
        s, c = Wm @ np.sin(sig[:, :2]), Wm @ np.cos(sig[:, :2])
        return np.array([np.arctan2(s[0], c[0]), np.arctan2(s[1], c[1]), Wm @ sig[:, 2]])

    ref = UnscentedKalmanFilter(
        6,
        3,
        1.0,
        hx=lambda s: model.h(s[None])[0],
        fx=lambda s, dt: s,
        points=pts,
        z_mean_fn=z_mean,
        residual_z=lambda a, b: model.residual(a[None], b[None])[0],
    )
    ref.x, ref.P, ref.R = x.copy(), P.copy(), model.R()[0]
    ref.sigmas_f = pts.sigma_points(ref.x, ref.P)
    ref.update(z[0])
    res = UKF().update(model, x[None], P[None], z)
    np.testing.assert_allclose(res.x[0], ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.P[0], ref.P, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.S[0], ref.S, rtol=0, atol=1e-9)


@pytest.mark.parametrize("filt", [EKF(), UKF()], ids=["ekf", "ukf"])
def test_update_of_a_nine_state_ca_track_uses_only_the_kinematic_part(filt):
    rng = np.random.default_rng(4)
    x = rng.normal(size=(5, 9)) * 100
    P = np.stack([spd(rng, 9) for _ in range(5)])
    xp, Pp = filt.predict(ConstantAcceleration(1.0), x, P, np.full(5, 0.5))
    res = filt.update(PositionModel(1.0), xp, Pp, xp[:, :3] + 1.0)
    assert res.x.shape == (5, 9) and res.P.shape == (5, 9, 9)
    assert np.all(np.linalg.eigvalsh(res.P)[:, 0] > 0)


def test_cholesky_jitter_is_added_only_to_rows_that_need_it_and_reported():
    good = np.diag([4.0, 1.0])
    bad = np.array([[1.0, 1.0], [1.0, 1.0 - 1e-17]])  # singular to working precision
    L, jitter = cholesky_with_jitter(np.stack([good, bad, good]))
    assert jitter[0] == 0.0 and jitter[2] == 0.0 and jitter[1] > 0.0
    np.testing.assert_allclose(L[0] @ L[0].T, good)
    np.testing.assert_allclose(L[1] @ L[1].T, bad + jitter[1] * np.eye(2), rtol=1e-12)
    assert jitter[1] < 1e-9  # tiny compared with the matrix scale of 1


def simulate_cv(rng, n_runs, n_steps, dt, q, x0):
    """CV truths driven by the model's own exact discrete noise, all runs at once."""
    cv = ConstantVelocity(q)
    F, Q = cv.transition(np.array([dt]))[0], cv.process_noise(np.array([dt]))[0]
    Lq = np.linalg.cholesky(Q)
    xs = [np.broadcast_to(x0, (n_runs, 6)).copy()]
    for _ in range(n_steps):
        xs.append(xs[-1] @ F.T + rng.normal(size=(n_runs, 6)) @ Lq.T)
    return cv, np.stack(xs[1:])  # (steps, runs, 6)


def chi2_mean_interval(dof, n_runs, level=0.95):
    """Two-sided interval of the average of n_runs chi-square(dof) variables."""
    a = (1 - level) / 2
    return chi2.ppf(a, dof * n_runs) / n_runs, chi2.ppf(1 - a, dof * n_runs) / n_runs


def run_consistency(filt, sensors, n_runs=100, n_steps=40, dt=1.0, q=0.5, seed=7):
    rng = np.random.default_rng(seed)
    x0 = np.array([1200.0, 900.0, 150.0, -8.0, 5.0, 0.5])
    cv, truth = simulate_cv(rng, n_runs, n_steps, dt, q, x0)
    P0 = np.diag([40.0, 40.0, 20.0, 3.0, 3.0, 1.0]) ** 2
    x = x0 + rng.normal(size=(n_runs, 6)) @ np.linalg.cholesky(P0).T
    P = np.broadcast_to(P0, (n_runs, 6, 6)).copy()
    nees, nis = [], []
    for k in range(n_steps):
        x, P = filt.predict(cv, x, P, np.full(n_runs, dt))
        nis_k = 0.0
        for model in sensors:
            zt = model.h(truth[k])
            z = zt + rng.normal(size=zt.shape) * np.sqrt(np.diagonal(model.R()[0]))
            res = filt.update(model, x, P, z)
            x, P = res.x, res.P
            nis_k = nis_k + res.nis
        e = truth[k] - x
        nees.append(np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0]))
        nis.append(nis_k)
    return np.array(nees), np.array(nis)  # (steps, runs)


@pytest.mark.parametrize("filt", [EKF(), UKF()], ids=["ekf", "ukf"])
@pytest.mark.parametrize("scenario", ["radar", "two_az_el"])
def test_nees_and_nis_lie_in_their_95_percent_chi_square_intervals(filt, scenario):
    if scenario == "radar":
        sensors = [AzElRangeModel([0.0, 0.0, 5.0], 0.3, 0.3, 5.0)]
    else:
        sensors = [AzElModel([0.0, 0.0, 2.0], 0.3, 0.3), AzElModel([1500.0, -200.0, 2.0], 0.3, 0.3)]
    n_runs, n_steps = 100, 40
    nees, nis = run_consistency(filt, sensors, n_runs=n_runs, n_steps=n_steps)
    nis_dof = sum(m.dim for m in sensors)
    lo, hi = chi2_mean_interval(6, n_runs)
    lo_z, hi_z = chi2_mean_interval(nis_dof, n_runs)
    mean_nees, mean_nis = nees.mean(axis=1), nis.mean(axis=1)
    # A consistent filter leaves a step outside its 95 % interval with p = 0.05;
    # allow as many misses as a binomial(n_steps, 0.05) gives at the 99.9 % point.
    allowed = binom.ppf(0.999, n_steps, 0.05)
    outside_nees = np.sum((mean_nees < lo) | (mean_nees > hi))
    outside_nis = np.sum((mean_nis < lo_z) | (mean_nis > hi_z))
    assert outside_nees <= allowed, f"NEES outside [{lo:.2f}, {hi:.2f}] at {outside_nees} steps: {mean_nees.round(2)}"
    assert outside_nis <= allowed, f"NIS outside [{lo_z:.2f}, {hi_z:.2f}] at {outside_nis} steps: {mean_nis.round(2)}"
    # And the grand mean over every step and run is near the state dimension.
    lo_all, hi_all = chi2_mean_interval(6, n_runs * n_steps, level=0.999)
    assert lo_all * 0.95 < nees.mean() < hi_all * 1.05


def test_filters_are_built_by_name_and_unknown_names_are_rejected():
    assert isinstance(filter_from_config("ekf"), EKF)
    ukf = filter_from_config({"name": "ukf", "alpha": 0.5})
    assert isinstance(ukf, UKF) and ukf.alpha == 0.5
    with pytest.raises(ValueError, match="unknown filter 'kalman'"):
        filter_from_config("kalman")


def test_one_vectorised_ekf_predict_and_update_of_1000_tracks_costs_far_less_than_1000_single_ones():
    # The hot path is vectorised over tracks: one call on 1,000 tracks against 1,000 calls
    # on one (the per-pair Python loop it replaces). A ratio, not an absolute time: the
    # machines are shared and their speed varies (about 6 ms for the batch and 0.56 s for the loop on the dev box).
    rng = np.random.default_rng(5)
    n = 1000
    x = np.concatenate([rng.normal(0, 1000, (n, 3)), rng.normal(0, 10, (n, 3))], -1)
    P = np.stack([spd(rng, 6, 10.0) for _ in range(n)])
    pos = rng.normal(0, 10, (n, 3))
    model = AzElRangeModel(pos, 0.5, 0.5, 3.0)
    z = model.h(x)
    cv, ekf, dt = ConstantVelocity(1.0), EKF(), np.full(n, 0.5)
    singles = [AzElRangeModel(pos[i:i + 1], 0.5, 0.5, 3.0) for i in range(n)]

    def batch():
        xp, Pp = ekf.predict(cv, x, P, dt)
        ekf.update(model, xp, Pp, z)

    def loop():
        for i in range(n):
            xp, Pp = ekf.predict(cv, x[i:i + 1], P[i:i + 1], dt[i:i + 1])
            ekf.update(singles[i], xp, Pp, z[i:i + 1])

    def best(f, k):
        # Best of several runs: the machine is shared, the best one measures the code.
        out = []
        for _ in range(k):
            t0 = time.perf_counter()
            f()
            out.append(time.perf_counter() - t0)
        return min(out)

    t_batch, t_loop = best(batch, 15), best(loop, 3)
    assert t_batch * 10.0 < t_loop, f"batch {t_batch * 1e3:.2f} ms, loop {t_loop * 1e3:.2f} ms"
    assert t_batch < 0.05, f"batch {t_batch * 1e3:.2f} ms"


def test_acoustic_delay_model_tracks_a_fast_drone_that_the_no_delay_model_loses():
    # Two acoustic arrays hear a 36 m/s drone ~1 km away: sound is ~1.5-3 s old,
    # so the DOA points ~50-100 m behind the drone. The delay model must stay
    # consistent; treating the lag as noise must not.
    c, n_runs, n_steps, dt = 343.0, 100, 30, 1.0
    sensors = [np.array([0.0, 0.0, 1.5]), np.array([600.0, -100.0, 1.5])]
    x0 = np.array([-400.0, 700.0, 60.0, 35.0, -10.0, 0.5])

    def truth_pos(t):
        return x0[:3] + x0[3:] * t

    def heard_angles(t, s):
        """DOA of the sound emitted at t - tau, tau by fixed-point iteration on the true path."""
        tau = 0.0
        for _ in range(60):
            tau = np.linalg.norm(truth_pos(t - tau) - s) / c
        d = truth_pos(t - tau) - s
        return np.array([np.arctan2(d[0], d[1]) % (2 * np.pi), np.arctan2(d[2], np.hypot(d[0], d[1]))])

    def run(make_model):
        rng = np.random.default_rng(3)
        P0 = np.diag([30.0, 30.0, 15.0, 3.0, 3.0, 1.0]) ** 2
        x = x0 + rng.normal(size=(n_runs, 6)) @ np.linalg.cholesky(P0).T
        P = np.broadcast_to(P0, (n_runs, 6, 6)).copy()
        ekf, cv = EKF(), ConstantVelocity(0.05)
        nees, nis = [], []
        for k in range(1, n_steps + 1):
            t = k * dt
            x, P = ekf.predict(cv, x, P, np.full(n_runs, dt))
            nis_k = 0.0
            for s in sensors:
                z = heard_angles(t, s) + rng.normal(size=(n_runs, 2)) * np.radians(1.0)
                r = ekf.update(make_model(s), x, P, z)
                x, P, nis_k = r.x, r.P, nis_k + r.nis
            e = np.concatenate([truth_pos(t), x0[3:]]) - x
            nees.append(np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0]))
            nis.append(nis_k)
        rmse = np.sqrt(np.mean(np.sum((x[:, :3] - truth_pos(n_steps * dt)) ** 2, 1)))
        return np.mean(nees), np.mean(nis), rmse

    nees_d, nis_d, rmse_d = run(lambda s: AcousticAzElModel(s, 1.0, 1.0, c))
    nees_p, _, rmse_p = run(lambda s: AzElModel(s, 1.0, 1.0))
    dof_total = n_runs * n_steps
    hi_nees = chi2.ppf(0.975, 6 * dof_total) / dof_total
    lo_nis, hi_nis = chi2_mean_interval(4, dof_total)
    # The truth flies straight (no process noise) while the filter allows q = 0.05,
    # so the delay model's NEES may sit below 6 but never above its upper bound.
    assert nees_d < hi_nees, nees_d
    assert lo_nis < nis_d < hi_nis, nis_d
    assert nees_p > 10 * hi_nees, nees_p  # the lag is a bias, not noise
    assert rmse_d < 0.25 * rmse_p, (rmse_d, rmse_p)


def test_an_indefinite_innovation_covariance_is_repaired_and_the_update_stays_finite():
    # A covariance with a negative eigenvalue (e.g. corrupted upstream) still
    # yields a finite update with a factorable S; the loading is reported.
    P = np.diag([100.0, 100.0, 100.0, 4.0, 4.0, 4.0])
    P[0, 0] = -50.0
    res = EKF().update(PositionModel(0.01), np.zeros((1, 6)), P[None], np.array([[1.0, 2.0, 3.0]]))
    assert res.jitter[0] >= 50.0 - 1e-4
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.log_likelihood))
    np.linalg.cholesky(res.S)


@pytest.mark.parametrize("filt", [EKF(), UKF()], ids=["ekf", "ukf"])
def test_passive_only_filtering_is_consistent_with_true_sound_propagation(filt):
    # Three RF azimuth-only sensors and two acoustic az/el arrays, no range. The
    # drone's path has white-noise acceleration; the acoustic DOA is computed from
    # where the drone really was when the sound left it (fixed point on the true
    # path), so the delay model's constant-velocity assumption is itself tested.
    c, n_runs, n_steps, dt, q, h = 343.0, 60, 40, 1.0, 0.3, 0.05
    rng = np.random.default_rng(21)
    cv = ConstantVelocity(q)
    F, Q = cv.transition(np.array([h]))[0], cv.process_noise(np.array([h]))[0]
    t0 = -10.0  # start early so that sound emitted before t = 0 exists
    n_fine = int(round((n_steps * dt - t0) / h)) + 1
    X = np.empty((n_fine, n_runs, 6))
    X[0] = np.array([-300.0, 900.0, 80.0, 12.0, -6.0, 0.3])
    Lq = np.linalg.cholesky(Q)
    for k in range(1, n_fine):
        X[k] = X[k - 1] @ F.T + rng.normal(size=(n_runs, 6)) @ Lq.T
    runs = np.arange(n_runs)

    def pos_at(t):  # (n_runs,) times -> true positions, linear between fine samples
        f = (t - t0) / h
        i = np.clip(np.floor(f).astype(int), 0, n_fine - 2)
        a = (f - i)[:, None]
        return X[i, runs, :3] * (1 - a) + X[i + 1, runs, :3] * a

    def state_at(t):
        return X[int(round((t - t0) / h))]

    def angles(d):
        return np.stack(
            [np.arctan2(d[:, 0], d[:, 1]) % (2 * np.pi), np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))], -1
        )

    rf = [np.array([0.0, 0.0, 2.0]), np.array([1200.0, 300.0, 2.0]), np.array([400.0, 1500.0, 2.0])]
    acoustic = [np.array([200.0, 400.0, 1.5]), np.array([-500.0, 1200.0, 1.5])]
    sig_rf, sig_ac = 2.0, 3.0
    P0 = np.diag([60.0, 60.0, 30.0, 4.0, 4.0, 1.0]) ** 2
    x = state_at(0.0) + rng.normal(size=(n_runs, 6)) @ np.linalg.cholesky(P0).T
    P = np.broadcast_to(P0, (n_runs, 6, 6)).copy()
    nees, nis = [], []
    for k in range(1, n_steps + 1):
        t = k * dt
        x, P = filt.predict(cv, x, P, np.full(n_runs, dt))
        nis_k = 0.0
        for s in rf:
            z = angles(pos_at(np.full(n_runs, t)) - s)[:, :1] + rng.normal(size=(n_runs, 1)) * np.radians(sig_rf)
            r = filt.update(AzimuthModel(s, sig_rf), x, P, z)
            x, P, nis_k = r.x, r.P, nis_k + r.nis
        for s in acoustic:
            tau = np.zeros(n_runs)
            for _ in range(50):
                tau = np.linalg.norm(pos_at(t - tau) - s, axis=1) / c
            z = angles(pos_at(t - tau) - s) + rng.normal(size=(n_runs, 2)) * np.radians(sig_ac)
            r = filt.update(AcousticAzElModel(s, sig_ac, sig_ac, c), x, P, z)
            x, P, nis_k = r.x, r.P, nis_k + r.nis
        e = state_at(t) - x
        nees.append(np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0]))
        nis.append(nis_k)
    mean_nees, mean_nis = np.mean(nees, axis=1), np.mean(nis, axis=1)
    lo, hi = chi2_mean_interval(6, n_runs)
    lo_z, hi_z = chi2_mean_interval(3 * 1 + 2 * 2, n_runs)
    allowed = binom.ppf(0.999, n_steps, 0.05)
    assert np.sum((mean_nees < lo) | (mean_nees > hi)) <= allowed, mean_nees.round(2)
    assert np.sum((mean_nis < lo_z) | (mean_nis > hi_z)) <= allowed, mean_nis.round(2)


def _height_posterior_on_a_grid(model, x, P, z, sigma_el_rad):
    """Exact posterior of the height alone (horizontal state and velocity held at x)."""
    h = np.linspace(-500.0, 900.0, 140001)
    xs = np.repeat(x[None], h.size, 0)
    xs[:, 2] = h
    r = model.residual(np.repeat(z[None], h.size, 0), model.h(xs))
    sig = np.sqrt(np.diag(model.R()[0]))
    logp = -0.5 * ((h - x[2]) ** 2 / P[2, 2] + np.sum((r / sig) ** 2, axis=1))
    w = np.exp(logp - logp.max())
    w /= w.sum()
    mean = float(w @ h)
    return h[np.argmax(logp)], mean, float(np.sqrt(w @ (h - mean) ** 2))


def test_ekf_iterates_an_elevation_update_of_a_diffuse_height_to_the_exact_posterior():
    # An azimuth-only track: horizontal position known to 1 m, height at its prior
    # (60 +- 150 m). An array 97 m away horizontally reports 66.7 deg of elevation
    # (the drone is at 225 m). Over the prior the elevation spans +-57 deg: the
    # one-step EKF, linearised at 60 m, stops far short with a covariance from the
    # wrong slope; the iterated update reaches the posterior mode, and its
    # covariance (the slope there) matches the exact posterior's spread.
    model = AzElModel([0.0, 0.0, 0.0], 1.0, 2.0)
    x = np.array([97.0, 0.0, 60.0, 0.0, 0.0, 0.0])
    P = np.diag([1.0, 1.0, 150.0**2, 1.0, 1.0, 1.0])
    truth = x.copy()
    truth[2] = 225.0
    z = model.h(truth[None])  # azimuth of the track, elevation 66.7 deg
    mode, mean, sd = _height_posterior_on_a_grid(model, x, P, z[0], np.deg2rad(2.0))
    one_step = EKF(iterate_spread_rad=None).update(model, x[None], P[None], z)
    it = EKF().update(model, x[None], P[None], z)
    # one step: 80 m short (3.7 posterior sigmas), claiming a third of the spread
    assert abs(one_step.x[0, 2] - mode) > 3 * sd
    assert np.sqrt(one_step.P[0, 2, 2]) < 0.5 * sd
    assert it.x[0, 2] == pytest.approx(mode, abs=0.05 * sd)
    assert np.sqrt(it.P[0, 2, 2]) == pytest.approx(sd, rel=0.25)
    # the likelihood is the Laplace one at the mode; the gate's (at most 3 iterations)
    # is the same to 1e-3
    y0, S0 = EKF().innovation(model, x[None], P[None], z)
    yl, Sl = EKF().refine_innovation(model, x[None], P[None], z, y0, S0)
    np.testing.assert_allclose(it.innovation, yl, rtol=1e-3)
    np.testing.assert_allclose(it.S, Sl, rtol=1e-3)
    assert it.nis[0] == pytest.approx(float(it.innovation[0] @ np.linalg.solve(it.S[0], it.innovation[0])))
    assert it.nis[0] == pytest.approx(float(yl[0] @ np.linalg.solve(Sl[0], yl[0])), rel=1e-3)
    np.testing.assert_allclose(EKF(laplace_likelihood=False).update(model, x[None], P[None], z).log_likelihood,
                               one_step.log_likelihood)
    assert np.all(np.linalg.eigvalsh(it.P[0]) > 0)


def _log_marginal_on_a_grid(model, x, P, z):
    """log p(z) with the height integrated exactly (horizontal state held at x), az/el in rad."""
    h = np.linspace(-1500.0, 2500.0, 400001)
    xs = np.repeat(x[None], h.size, 0)
    xs[:, 2] = h
    r = model.residual(np.repeat(z[None], h.size, 0), model.h(xs))
    R = model.R()[0]
    sig = np.sqrt(np.diag(R))
    logp = -0.5 * ((h - x[2]) ** 2 / P[2, 2] + np.sum((r / sig) ** 2, axis=1))
    top = logp.max()
    dh = h[1] - h[0]
    return float(top + np.log(np.sum(np.exp(logp - top)) * dh) - 0.5 * np.log(2 * np.pi * P[2, 2])
                 - 0.5 * np.log(np.linalg.det(2 * np.pi * R)))


def test_a_diffuse_height_is_gated_and_weighed_by_the_laplace_likelihood_at_its_mode():
    # An azimuth-only track 600 m from an acoustic array, height at the prior 60 +- 150 m.
    # A report 44 deg above the predicted elevation (a false alarm: it puts the drone at
    # 700 m, 4.3 prior sigmas up) is 3 sigma of the prior linearisation, inside the
    # 99.9 % gate; at the posterior mode (the MAP cost) it is outside. A report at the
    # drone's own elevation stays inside either way. The Laplace log-likelihood is
    # closer to the exact marginal density (the height integrated on a grid) than the
    # prior linearisation's, for both reports.
    from scipy.stats import chi2

    model = AzElModel([0.0, 0.0, 0.0], 1.0, 2.0)
    x = np.array([0.0, -597.0, 60.0, 0.0, 0.0, 0.0])
    P = np.diag([1.0, 1.0, 150.0**2, 1.0, 1.0, 1.0])
    gate = chi2.ppf(0.999, 2)
    az = np.arctan2(0.0, -597.0)
    for height_m, outside in ((700.0, True), (90.0, False)):
        z = np.array([[az, np.arctan2(height_m, 597.0)]])
        y0, S0 = EKF().innovation(model, x[None], P[None], z)
        nis0 = float(y0[0] @ np.linalg.solve(S0[0], y0[0]))
        yl, Sl = EKF().refine_innovation(model, x[None], P[None], z, y0, S0)
        nisl = float(yl[0] @ np.linalg.solve(Sl[0], yl[0]))
        assert nis0 < gate
        assert (nisl > gate) == outside
        exact = _log_marginal_on_a_grid(model, x, P, z[0])
        ll0 = -0.5 * (nis0 + np.log(np.linalg.det(2 * np.pi * S0[0])))
        lll = -0.5 * (nisl + np.log(np.linalg.det(2 * np.pi * Sl[0])))
        assert abs(lll - exact) < abs(ll0 - exact) or abs(lll - exact) < 0.05
        # off: the prior linearisation, unchanged
        yo, So = EKF(laplace_likelihood=False).refine_innovation(model, x[None], P[None], z, y0, S0)
        np.testing.assert_array_equal(yo, y0)
    with pytest.raises(ValueError, match="laplace_likelihood"):
        filter_from_config({"name": "ekf", "laplace_likelihood": "yes"})


def test_ekf_does_not_iterate_rows_whose_prior_is_tight_in_the_measured_angles():
    rng = np.random.default_rng(7)
    model = AzElModel([0.0, 0.0, 0.0], 1.0, 2.0)
    x = np.array([[800.0, 600.0, 120.0, 5.0, -3.0, 1.0], [97.0, 0.0, 60.0, 0.0, 0.0, 0.0]])
    P = np.stack([spd(rng, 6, 10.0), np.diag([1.0, 1.0, 150.0**2, 1.0, 1.0, 1.0])])
    truth = x[1].copy()
    truth[2] = 225.0
    z = np.array([model.h(x[:1])[0] + [0.01, -0.02], model.h(truth[None])[0]])
    a = EKF().update(model, x, P, z)
    b = EKF(iterate_spread_rad=None).update(model, x, P, z)
    np.testing.assert_array_equal(a.x[0], b.x[0])
    np.testing.assert_array_equal(a.P[0], b.P[0])
    assert abs(a.x[1, 2] - b.x[1, 2]) > 50.0  # the diffuse row alone is iterated
    with pytest.raises(ValueError, match="iterate_spread_rad"):
        filter_from_config({"name": "ekf", "iterate_spread_rad": -1})


def test_tracker_estimator_gives_chosen_rows_the_one_step_update():
    # Members of a range-parameterised group (Tracker passes one_step=group >= 0) keep
    # the one-step EKF; every other row may iterate. Same rows, same measurement.
    from droneshield.tracking.tracker import _Estimator

    model = AzElModel([0.0, 0.0, 0.0], 1.0, 2.0)
    x = np.tile([97.0, 0.0, 60.0, 0.0, 0.0, 0.0], (2, 1))
    P = np.tile(np.diag([1.0, 1.0, 150.0**2, 1.0, 1.0, 1.0]), (2, 1, 1))
    truth = x[0].copy()
    truth[2] = 225.0
    z = np.repeat(model.h(truth[None]), 2, 0)
    est = _Estimator(ConstantVelocity(1.0), EKF())
    out, ll = est.update({"x": x, "P": P}, model, z, one_step=np.array([False, True]))
    it = EKF().update(model, x[:1], P[:1], z[:1])
    one = EKF(iterate_spread_rad=None).update(model, x[:1], P[:1], z[:1])
    np.testing.assert_allclose(out["x"][0], it.x[0])
    np.testing.assert_allclose(out["x"][1], one.x[0])
    np.testing.assert_allclose(ll, [it.log_likelihood[0], one.log_likelihood[0]])
    assert est.filter.iterate_spread_rad == 0.25  # restored


@pytest.mark.parametrize("m", [1, 2, 3])
def test_nis_and_log_determinant_match_the_cholesky_factor_and_mend_what_does_not_factor(m):
    from droneshield.tracking.filters import nis_logdet
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(m)
    A = rng.normal(size=(200, m, m))
    S = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(m)
    y = rng.normal(size=(200, m))
    S[7] = 0.0  # not positive definite: mended with jitter, not a crash
    nis, logdet, jitter = nis_logdet(y, S)
    good = np.arange(200) != 7
    ref_nis = np.einsum("ni,ni->n", y[good], np.linalg.solve(S[good], y[good][..., None])[..., 0])
    np.testing.assert_allclose(nis[good], ref_nis, rtol=1e-9)
    np.testing.assert_allclose(logdet[good], np.linalg.slogdet(S[good])[1], rtol=1e-9, atol=1e-12)
    ll = -0.5 * (nis + logdet + m * np.log(2 * np.pi))
    assert np.isclose(ll[0], multivariate_normal(np.zeros(m), S[0]).logpdf(y[0]))
    assert jitter[7] > 0 and np.all(jitter[good] == 0) and np.isfinite(nis[7]) and np.isfinite(logdet[7])
