r"""Consistency interval of a time-averaged NEES whose terms are correlated in time.

A smoother's errors at neighbouring times are strongly correlated (each
state uses the same detections), so the NEES values of one track's rows are
too. The usual interval of the mean NEES of ``N`` rows,
``chi2.ppf(a, N d) / N``, treats them as independent and is far too narrow.
Here ``N`` is replaced by the effective sample size

.. math::
    N_{eff} = \sum_{tracks} n_t / \tau_t, \qquad
    \tau_t = 1 + 2 \sum_{k \ge 1} \rho_t(k)

with :math:`\rho_t(k)` the sample autocorrelation (lag ``k`` rows) of track
``t``'s NEES series, summed over the initial positive sequence (Geyer 1992).
Only the *shape* of the correlation is taken from the data (each series is
centred on its own mean and normalised by its own variance); the level is
the chi-square one, so a covariance that is too small still falls outside.
Tests check by Monte Carlo over seeds that a matched-model smoother's mean
NEES falls inside this interval about 95% of the time and inside the
independent-rows interval far less often.

Frame and units: none (NEES is dimensionless; ``dim`` the state dimension
the NEES was computed on).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.stats import chi2

__all__ = ["effective_sample_size", "integrated_autocorrelation_time", "nees_interval_correlated"]


def integrated_autocorrelation_time(series) -> float:
    """:math:`\\tau = 1 + 2 \\sum_k \\rho(k)` over the initial positive sequence (rows, dimensionless, >= 1)."""
    x = np.asarray(series, dtype=float)
    x = x[np.isfinite(x)]
    n = x.size
    if n < 4:
        return 1.0
    x = x - x.mean()
    var = float(x @ x) / n
    if var <= 0.0:
        return 1.0
    m = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(x, m)
    acov = np.fft.irfft(f * np.conj(f), m)[:n] / n
    rho = acov / acov[0]
    # Geyer's initial positive sequence: sums of adjacent pairs stay positive
    tau = 1.0
    for k in range(1, n - 1, 2):
        pair = rho[k] + rho[k + 1]
        if pair <= 0.0:
            break
        tau += 2.0 * pair
    return float(min(max(tau, 1.0), n))


def effective_sample_size(series_per_track: Sequence) -> float:
    """:math:`\\sum_t n_t / \\tau_t` over the tracks' NEES series (each in row order)."""
    return float(sum(np.isfinite(np.asarray(s, float)).sum() / integrated_autocorrelation_time(s)
                     for s in series_per_track if len(s)))


def nees_interval_correlated(series_per_track: Sequence, dim: int, probability: float = 0.95) -> tuple:
    """Two-sided ``probability`` interval of the mean NEES of all rows, with the effective sample size.

    ``series_per_track``: one array of per-row NEES values per track, in time
    order; ``dim``: the dimension of the errors. Returns ``(lo, hi, n_eff)``.
    """
    n_eff = effective_sample_size(series_per_track)
    if n_eff <= 0.0:
        return (float("nan"), float("nan"), 0.0)
    a = (1.0 - probability) / 2.0
    return (float(chi2.ppf(a, n_eff * dim) / n_eff), float(chi2.ppf(1.0 - a, n_eff * dim) / n_eff), n_eff)
