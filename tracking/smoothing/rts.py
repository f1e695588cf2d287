r"""Rauch–Tung–Striebel smoothing of the tracker's filtered rows: the baseline.

Frame and units: ENU m, m/s, s. Input: a track's filtered posteriors
:math:`(x_{k|k}, P_{k|k})` at its update times (the rows of ``tracks.jsonl``);
a motion model (default :func:`~.batch.cv_motion`, CV 3 / 0.3 m^2/s^3) gives
:math:`F_k, Q_k` between consecutive rows. Not the factor-graph smoother's OU
climb rate: the rows are the tracker's posteriors under its own CV-mode
models, and with :math:`F_{vv} = e^{-\Delta t/\tau} < 1` the backward gain
on the climb rate is about :math:`e^{\Delta t/\tau} > 1` at every step, so
the pass amplifies their vertical-velocity errors back in time (measured on
the passive-only scenario, docs/smoothing.md). Backward pass (Rauch, Tung, Striebel 1965):

.. math::
    P_{k+1|k} = F_k P_{k|k} F_k^T + Q_k,\qquad
    C_k = P_{k|k} F_k^T P_{k+1|k}^{-1}

    x_{k|N} = x_{k|k} + C_k (x_{k+1|N} - F_k x_{k|k}),\qquad
    P_{k|N} = P_{k|k} + C_k (P_{k+1|N} - P_{k+1|k}) C_k^T

It uses only the filter's output (no detections), so it inherits the
filter's linearisation points; the factor graph relinearises every factor.
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import replace

import numpy as np
from droneshield.core.types import TrackState

from .batch import cv_motion

__all__ = ["rts_smooth", "rts_smooth_tracks"]


def rts_smooth(x: np.ndarray, P: np.ndarray, t_s: np.ndarray, motion=None) -> tuple[np.ndarray, np.ndarray]:
    """RTS-smoothed states (K, 6) and covariances (K, 6, 6) of filtered ``x`` (K, 6), ``P`` (K, 6, 6) at ``t_s`` (K,) s."""
    motion = cv_motion() if motion is None else motion
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    t = np.asarray(t_s, dtype=float)
    K = x.shape[0]
    xs, Ps = x.copy(), P.copy()
    if K < 2:
        return xs, Ps
    dt = np.diff(t)
    F = np.asarray(motion.transition(dt), dtype=float)[:, :6, :6]
    Q = np.asarray(motion.process_noise(dt), dtype=float)[:, :6, :6]
    for k in range(K - 2, -1, -1):
        Pp = F[k] @ P[k] @ F[k].T + Q[k]
        Pp = 0.5 * (Pp + Pp.T)
        C = np.linalg.solve(Pp, F[k] @ P[k]).T  # P F^T Pp^-1 (Pp, P symmetric)
        xs[k] = x[k] + C @ (xs[k + 1] - F[k] @ x[k])
        Pk = P[k] + C @ (Ps[k + 1] - Pp) @ C.T
        Ps[k] = 0.5 * (Pk + Pk.T)
    return xs, Ps


def rts_smooth_tracks(tracks: Iterable[TrackState], motion=None) -> list[TrackState]:
    """RTS over every track of a recording; rows keep their order, ``extra["rts"] = True``; deleted rows pass."""
    rows = list(tracks)
    per: dict = defaultdict(list)
    for i, r in enumerate(rows):
        if r.status != "deleted":
            per[r.track].append(i)
    out = list(rows)
    for idx in per.values():
        idx = sorted(idx, key=lambda i: rows[i].t)
        t = np.array([rows[i].t for i in idx])
        # rows at the same time (several updates in one scan): keep the last one per time
        x = np.array([rows[i].state for i in idx])
        P = np.array([rows[i].covariance_array for i in idx])
        uniq = np.concatenate([np.diff(t) > 1e-9, [True]])
        xs, Ps = rts_smooth(x[uniq], P[uniq], t[uniq], motion)
        pos = np.cumsum(uniq[::-1])[::-1]  # each row maps to the next kept row at or after it
        kept = np.flatnonzero(uniq)
        for n, i in enumerate(idx):
            j = len(kept) - pos[n]
            extra = dict(rows[i].extra)
            extra["rts"] = True
            out[i] = replace(rows[i], position=tuple(map(float, xs[j, :3])), velocity=tuple(map(float, xs[j, 3:])),
                             covariance=tuple(tuple(map(float, r)) for r in Ps[j]), extra=extra)
    return out
