"""NEES of the smoother on a matched model, and the consistency interval that accounts for correlated rows."""
import numpy as np
from _smoothing_helpers import passive_site, recording
from droneshield.tracking.motion import ConstantVelocity
from droneshield.tracking.smoothing import smooth_tracks
from droneshield.tracking.smoothing.consistency import (
    integrated_autocorrelation_time,
    nees_interval_correlated,
)
from scipy.stats import binom, chi2

Q = 1.0
CV = ConstantVelocity(Q)
RUNS = 20


def _position_nees_series(seed):
    site = passive_site()
    dets, X, rows = recording(site, duration_s=30.0, seed=500 + seed, q_mps2=Q)
    rep = smooth_tracks(site, dets, rows, motion=CV, q_segment_s=None)  # the matched, fixed model
    assert not rep.issues
    e = np.array([r.state for r in rep.tracks])[:, :3] - X[:, :3]
    P = np.array([r.covariance_array for r in rep.tracks])[:, :3, :3]
    return np.einsum("ni,nij,nj->n", e, np.linalg.inv(P), e)


def test_integrated_autocorrelation_time_of_an_ar1_series_is_its_textbook_value():
    # AR(1) with coefficient phi: tau = (1 + phi) / (1 - phi) = 9 for phi = 0.8
    rng = np.random.default_rng(1)
    phi, n = 0.8, 200_000
    x = np.empty(n)
    x[0] = rng.standard_normal()
    for k in range(1, n):
        x[k] = phi * x[k - 1] + rng.standard_normal()
    assert abs(integrated_autocorrelation_time(x) - 9.0) < 0.9  # sampling spread of tau-hat ~ 3% at this length
    assert abs(integrated_autocorrelation_time(rng.standard_normal(n)) - 1.0) < 0.05


def test_matched_model_time_averaged_nees_is_inside_the_correlated_interval_over_seeds():
    # exact CV truth, the smoother told the same q: each run's mean position NEES over its 120 rows must be
    # inside the effective-sample-size interval in ~95% of runs; the independent-rows interval is far too narrow
    inside_corr = inside_naive = 0
    series = []
    for seed in range(RUNS):
        d = _position_nees_series(seed)
        series.append(d)
        lo, hi, n_eff = nees_interval_correlated([d], 3)
        assert 1.0 <= n_eff < len(d)  # smoothed errors are correlated in time
        inside_corr += lo <= d.mean() <= hi
        n = len(d)
        inside_naive += chi2.ppf(0.025, 3 * n) / n <= d.mean() <= chi2.ppf(0.975, 3 * n) / n
    # coverage 95%: fewer than binom.ppf(0.001) successes would be a 1-in-1000 event
    assert inside_corr >= binom.ppf(0.001, RUNS, 0.95)
    assert inside_naive < inside_corr
    # the pooled mean over all runs: inside the pooled correlated interval
    lo, hi, _ = nees_interval_correlated(series, 3)
    assert lo <= np.mean(np.concatenate(series)) <= hi


def test_disturbance_shares_equal_the_dense_posterior_of_the_process_noise():
    # small linear Gaussian chain: the RTS-based posterior variance of w_k = x_{k+1} - F x_k equals the one
    # from the dense inverse of the full information matrix
    from droneshield.tracking.smoothing.batch import _disturbance_shares

    rng = np.random.default_rng(3)
    K = 7
    dt = np.array([0.01, 0.3, 0.05, 1.0, 0.2, 0.5])
    cv = ConstantVelocity(2.0, q_vertical_mps2=0.5)
    F, Qbar = cv.transition(dt), cv.process_noise(dt)
    lam = np.stack([rng.uniform(0.2, 5.0, K - 1), rng.uniform(0.2, 5.0, K - 1)], axis=1)
    lam_comp = lam[:, [0, 0, 1, 0, 0, 1]]
    s6 = np.sqrt(lam_comp)
    Q = Qbar * s6[:, :, None] * s6[:, None, :]
    H = rng.normal(size=(K, 2, 6))
    Y = np.einsum("kri,krj->kij", H, H)
    P0 = np.diag([100.0, 100.0, 100.0, 10.0, 10.0, 10.0])
    Wbar = np.linalg.inv(np.linalg.cholesky(Qbar))
    got = _disturbance_shares(Y, F, Q, P0, Wbar, lam_comp)
    Lam = np.zeros((6 * K, 6 * K))
    Lam[:6, :6] += np.linalg.inv(P0)
    for k in range(K):
        Lam[6 * k:6 * k + 6, 6 * k:6 * k + 6] += Y[k]
    for k in range(K - 1):
        A = np.zeros((6, 6 * K))
        A[:, 6 * k:6 * k + 6] = -F[k]
        A[:, 6 * k + 6:6 * k + 12] = np.eye(6)
        Lam += A.T @ np.linalg.solve(Q[k], A)
    S = np.linalg.inv(Lam)
    for k in range(K - 1):
        A = np.hstack([-F[k], np.eye(6)])
        Vw = A @ S[6 * k:6 * k + 12, 6 * k:6 * k + 12] @ A.T
        want = 1.0 - np.diag(Wbar[k] @ Vw @ Wbar[k].T) / lam_comp[k]
        assert np.allclose(got[k], want, atol=1e-6)


def test_segment_scales_stay_near_one_and_nees_stays_consistent_on_a_matched_model():
    series, scales = [], []
    site = passive_site()
    for seed in range(8):
        dets, X, rows = recording(site, duration_s=30.0, seed=700 + seed, q_mps2=Q)
        rep = smooth_tracks(site, dets, rows, motion=CV, q_segment_s=5.0)
        assert not rep.issues
        e = np.array([r.state for r in rep.tracks])[:, :3] - X[:, :3]
        P = np.array([r.covariance_array for r in rep.tracks])[:, :3, :3]
        series.append(np.einsum("ni,nij,nj->n", e, np.linalg.inv(P), e))
        scales += [r.extra["q_segment_scales"] for r in rep.tracks]
    lo, hi, _ = nees_interval_correlated(series, 3)
    assert lo <= np.mean(np.concatenate(series)) <= hi
    # a 5 s segment of 20 bearings pins its scale only loosely: the median over all rows must still be ~1
    med = np.median(np.array(scales), axis=0)
    assert np.all((med > 0.5) & (med < 2.0))


def test_segment_scales_rise_where_the_target_manoeuvres():
    # truth: q = 1 for 20 s, then q = 36 for 20 s; the smoother is told q = 1 everywhere
    from _smoothing_helpers import cv_truth, ekf_rows, observe

    site = passive_site(rf_el=True)
    rng = np.random.default_rng(21)
    t = np.arange(0.0, 40.0, 0.25)
    quiet = cv_truth(t[t < 20.0], np.array([300.0, 250.0, 80.0, 6.0, 3.0, 0.0]), 1.0, rng)
    busy = cv_truth(np.concatenate([[t[t < 20.0][-1]], t[t >= 20.0]]), quiet[-1], 36.0, rng)[1:]
    X = np.vstack([quiet, busy])
    sens = [site.sensors_by_id()[s] for s in site.sensor_ids]
    dets = [observe(sens[k % len(sens)], X[k], tk, k, rng) for k, tk in enumerate(t)]
    rows = ekf_rows(site, dets, X[0], 1.0)
    rep = smooth_tracks(site, dets, rows, motion=CV, q_segment_s=5.0)
    h = np.array([r.extra["q_segment_scales"][0] for r in rep.tracks])
    late, early = np.median(h[t >= 25.0]), np.median(h[t < 20.0])
    assert late > 4.0 * early
    fixed = smooth_tracks(site, dets, rows, motion=CV, q_segment_s=None)

    def nees_late(r):
        e = np.array([s.state for s in r.tracks])[t >= 20.0, :3] - X[t >= 20.0, :3]
        P = np.array([s.covariance_array for s in r.tracks])[t >= 20.0, :3, :3]
        return float(np.mean(np.einsum("ni,nij,nj->n", e, np.linalg.inv(P), e)))

    assert nees_late(rep) < nees_late(fixed)


def test_segment_smoothing_reports_bad_input_like_the_plain_smoother():
    from dataclasses import replace

    from droneshield.core.types import Sensor, Site
    from droneshield.tracking.smoothing import smooth_track

    site = passive_site()
    dets, _X, rows = recording(site, duration_s=10.0, seed=2)
    rows[5] = replace(rows[5], detections=("no-such-id",))
    single = [replace(rows[0], track=9)]
    rep = smooth_tracks(site, dets, rows + single, motion=CV, q_segment_s=4.0)
    msgs = [str(i) for i in rep.issues]
    assert any("'no-such-id'" in m and "not found" in m for m in msgs)
    assert any("track 9" in m and "1 usable detection" in m for m in msgs)
    assert rep.results[1].smoothed and not rep.results[9].smoothed and rep.tracks[-1] == single[0]
    # all bearings parallel: reported as degenerate or smoothed with a covariance that shows the ignorance
    one = Site(sensors=(Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=1.0),))
    d1, _X1, r1 = recording(one, duration_s=10.0, seed=3, x0=(0.0, 500.0, 50.0, 0.0, 8.0, 0.0), q_mps2=1e-6)
    res = smooth_track(one, r1, {d.id: d for d in d1}, motion=ConstantVelocity(1e-6), q_segment_s=4.0)
    if res.smoothed:
        P = res.states[-1].covariance_array
        assert np.sqrt(P[1, 1]) > 10.0 * np.sqrt(P[0, 0])
    else:
        assert any("degenerate" in str(i) for i in res.issues)
