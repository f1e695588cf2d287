r"""Online fixed-lag smoothing at the tracker's pace (GTSAM ``IncrementalFixedLagSmoother``).

What is estimated: for every live track, its 6-D ENU state ``[e, n, u, ve,
vn, vu]`` (m, m/s) at each of its updates within the last ``lag_s`` seconds
(default 5 s); older states are marginalised out by iSAM2. What constrains
them: the track's first filter posterior (covariance inflated by
``prior_inflation``), the exact linear motion factor between consecutive
updates (:func:`factors.motion_rows`), and every detection the tracker
associated, through the tracker's measurement models.

Departure from the batch smoother, on purpose: a detection enters as a
*linearised* factor, its Jacobian evaluated (vectorised over all tracks of
the scan, one call per sensor) at the tracker's posterior for that update and
the robust weight frozen there. A Python ``CustomFactor`` called back from
inside iSAM2 costs about 0.3 ms per call (gtsam 4.3, measured), which alone
would exceed the 5 ms per-step budget at 20 tracks; the filter posterior is
within a few sigma of the smoothed state, where the linearisation error is
second order. The batch smoother (:mod:`.batch`) relinearises everything.
The default motion model is CV 3 / 0.3 m^2/s^3 (:func:`~.batch.cv_motion`),
not the batch smoother's OU climb rate, whose stationary first-state prior
this smoother does not add.

Use::

    fl = FixedLagSmoother(site, lag_s=5.0)
    for snapshots in stream_of_tracker_outputs:          # list[TrackState] per scan
        smoothed = fl.update(snapshots, detections_of_this_scan)
    fl.window(track_id)     # smoothed TrackState rows of one track inside the lag

Rows returned by :meth:`update` are the newest state of each track. At the
newest time a fixed-lag smoother has no future data, so its posterior is the
filtering posterior: by default those rows carry the tracker's covariance
(``covariances=True`` asks iSAM2 for the marginal instead, about 0.2 ms per
track). :meth:`window` always returns iSAM2's marginal covariances.
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import gtsam
import numpy as np
from droneshield.core.types import Detection, Site, TrackState

from ..measurements import measurement_for
from .batch import SmoothingIssue, _spd, cv_motion
from .engine import robust_weight
from .factors import motion_rows

__all__ = ["FixedLagSmoother"]


@dataclass
class _TrackKeys:
    keys: list[int]
    times: list[float]
    snaps: list[TrackState]


class FixedLagSmoother:
    """Fixed-lag smoother over all tracks of a stream (ENU m, m/s, s); see the module doc."""

    def __init__(self, site: Site, lag_s: float = 5.0, motion=None, kernel: str = "huber",
                 prior_inflation: float = 100.0, covariances: bool = False, factorization: str = "CHOLESKY"):
        if not (np.isfinite(lag_s) and lag_s > 0):
            raise ValueError(f"lag_s must be finite and > 0, got {lag_s!r}")
        self.site = site
        self.lag_s = float(lag_s)
        self.motion = cv_motion() if motion is None else motion
        self.kernel = kernel
        self.prior_inflation = float(prior_inflation)
        self.covariances = covariances
        params = gtsam.ISAM2Params()
        params.setFactorization(factorization)
        self._smoother = gtsam.IncrementalFixedLagSmoother(self.lag_s, params)
        self._sensors = site.sensors_by_id()
        self._tracks: dict[Any, _TrackKeys] = {}
        self._next_key = 0
        self._unit6 = gtsam.noiseModel.Unit.Create(6)
        self._units: dict[int, Any] = {}
        self.issues: list[SmoothingIssue] = []
        self._newest: float | None = None

    def _unit(self, d):
        u = self._units.get(d)
        if u is None:
            u = self._units[d] = gtsam.noiseModel.Unit.Create(d)
        return u

    @staticmethod
    def _lcf(jf, keys):
        zero = gtsam.Values()
        for k in keys:
            zero.insert(int(k), np.zeros(6))
        return gtsam.LinearContainerFactor(jf, zero)

    def update(self, snapshots: Iterable[TrackState], detections: Mapping[Any, Detection] | Iterable[Detection]) -> list[TrackState]:
        """Add one scan's tracker rows and their detections; returns the smoothed newest row of each track.

        ``detections``: the scan's detections (or an id -> Detection map); ids a
        row lists but that are not given are reported in :attr:`issues`.
        """
        from droneshield.core.frames import with_enu_position

        sensors = self.site.sensors_by_id()
        pairs = detections.items() if isinstance(detections, Mapping) else ((d.id, d) for d in detections)
        det_by_id = {k: with_enu_position(d, self.site, sensors) for k, d in pairs}
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        stamps = gtsam.FixedLagSmootherKeyTimestampMap()
        pending: dict[str, list] = defaultdict(list)  # sensor -> [(detection, key, x_lin)]
        touched = []
        inserted = set()
        motion_pending = []  # (previous key, key, dt): one vectorised motion_rows call per scan
        for s in snapshots:
            if s.status == "deleted":
                self._tracks.pop(s.track, None)
                continue
            tk = self._tracks.get(s.track)
            x = s.state
            if tk is not None and float(s.t) < tk.times[-1] - 1e-9:
                self.issues.append(SmoothingIssue(f"row at t={s.t} is older than the track's last row; skipped",
                                                  s.track))
                continue
            if not (np.all(np.isfinite(x)) and np.isfinite(s.t)):
                self.issues.append(SmoothingIssue("row with a non-finite time or state; skipped", s.track))
                continue
            if tk is not None and abs(s.t - tk.times[-1]) <= 1e-9:
                key = tk.keys[-1]
                tk.snaps[-1] = s
            else:
                key = self._next_key
                self._next_key += 1
                values.insert(key, x)
                inserted.add(key)
                stamps.insert((key, float(s.t)))
                if tk is None:
                    P0 = _spd(s.covariance_array * self.prior_inflation)
                    graph.add(gtsam.PriorFactorVector(key, x, gtsam.noiseModel.Gaussian.Covariance(P0)))
                    tk = self._tracks[s.track] = _TrackKeys([key], [float(s.t)], [s])
                else:
                    motion_pending.append((tk.keys[-1], key, float(s.t) - tk.times[-1]))
                    tk.keys.append(key)
                    tk.times.append(float(s.t))
                    tk.snaps.append(s)
            touched.append(s.track)
            for did in s.detections:
                d = det_by_id.get(did)
                if d is None:
                    self.issues.append(SmoothingIssue("detection id not given to the smoother", s.track, did))
                    continue
                if d.sensor not in self._sensors:
                    self.issues.append(SmoothingIssue("unknown sensor", s.track, did, d.sensor))
                    continue
                pending[d.sensor].append((d, key, x))
        if motion_pending:
            # tracks of one scan mostly share their time step: whiten each distinct step once
            dts = np.array([m[2] for m in motion_pending])
            uniq, inv = np.unique(np.round(dts, 9), return_inverse=True)
            Au, Bu = motion_rows(self.motion, uniq)
            Aa, Ab = Au[inv], Bu[inv]
            for (ka, kb, _), A1, A2 in zip(motion_pending, Aa, Ab):
                jf = gtsam.JacobianFactor(int(ka), np.ascontiguousarray(A1), int(kb), np.ascontiguousarray(A2),
                                          np.zeros(6), self._unit6)
                graph.add(self._lcf(jf, [ka, kb]))
        for sid, items in pending.items():
            sensor = self._sensors[sid]
            try:
                model, z = measurement_for(sensor, [it[0] for it in items])
            except ValueError:
                good = []
                for it in items:  # isolate the detections the model cannot use; keep the rest
                    try:
                        measurement_for(sensor, [it[0]])
                        good.append(it)
                    except ValueError as exc:
                        self.issues.append(SmoothingIssue(str(exc), None, it[0].id, sid))
                if not good:
                    continue
                items = good
                model, z = measurement_for(sensor, [it[0] for it in items])
            X = np.array([it[2] for it in items])
            R = np.broadcast_to(model.R(), (len(items), model.dim, model.dim))
            sig = np.sqrt(np.einsum("nii->ni", R))
            r = model.residual(z, model.h(X)) / sig
            J = np.asarray(model.jacobian(X), dtype=float) / sig[:, :, None]
            sw = np.sqrt(robust_weight(np.linalg.norm(r, axis=1), self.kernel, dim=model.dim))
            A = J * sw[:, None, None]
            b = (np.einsum("nij,nj->ni", J, X) + r) * sw[:, None]
            unit = self._unit(model.dim)
            for i, it in enumerate(items):
                jf = gtsam.JacobianFactor(int(it[1]), np.ascontiguousarray(A[i]), b[i], unit)
                graph.add(self._lcf(jf, [it[1]]))
        if graph.size() == 0 and values.size() == 0:
            return []
        try:
            self._smoother.update(graph, values, stamps)
        except RuntimeError as exc:
            self.issues.append(SmoothingIssue(f"fixed-lag update failed ({str(exc).strip().splitlines()[0]}); "
                                              "scan skipped"))
            for trk in list(self._tracks):  # forget this scan's keys so the bookkeeping matches the smoother
                tk = self._tracks[trk]
                keep = [i for i, k in enumerate(tk.keys) if k not in inserted]
                if not keep:
                    del self._tracks[trk]
                    continue
                tk.keys[:] = [tk.keys[i] for i in keep]
                tk.times[:] = [tk.times[i] for i in keep]
                tk.snaps[:] = [tk.snaps[i] for i in keep]
            return []
        self._forget_old()
        estimate = self._smoother.calculateEstimate()  # one back-substitution for all keys
        return [self._row(tr, -1, estimate) for tr in dict.fromkeys(touched) if tr in self._tracks]

    def _forget_old(self):
        """Drop keys the smoother has marginalised (timestamp older than newest - lag)."""
        newest = max((tk.times[-1] for tk in self._tracks.values()), default=None)
        if newest is None:
            return
        self._newest = newest if self._newest is None else max(self._newest, newest)
        cutoff = self._newest - self.lag_s
        for trk in list(self._tracks):
            tk = self._tracks[trk]
            if tk.times[-1] < cutoff:
                del self._tracks[trk]  # the whole track left the window: it is no longer live
                continue
            n = 0
            while n < len(tk.keys) - 1 and tk.times[n] < cutoff:
                n += 1
            if n:
                del tk.keys[:n], tk.times[:n], tk.snaps[:n]

    def _row(self, track, i: int, estimate=None, covariances: bool | None = None) -> TrackState:
        tk = self._tracks[track]
        key = tk.keys[i]
        x = (estimate if estimate is not None else self._smoother.calculateEstimate()).atVector(key)
        s = tk.snaps[i]
        cov = s.covariance
        if self.covariances if covariances is None else covariances:
            try:
                cov = tuple(tuple(map(float, r)) for r in _spd(np.asarray(self._smoother.marginalCovariance(key)), 1e-12))
            except RuntimeError:
                pass
        extra = dict(s.extra)
        extra["fixed_lag"] = True
        return TrackState(t=s.t, track=s.track, status=s.status, position=(float(x[0]), float(x[1]), float(x[2])),
                          velocity=(float(x[3]), float(x[4]), float(x[5])), covariance=cov,
                          detections=s.detections, sensors=s.sensors, extra=extra)

    def window(self, track) -> list[TrackState]:
        """Smoothed rows of ``track`` inside the lag window, oldest first (empty when unknown)."""
        if track not in self._tracks:
            return []
        estimate = self._smoother.calculateEstimate()
        return [self._row(track, i, estimate, covariances=True) for i in range(len(self._tracks[track].keys))]

    @property
    def track_ids(self) -> list:
        return list(self._tracks)
