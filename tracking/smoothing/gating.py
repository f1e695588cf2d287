r"""Smoothing-time gating: drop an associated detection that the rest of its track says is not of it.

The tracker gates each detection against its *prediction from the past*; the
offline smoother knows the future too. After smoothing and smoothing-time
re-association (which first moves swapped detections to the right track),
:func:`gate_pass` scores every detection a smoothed track uses against that
track's state at the detection time **with the detection itself left out**
(the same exact leave-one-out removal of its robust-weighted information as
smoothing-time re-association, :func:`.reassociation.leave_one_out_rows`):

.. math::
    y = z - h(x^-),\qquad S = H P^- H^T + R,\qquad d^2 = y^T S^{-1} y

(angle components wrapped; :math:`x^-, P^-` the leave-one-out state). A
detection with :math:`d^2` above the tracker's own association gate
(``chi2.ppf(gate_probability, dim)``, default 0.999 as in the tracker and in
re-association) could not have been associated by a gating tracker that had
all the other detections of the track: it is removed from the track's rows
and the track is smoothed again. Why this and not only the robust kernel: a
Huber kernel bounds an outlier's influence but keeps it, one whitened unit
of pull per outlier however far it is, and on a weakly observed track
(azimuth-only bearings at 1-2 km) a few such pulls move the estimate by tens
of metres along the range; a uniform clutter bearing lands inside the 0.999
gate of a 1.5 deg bearing only about 3 % of the time. The price on clean data
is the gate's own false-rejection rate, 0.1 % of good detections.

A rejected id leaves the row's ``detections`` (and its sensor the row's
``sensors`` when no other detection of it remains) and is listed in the row's
``extra["gated_out"]``. A track is not gated below two usable detections.
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from droneshield.core.types import Detection, Site, TrackState

from ..association import chi2_gate
from ..measurements import measurement_for
from .reassociation import _states_at, leave_one_out_rows

__all__ = ["DEFAULT_GATE_PROBABILITY", "gate_pass", "leave_one_out_nis"]

#: the tracker's association gate probability (``TrackerConfig``; re-association uses the same)
DEFAULT_GATE_PROBABILITY = 0.999


def leave_one_out_nis(model, z: np.ndarray, X: np.ndarray, P: np.ndarray, kernel: str = "huber") -> np.ndarray:
    """Normalised innovation squared (n,) of each detection against its own state with itself left out.

    ``model`` the measurement model of n detections (one row each), ``z`` (n, dim) their values, ``X`` (n, 6)
    / ``P`` (n, 6, 6) the smoothed means and marginal covariances of the states they were fitted to (ENU m,
    m/s). NaN where the leave-one-out state is not defined (``R / w - H P H^T`` not positive definite).
    """
    R = np.broadcast_to(np.asarray(model.R(), float), (len(X), model.dim, model.dim))
    Xl, Pl, ok = leave_one_out_rows(model, z, X, P, kernel)
    Hl = np.asarray(model.jacobian(Xl), float)
    S = Hl @ Pl @ np.swapaxes(Hl, 1, 2) + R
    yl = model.residual(z, np.asarray(model.h(Xl), float))
    nis = np.einsum("ni,ni->n", yl, np.linalg.solve(S, yl[..., None])[..., 0])
    return np.where(ok, nis, np.nan)


def gate_pass(site: Site, det_by_id: Mapping[Any, Detection], rows_by_track: Mapping[Any, Sequence[TrackState]],
              results: Mapping[Any, Any], kernel: str = "huber",
              gate_probability: float = DEFAULT_GATE_PROBABILITY) -> tuple[dict, dict]:
    """``(new rows per changed track, rejected detection ids per changed track)`` (see module doc).

    ``rows_by_track``: each track's rows in time order; ``results``: its :class:`~.batch.SmoothedTrack` (with
    ``state_t``, ``state_x``, ``state_P``). Tracks that were not smoothed are left alone.
    """
    sensors = site.sensors_by_id()
    new_rows: dict = {}
    rejected: dict = {}
    for trk, rows in rows_by_track.items():
        res = results.get(trk)
        if res is None or not res.smoothed or res.state_t is None or not len(res.state_t):
            continue
        ids = list(dict.fromkeys(d for r in rows for d in r.detections if d in det_by_id))
        by_sensor: dict[str, list[Detection]] = defaultdict(list)
        for did in ids:
            d = det_by_id[did]
            if d.sensor in sensors:
                by_sensor[d.sensor].append(d)
        out = set()
        for sid, dets in by_sensor.items():
            try:
                model, z = measurement_for(sensors[sid], dets)
            except ValueError:
                continue
            k = _states_at(res, np.array([float(d.t) for d in dets]))
            good = k >= 0
            if not np.any(good):
                continue
            if not np.all(good):
                model, z = measurement_for(sensors[sid], [d for d, g in zip(dets, good) if g])
                dets = [d for d, g in zip(dets, good) if g]
                k = k[good]
            nis = leave_one_out_nis(model, z, res.state_x[k], res.state_P[k], kernel)
            gate = chi2_gate(model.dim, gate_probability)
            out.update(d.id for d, v in zip(dets, nis) if np.isfinite(v) and v > gate)
        if not out or len(ids) - len(out) < 2:
            continue
        changed = []
        for r in rows:
            gone = [d for d in r.detections if d in out]
            if not gone:
                changed.append(r)
                continue
            kept = tuple(d for d in r.detections if d not in out)
            kept_sensors = {det_by_id[d].sensor for d in kept if d in det_by_id}
            gone_sensors = {det_by_id[d].sensor for d in gone}
            sens = tuple(s for s in r.sensors if s not in gone_sensors or s in kept_sensors)
            extra = dict(r.extra)
            extra["gated_out"] = list(r.extra.get("gated_out", [])) + gone
            changed.append(replace(r, detections=kept, sensors=sens, extra=extra))
        new_rows[trk] = changed
        rejected[trk] = sorted(out, key=lambda d: float(det_by_id[d].t))
    return new_rows, rejected
