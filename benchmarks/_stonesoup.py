"""Stone Soup's EKF/GNN tracker on DroneShield radar detections (the benchmark peer).

Frame: DroneShield ENU metres, state [e, n, u, ve, vn, vu]; Stone Soup state
[x, vx, y, vy, z, vz] with x = east, y = north, z = up. Stone Soup's
``CartesianToElevationBearingRange`` measures [elevation, bearing, range]
with bearing ``atan2(y, x)`` (counter-clockwise from east), so a compass
azimuth ``az`` is bearing ``pi/2 - az``.

Composition (as in Stone Soup's tutorials): ``ExtendedKalmanPredictor`` on a
3-axis ``ConstantVelocity`` transition, ``ExtendedKalmanUpdater`` with the
radar's elevation-bearing-range model, ``DistanceHypothesiser`` with a
Mahalanobis gate at the chi-square quantile of the gate probability,
``GNNWith2DAssignment``, ``MultiMeasurementInitiator`` (``min_points``
updates before a track is released) and ``UpdateTimeDeleter``. The loop is
the one of Stone Soup's ``MultiTargetTracker`` (associate, update or coast,
delete, initiate), written out so that each scan can be timed alone.
"""
from __future__ import annotations

import datetime as _dt
import gc
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from droneshield.core.types import Detection, Sensor, TrackState
from scipy.stats import chi2

EPOCH = _dt.datetime(2026, 1, 1)
_SS_TO_ENU = [0, 2, 4, 1, 3, 5]  # Stone Soup index of e, n, u, ve, vn, vu


@dataclass
class StoneSoupRun:
    tracks: list[TrackState]
    scan_times_s: list[float]  # wall clock per scan
    scan_cpu_s: list[float] | None = None  # this thread's CPU time per scan


def run_stonesoup(
    radars: Sequence[Sensor],
    batches: Sequence[Sequence[Detection]],
    q_mps2: float,
    gate_probability: float = 0.999,
    min_points: int = 3,
    delete_after_s: float = 3.0,
    prior_speed_sigma_mps: float = 20.0,
) -> StoneSoupRun:
    """Track radar detection batches (one list per scan) with Stone Soup; returns snapshots and per-scan times (s).

    ``q_mps2``: white-noise acceleration spectral density of Stone Soup's
    ``ConstantVelocity`` (m^2/s^3) on each axis.
    """
    from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
    from stonesoup.deleter.time import UpdateTimeDeleter
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.initiator.simple import MultiMeasurementInitiator
    from stonesoup.measures import Mahalanobis
    from stonesoup.models.measurement.nonlinear import CartesianToElevationBearingRange
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        ConstantVelocity,
    )
    from stonesoup.predictor.kalman import ExtendedKalmanPredictor
    from stonesoup.types.angle import Bearing, Elevation
    from stonesoup.types.array import CovarianceMatrix, StateVector
    from stonesoup.types.detection import Detection as SSDetection
    from stonesoup.types.state import GaussianState
    from stonesoup.updater.kalman import ExtendedKalmanUpdater

    models = {}
    for s in radars:
        if s.sigma_range_m is None or s.sigma_el_deg is None:
            raise ValueError(f"sensor {s.id!r}: the Stone Soup peer needs an az/el/range radar")
        models[s.id] = CartesianToElevationBearingRange(
            ndim_state=6,
            mapping=(0, 2, 4),
            noise_covar=np.diag([np.radians(s.sigma_el_deg) ** 2, np.radians(s.sigma_az_deg) ** 2, s.sigma_range_m**2]),
            translation_offset=StateVector(list(s.position)),
        )
    first = next(iter(models.values()))
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(q_mps2)] * 3)
    predictor = ExtendedKalmanPredictor(transition)
    updater = ExtendedKalmanUpdater(measurement_model=first)
    gate = float(np.sqrt(chi2.ppf(gate_probability, 3)))
    hypothesiser = DistanceHypothesiser(predictor, updater, measure=Mahalanobis(), missed_distance=gate)
    associator = GNNWith2DAssignment(hypothesiser)
    deleter = UpdateTimeDeleter(time_since_update=_dt.timedelta(seconds=delete_after_s))
    v2 = prior_speed_sigma_mps**2
    prior = GaussianState(StateVector([0.0] * 6), CovarianceMatrix(np.diag([100.0, v2, 100.0, v2, 100.0, v2])))
    initiator = MultiMeasurementInitiator(
        prior_state=prior,
        deleter=deleter,
        data_associator=associator,
        updater=updater,
        min_points=min_points,
    )

    tracks = set()
    times: list[float] = []
    cpu: list[float] = []
    ids = {}
    # As for our tracker (benchmarks/_common.run_ours): the harness's heap is kept out of
    # the garbage collector's full scans during the timed loop, and the snapshots kept as
    # plain tuples; Stone Soup's own objects (its tracks and their histories) stay in view.
    gc.collect()
    gc.freeze()
    kept: list[tuple] = []
    try:
        for batch in batches:
            dets = set()
            for d in batch:
                if d.sensor not in models or d.az_deg is None or d.el_deg is None or d.range_m is None:
                    continue
                z = StateVector([Elevation(np.radians(d.el_deg)), Bearing(np.pi / 2 - np.radians(d.az_deg)), d.range_m])
                dets.add(SSDetection(z, timestamp=EPOCH + _dt.timedelta(seconds=d.t), measurement_model=models[d.sensor]))
            if not dets:
                continue
            t_scan = max(d.timestamp for d in dets)
            c0 = time.thread_time()
            t0 = time.perf_counter()
            associations = associator.associate(tracks, dets, t_scan)
            used = set()
            updated = []
            for track, hyp in associations.items():
                if hyp:
                    track.append(updater.update(hyp))
                    used.add(hyp.measurement)
                    updated.append(track)
                else:
                    track.append(hyp.prediction)
            tracks -= deleter.delete_tracks(tracks)
            new = initiator.initiate(dets - used, t_scan)
            tracks |= new
            times.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
            for track in list(updated) + list(new):
                st = track.state
                x = np.asarray(st.state_vector, float).ravel()[_SS_TO_ENU]
                P = np.asarray(st.covar, float)[np.ix_(_SS_TO_ENU, _SS_TO_ENU)]
                tid = ids.setdefault(track.id, len(ids))
                kept.append(((st.timestamp - EPOCH).total_seconds(), tid, "confirmed", tuple(x[:3].tolist()),
                             tuple(x[3:].tolist()), tuple(map(tuple, P.tolist()))))
    finally:
        gc.unfreeze()
    out = [TrackState(*k) for k in kept]
    return StoneSoupRun(out, times, cpu)


def tune_stonesoup(radars, batches, q_grid: Sequence[float], score) -> tuple[float, StoneSoupRun, dict]:
    """Best process noise of ``q_grid`` by ``score(tracks) -> GOSPA``; returns (q, run, {q: gospa})."""
    best = None
    table = {}
    for q in q_grid:
        run = run_stonesoup(radars, batches, q)
        g = score(run.tracks)
        table[q] = g
        if best is None or g < best[0]:
            best = (g, q, run)
    return best[1], best[2], table
