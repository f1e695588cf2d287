"""The smoother's default flight model: CV horizontally, an Ornstein-Uhlenbeck climb rate (docs/smoothing.md)."""
import numpy as np
from _smoothing_helpers import cv_truth, ekf_rows, observe
from droneshield.core.types import Sensor, Site
from droneshield.tracking.motion import ConstantVelocity
from droneshield.tracking.smoothing import VerticalOUVelocity, default_motion, smooth_track
from scipy.linalg import expm

TAU = 5.0
QZ = 0.3
SIGMA_V = np.sqrt(QZ * TAU / 2.0)  # stationary climb-rate spread, m/s


def _van_loan(A, G, dt):
    """Exact discrete (F, Q) of dx = A x dt + dW, E[dW dW^T] = G dt (Van Loan 1978)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = G
    M[n:, n:] = A.T
    E = expm(M * dt)
    F = E[n:, n:].T
    return F, F @ E[:n, n:]


def test_discretisation_is_the_exact_one_of_the_continuous_model():
    m = VerticalOUVelocity(3.0, q_vertical_mps2=QZ, tau_vertical_s=TAU)
    A = np.zeros((6, 6))
    A[0, 3] = A[1, 4] = A[2, 5] = 1.0
    A[5, 5] = -1.0 / TAU
    G = np.diag([0, 0, 0, 3.0, 3.0, QZ])
    # below and above the series switch (dt / tau = 1e-2) and beyond tau (longer steps: expm itself loses digits)
    for dt in (0.004, 0.01, 0.5, 7.0):
        F, Q = _van_loan(A, G, dt)
        # tolerances: the round-off of expm on entries up to dt (F) and dt^3 q (Q)
        assert np.allclose(m.transition([dt])[0], F, rtol=1e-10, atol=1e-10 * max(1.0, dt))
        assert np.allclose(m.process_noise([dt])[0], Q, rtol=1e-8, atol=1e-12 * max(1.0, dt**3))


def test_climb_rate_is_stationary_with_its_stated_spread_and_height_is_free():
    m = VerticalOUVelocity(3.0, q_vertical_mps2=QZ, tau_vertical_s=TAU)
    assert np.isclose(m.sigma_vertical_mps, SIGMA_V)
    for dt in (0.1, 3.0, 40.0):
        F, Q = m.transition([dt])[0], m.process_noise([dt])[0]
        # a climb rate drawn from N(0, sigma_v^2) is still N(0, sigma_v^2) after any step
        assert np.isclose(F[5, 5] ** 2 * SIGMA_V**2 + Q[5, 5], SIGMA_V**2, rtol=1e-12)
        assert F[2, 2] == 1.0  # height is not pulled towards any value
    # over many time constants the height is a random walk of diffusion 2 sigma_v^2 tau
    dt = 1000.0
    assert np.isclose(m.process_noise([dt])[0][2, 2], 2 * SIGMA_V**2 * TAU * dt, rtol=0.02)
    H, mean, cov = m.first_state_prior()
    assert H.shape == (1, 6) and H[0, 5] == 1.0 and mean[0] == 0.0 and np.isclose(cov[0, 0], SIGMA_V**2)


def test_long_time_constant_is_constant_velocity():
    m = VerticalOUVelocity(3.0, q_vertical_mps2=QZ, tau_vertical_s=1e7)
    cv = ConstantVelocity(3.0, q_vertical_mps2=QZ)
    dt = np.array([0.01, 1.0, 10.0])
    assert np.allclose(m.transition(dt), cv.transition(dt), atol=1e-5)
    assert np.allclose(m.process_noise(dt), cv.process_noise(dt), rtol=1e-5, atol=1e-12)


def test_default_smoother_model_is_the_ou_climb_rate():
    m = default_motion()
    assert isinstance(m, VerticalOUVelocity)
    assert (m.q_mps2, m.q_vertical_mps2, m.tau_vertical_s) == (3.0, 0.3, 5.0)


def _site():
    return Site(sensors=(
        Sensor("rf1", "rf", (0.0, 0.0, 2.0), sigma_az_deg=1.0),
        Sensor("rf2", "rf", (800.0, 0.0, 2.0), sigma_az_deg=1.0),
        Sensor("rf3", "rf", (400.0, 700.0, 2.0), sigma_az_deg=1.0),
        Sensor("el1", "rf", (300.0, 300.0, 1.0), sigma_az_deg=1.0, sigma_el_deg=0.5),
    ))


def _recording(t_el_s, seed=0, duration_s=60.0, dt_s=0.25):
    """A target descending at about 1.5 m/s; azimuth-only bearings, elevations only from ``t_el_s`` on."""
    rng = np.random.default_rng(seed)
    site = _site()
    sens = site.sensors_by_id()
    t = np.arange(0.0, duration_s, dt_s)
    X = cv_truth(t, np.array([300.0, 250.0, 90.0, 6.0, 3.0, -1.5]), 0.05, rng)
    dets = []
    for k, tk in enumerate(t):
        sid = ("rf1", "rf2", "rf3", "el1")[k % 4]
        if sid == "el1" and tk < t_el_s:
            sid = "rf1"
        dets.append(observe(sens[sid], X[k], tk, k, rng))
    return site, dets, X, ekf_rows(site, dets, X[0], 1.0)


def test_without_height_information_the_climb_rate_keeps_its_stationary_distribution():
    # azimuth-only bearings say nothing about height: the posterior climb rate is the model's prior N(0, sigma_v^2)
    # at every time (the first row's own prior, inflated x100, moves it by about sigma_v^2 / (100 P_vv) only)
    site, dets, X, rows = _recording(t_el_s=np.inf)
    res = smooth_track(site, rows, {d.id: d for d in dets}, q_segment_s=None)
    assert res.smoothed
    P0 = rows[0].covariance_array[5, 5] * 100.0
    share = SIGMA_V**2 / (P0 + SIGMA_V**2)
    sd = np.sqrt(res.state_P[:, 5, 5])
    assert np.all(np.abs(sd / SIGMA_V - 1.0) < share + 1e-6)
    assert np.all(np.abs(res.state_x[:, 5]) <= share * abs(rows[0].state[5]) + 1e-6)


def test_climb_rate_extrapolated_back_over_an_unobserved_stretch_levels_off_with_the_time_constant():
    # elevations from t1 = 30 s on: before t1 only azimuths, which do not depend on height, so the smoothed
    # climb rate is its conditional mean given the state at t1, E[v(t) | v(t1)] = exp(-(t1 - t) / tau) v(t1)
    # (the stationary OU process reversed in time; the height before t1 is diffuse and carries no information)
    t1 = 30.0
    site, dets, X, rows = _recording(t_el_s=t1)
    det_by_id = {d.id: d for d in dets}
    res = smooth_track(site, rows, det_by_id, q_segment_s=None)
    assert res.smoothed
    k1 = int(np.searchsorted(res.state_t, t1))
    v1 = res.state_x[k1, 5]
    assert v1 < -0.5  # the descent is seen after t1
    before = res.state_t < t1
    expected = np.exp(-(t1 - res.state_t[before]) / TAU) * v1
    P0 = rows[0].covariance_array[5, 5] * 100.0
    assert np.max(np.abs(res.state_x[before, 5] - expected)) < 0.01 + SIGMA_V**2 / P0 * abs(rows[0].state[5])
    # so the height levels off: from t1 back to the start it changes by about -tau v(t1), not -t1 v(t1)
    dz = res.state_x[0, 2] - res.state_x[k1, 2]
    assert abs(dz + TAU * v1 * (1 - np.exp(-t1 / TAU))) < 0.5
    # constant velocity instead carries v(t1) back unchanged, and the height with it
    cv = smooth_track(site, rows, det_by_id, motion=ConstantVelocity(3.0, q_vertical_mps2=QZ), q_segment_s=None)
    assert np.all(np.abs(cv.state_x[cv.state_t < t1 - 3 * TAU, 5]) > 0.5 * abs(v1))


def test_command_options_select_the_ou_climb_rate_and_rts_keeps_constant_velocity():
    import argparse

    from droneshield.commands.smooth import add_smoothing_options, motion_from_args

    p = argparse.ArgumentParser()
    add_smoothing_options(p)
    m = motion_from_args(p.parse_args([]))
    assert isinstance(m, VerticalOUVelocity) and m.tau_vertical_s == 5.0 and m.q_vertical_mps2 == 0.3
    assert isinstance(motion_from_args(p.parse_args(["--tau-vertical-s", "0"])), ConstantVelocity)
    assert isinstance(motion_from_args(p.parse_args([]), rts=True), ConstantVelocity)
