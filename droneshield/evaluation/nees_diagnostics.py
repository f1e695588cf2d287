"""Where a mean NEES comes from: its chi-square tail, and the truth's motion at each sample.

A mean NEES outside its interval says that a filter's covariances are wrong on
average; it does not say when. These two breakdowns of the 6-D NEES samples of
:func:`~droneshield.evaluation.evaluate_tracks` say it (evaluation only: they
read ground truth).

* :func:`nees_tail_breakdown`: the samples above the ``probability`` quantile
  :math:`q` of :math:`\\chi^2_d` (the *tail*) and the rest (the *body*). Under a
  matched filter a fraction ``1 - probability`` lies in the tail and the body's
  mean is :math:`E[X \\mid X \\le q] = d\\, F_{d+2}(q) / F_d(q)` (from
  :math:`x f_d(x) = d f_{d+2}(x)` for the chi-square densities :math:`f`); at
  ``probability = 0.99`` and ``d = 6``: 1 % above :math:`q = 16.81`, contributing
  0.19 to the mean, and a body mean of 5.87. A filter can meet its mean-NEES
  interval with a conservative body and a heavy tail (errors it did not foresee,
  covered on average by covariances too wide elsewhere); the breakdown tells that
  apart from a consistent one.
* :func:`nees_by_truth_motion`: the samples grouped by what the matched truth
  object was doing at the snapshot time (ENU, from its velocity and its
  acceleration by central difference over ``2 dt_s``): ``hover`` (speed and
  acceleration below ``hover_speed_mps`` / ``hover_accel_mps2``), ``turn``
  (acceleration normal to the velocity above ``accel_mps2``), ``accel``
  (along-track acceleration above it), ``climb`` (vertical speed above
  ``climb_mps``), else ``cruise``; the first that applies, in that order. Each
  class also has the mean NEES of the samples' position and velocity marginals
  (3 each under a matched filter), which says whether a class's excess or
  deficit is in where the filter puts the drone or in how fast it thinks it
  moves.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import chi2

from .tracking_metrics import TrackingScores, TruthTable

MOTION_CLASSES = ("hover", "cruise", "turn", "accel", "climb")


def nees_tail_breakdown(nees, dim: int = 6, probability: float = 0.99) -> dict[str, Any]:
    """Split NEES samples at the ``probability`` quantile of chi-square(``dim``) (see the module docstring).

    Returns ``quantile``; ``fraction_above`` and its matched-filter value
    ``fraction_above_expected``; ``contribution_above``: the tail's share of the
    mean NEES (sum of the tail's samples over all samples) and its matched-filter
    value ``contribution_above_expected`` (:math:`d\\,(1 - F_{d+2}(q))`, 0.19 at
    d = 6 and 99 %); ``body_mean`` and its matched-filter value
    ``body_mean_expected``; ``samples``. Raises
    ``ValueError`` for a ``probability`` outside (0, 1) or a ``dim`` below 1.
    """
    if not 0.0 < float(probability) < 1.0:
        raise ValueError(f"probability must be in (0, 1), got {probability!r}")
    if int(dim) < 1:
        raise ValueError(f"dim must be a positive integer, got {dim!r}")
    d = int(dim)
    v = np.asarray(nees, dtype=float).ravel()
    v = v[np.isfinite(v)]
    q = float(chi2.ppf(probability, d))
    body_expected = float(d * chi2.cdf(q, d + 2) / chi2.cdf(q, d))
    out: dict[str, Any] = {"quantile": q, "fraction_above_expected": 1.0 - float(probability),
                           "contribution_above_expected": float(d * chi2.sf(q, d + 2)),
                           "body_mean_expected": body_expected, "samples": int(v.size)}
    if v.size == 0:
        out.update(fraction_above=None, contribution_above=None, body_mean=None)
        return out
    above = v > q
    out.update(
        fraction_above=float(np.mean(above)),
        contribution_above=float(np.sum(v[above]) / v.size),
        body_mean=float(np.mean(v[~above])) if np.any(~above) else None,
    )
    return out


def truth_motion_class(velocity_mps, accel_mps2, hover_speed_mps: float = 0.5, hover_accel_mps2: float = 0.5,
                       accel_threshold_mps2: float = 1.0, climb_mps: float = 0.5) -> np.ndarray:
    """Motion class (index into :data:`MOTION_CLASSES`) of ENU velocities (n, 3) and accelerations (n, 3)."""
    v = np.asarray(velocity_mps, dtype=float).reshape(-1, 3)
    a = np.asarray(accel_mps2, dtype=float).reshape(-1, 3)
    speed = np.linalg.norm(v, axis=1)
    amag = np.linalg.norm(a, axis=1)
    moving = speed >= hover_speed_mps
    along = np.where(moving, np.abs(np.sum(a * v, axis=1)) / np.where(moving, speed, 1.0), amag)
    normal = np.sqrt(np.maximum(amag**2 - along**2, 0.0))
    cls = np.full(v.shape[0], MOTION_CLASSES.index("cruise"))
    cls[np.abs(v[:, 2]) > climb_mps] = MOTION_CLASSES.index("climb")
    cls[along > accel_threshold_mps2] = MOTION_CLASSES.index("accel")
    cls[normal > accel_threshold_mps2] = MOTION_CLASSES.index("turn")
    cls[(speed < hover_speed_mps) & (amag < hover_accel_mps2)] = MOTION_CLASSES.index("hover")
    return cls


def nees_by_truth_motion(scores: TrackingScores, truth: TruthTable, dt_s: float = 0.1,
                         chunk: int = 4096, **thresholds) -> dict[str, dict[str, Any]]:
    """6-D NEES samples of ``scores`` grouped by the matched truth object's motion (module docstring).

    ``scores`` from :func:`~droneshield.evaluation.evaluate_tracks` on the same
    ``truth`` table (it records each sample's time and truth object). Per class:
    ``samples``, ``fraction`` (of the samples with a class), ``nees_mean``,
    ``nees_median``, and ``position_nees_mean`` / ``velocity_nees_mean``: the
    mean 3-D NEES of the position and of the velocity marginal (3 each under a
    matched filter; None where ``scores`` did not record them); samples whose
    truth is absent at ``t +- dt_s`` (the ends of a path) have no class.
    ``thresholds``: the keyword arguments of :func:`truth_motion_class`.
    """
    t = np.asarray(scores.nees6_t, dtype=float)
    j = np.asarray(scores.nees6_truth, dtype=int)
    v6 = np.asarray(scores.nees6, dtype=float)
    if t.size != v6.size or j.size != v6.size:
        raise ValueError("scores do not record each NEES sample's time and truth object "
                         "(build them with evaluate_tracks)")
    cls = np.full(v6.size, -1)
    for s in range(0, v6.size, int(chunk)):
        sl = slice(s, min(s + int(chunk), v6.size))
        m = sl.stop - sl.start
        # truth at t - dt, t, t + dt in one interpolation, each sample's own object
        at = truth.at(np.concatenate([t[sl] - dt_s, t[sl], t[sl] + dt_s]))[np.arange(3 * m), np.tile(j[sl], 3)]
        before, now, after = at[:m], at[m:2 * m], at[2 * m:]
        acc = (after[:, 3:] - before[:, 3:]) / (2.0 * dt_s)
        ok = np.isfinite(now[:, 3]) & np.all(np.isfinite(acc), axis=1)
        c = truth_motion_class(now[:, 3:], np.where(ok[:, None], acc, 0.0), **thresholds)
        cls[sl] = np.where(ok, c, -1)
    n_classed = int(np.sum(cls >= 0))
    parts = {}
    for key, attr in (("position_nees_mean", "nees6_position"), ("velocity_nees_mean", "nees6_velocity")):
        a = np.asarray(getattr(scores, attr), dtype=float)
        parts[key] = a if a.size == v6.size else None
    out: dict[str, dict[str, Any]] = {}
    for k, name in enumerate(MOTION_CLASSES):
        sel = cls == k
        x = v6[sel]
        row = {"samples": int(x.size),
               "fraction": float(x.size / n_classed) if n_classed else None,
               "nees_mean": float(np.mean(x)) if x.size else None,
               "nees_median": float(np.median(x)) if x.size else None}
        for key, a in parts.items():
            row[key] = float(np.mean(a[sel])) if a is not None and x.size else None
        out[name] = row
    return out
