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
    rep = smooth_tracks(site, dets, rows, motion=CV)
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
