"""Shared helpers of the benchmark scripts (not part of the library).

Every benchmark prints ONE JSON object on stdout and accepts ``--quick`` for a
CI smoke run. Times are wall-clock seconds of the tracking call alone
(``time.perf_counter``), never of simulation or evaluation; next to it the
thread's CPU time per call (``time.thread_time``): what the call costs on one
core whatever else shares the machine. Frame: ENU metres.
"""
from __future__ import annotations

import argparse
import gc
import json
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from droneshield.core.types import Detection, TrackState


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--quick", action="store_true", help="a seconds-long smoke run for CI")
    p.add_argument("--seed", type=int, default=1, help="simulation seed")
    return p


def single_core() -> None:
    """Run on one core: BLAS/OpenMP pools limited to one thread (the tracker itself is single-threaded).

    The process is not pinned to a fixed CPU: on a shared machine a fixed CPU
    may be the busy one; one thread never uses more than one core at a time.
    """
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:
        pass


def emit(obj: dict[str, Any]) -> None:
    """Print the benchmark's JSON object (NaN/inf become null)."""
    print(json.dumps(_clean(obj), allow_nan=False, indent=None))
    sys.stdout.flush()


def _clean(v):
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(float(v)) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def rss_mib() -> float:
    """Resident set size of this process (MiB) from /proc/self/status VmRSS."""
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def scan_batches(detections: Iterable[Detection], period_s: float, t0_s: float | None = None) -> list[list[Detection]]:
    """Group detections into consecutive windows of ``period_s`` seconds (time-sorted inside)."""
    dets = sorted(detections, key=lambda d: d.t)
    if not dets:
        return []
    start = dets[0].t if t0_s is None else t0_s
    out: list[list[Detection]] = []
    cur_k = None
    for d in dets:
        k = math.floor((d.t - start) / period_s + 1e-9)
        if k != cur_k:
            out.append([])
            cur_k = k
        out[-1].append(d)
    return out


def sensor_scans(detections: Iterable[Detection]) -> list[list[Detection]]:
    """One batch per sensor scan: detections of one sensor with the same time, in time order
    (how a streaming deployment hands reports to the tracker as each sensor delivers them)."""
    groups: dict[tuple, list[Detection]] = {}
    for d in detections:
        groups.setdefault((d.t, d.sensor), []).append(d)
    return [groups[k] for k in sorted(groups, key=lambda k: (k[0], str(k[1])))]


@dataclass
class OursRun:
    tracks: list[TrackState]
    scan_times_s: list[float]  # wall clock per call
    stats: dict[str, Any]
    n_scans: int
    scan_cpu_s: list[float] | None = None  # this thread's CPU time per call (immune to other processes' load)


def run_ours(site, batches: Sequence[Sequence[Detection]], config: Any = None, **overrides) -> OursRun:
    """Feed each batch to :class:`droneshield.tracking.Tracker`; time each ``process`` call."""
    from droneshield.tracking import Tracker

    tracker = Tracker(site, config, **overrides)
    kept: list[tuple] = []
    times: list[float] = []
    cpu: list[float] = []
    # The scenario's detections, truth and earlier runs' results are held in memory by this
    # harness (a deployment reads its stream and keeps none of it): moved out of the
    # collector's view for the timed loop, so that its full collections scan what the
    # tracker holds, not the harness's heap (see _plain).
    gc.collect()
    gc.freeze()
    try:
        _feed(tracker, batches, kept, times, cpu)
    finally:
        gc.unfreeze()
    out = [TrackState(*k[:-1], extra=dict(k[-1])) for k in kept]
    out.extend(tracker.flush())
    return OursRun(out, times, dict(tracker.stats), len(batches), cpu)


def _feed(tracker, batches, kept, times, cpu):
    for batch in batches:
        c0 = time.thread_time()
        t0 = time.perf_counter()
        snaps = tracker.process(batch)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        kept.extend(_plain(s) for s in snaps)


def _plain(s: TrackState) -> tuple:
    """A snapshot as nested tuples of numbers and strings, for the harness to keep.

    A streaming deployment writes each snapshot out (``droneshield track`` -> tracks.jsonl)
    and keeps none; this harness keeps every one for the evaluation. Held as dataclass
    instances (about 100,000 in saturation-300) they are objects Python's cyclic garbage
    collector scans at each full collection, inside whichever ``process`` call triggers
    it: one pause of 230-330 ms at t = 37.8 s there, gone with ``gc.disable()``. Tuples
    of numbers and strings are left out of those scans. Turned back into TrackState
    (the same values) after the timed loop.
    """
    return (s.t, s.track, s.status, tuple(s.position), tuple(s.velocity), tuple(map(tuple, s.covariance)),
            tuple(s.detections), tuple(s.sensors), tuple(s.extra.items()))


def timing_summary(times_s: Sequence[float]) -> dict[str, float]:
    """Median, mean, p99 and max of per-scan times, in milliseconds."""
    a = np.asarray(times_s, float) * 1e3
    if a.size == 0:
        return {"median_ms": None, "mean_ms": None, "p99_ms": None, "max_ms": None, "n_scans": 0}
    return {
        "median_ms": float(np.median(a)),
        "mean_ms": float(np.mean(a)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(np.max(a)),
        "n_scans": int(a.size),
    }


def confirmed(tracks: Iterable[TrackState]) -> list[TrackState]:
    return [s for s in tracks if s.status == "confirmed"]


def metric_subset(summary: dict[str, Any]) -> dict[str, Any]:
    keys = (
        "gospa_mean",
        "gospa_loc",
        "gospa_missed",
        "gospa_false",
        "ospa_mean",
        "mota",
        "motp_m",
        "id_switches",
        "rmse_m",
        "nees_mean",
        "nees_interval_95",
        "nees_interval_95_correlated",
        "nees_effective_samples",
        "false_tracks_per_step",
        "n_truth",
        "n_tracks",
    )
    return {k: summary.get(k) for k in keys}


def ratio(a, b):
    if a is None or b is None or b == 0:
        return None
    return float(a) / float(b)


# --------------------------------------------------------------------------- simulated sensors


def observe(site, traj, ids: Sequence[str], kinds, seed: int, duration_s: float, t_offset_s: float = 0.0, id_start: int = 0,
            rf_link: str = "standard", size_m: float = 0.35, environment=None) -> list[Detection]:
    """Detections of every sensor of ``site`` of the trajectories ``traj`` (sim ``Trajectories``), via the
    simulator's sensor models (``droneshield.sim.sensors.simulate_sensor``).

    ``ids`` (n,) truth ids; ``kinds`` (n,) object kinds ("drone", "aircraft", "bird"); times of the
    trajectories start at 0 and ``t_offset_s`` is added to every detection
    (so a long stream can be simulated chunk by chunk). Detection ids count
    from ``id_start``; ``extra["truth_id"]`` names the object (None for
    clutter; evaluation only, the tracker never reads it).
    """
    from droneshield.sim.environment import Environment
    from droneshield.sim.sensors import ObjectInfo, simulate_sensor

    n = traj.position.shape[0]
    kinds = np.asarray(kinds, dtype=object)
    info = ObjectInfo(
        ids=np.asarray(list(ids), dtype=object),
        kind=kinds,
        rf_link=np.full(n, rf_link, dtype=object),
        size_m=np.full(n, size_m, float),
        icao24=np.full(n, None, dtype=object),
        callsign=np.full(n, None, dtype=object),
    )
    env = environment or Environment()
    raw = []
    for j, s in enumerate(site.sensors):
        rng = np.random.default_rng([seed, j, round(t_offset_s * 1000)])
        raw.extend((s.id, r) for r in simulate_sensor(s, traj, info, env, duration_s, rng, origin=site.origin))
    raw.sort(key=lambda sr: sr[1].t)
    out = []
    for k, (sid, r) in enumerate(raw):
        out.append(Detection(t=r.t + t_offset_s, sensor=sid, id=id_start + k, **r.fields, extra={"truth_id": r.truth_id}))
    return out


def truth_states(traj, ids: Sequence[str], kind: str = "drone", t_offset_s: float = 0.0, every: int = 1):
    """Truth records of sim ``Trajectories`` (every ``every``-th sample), ENU m, m/s."""
    from droneshield.core.types import TruthState

    out = []
    for k in range(0, traj.t_s.size, every):
        t = float(traj.t_s[k]) + t_offset_s
        for i, oid in enumerate(ids):
            if traj.alive[i, k]:
                out.append(TruthState(t=t, id=oid, position=tuple(map(float, traj.position[i, k])),
                                      velocity=tuple(map(float, traj.velocity[i, k])), kind=kind))
    return out


# --------------------------------------------------------------------------- named scenarios

RADAR_SCENARIO = "radar"


@dataclass
class Scenario:
    """A simulated run: site, detections (time order), truth, and the scan period used for batching."""

    name: str
    site: Any
    detections: list[Detection]
    truth: list
    scan_period_s: float
    sim: Any = None

    @property
    def radars(self):
        return tuple(s for s in self.site.sensors if s.type == "radar")


def simulate(name: str, seed: int, targets: int | None = None, duration_s: float | None = None,
             scan_period_s: float | None = None) -> Scenario:
    """Simulate a named scenario of ``droneshield.sim`` (optionally resized / shortened).

    ``scan_period_s`` (default: the slowest radar's, else 1 s) is the batch
    length handed to the trackers per call.
    """
    from droneshield.sim.scenario import load_scenario
    from droneshield.sim.scenario import simulate as sim_run

    sc = load_scenario(name)
    if targets is not None:
        sc = sc.with_targets(int(targets))
    if duration_s is not None:
        sc = sc.with_duration(float(duration_s))
    res = sim_run(sc, seed)
    detections = through_formats(res.detections, res.site)
    if scan_period_s is None:
        radars = [s.scan_period_s for s in res.site.sensors if s.type == "radar"]
        scan_period_s = max(radars) if radars else 1.0
    return Scenario(name, res.site, detections, res.truth, float(scan_period_s), res)


def through_formats(detections: Sequence[Detection], site) -> list[Detection]:
    """Detections as ``droneshield track`` would see them: written and read back by ``core.formats``
    with the site (so ADS-B lat/lon get their ENU position, exactly as from a file)."""
    import io

    from droneshield.core import formats

    buf = io.StringIO()
    formats.write_detections(buf, detections)
    buf.seek(0)
    res = formats.read_detections(buf, site=site)
    if res.issues:
        raise ValueError("simulated detections failed validation: " + "; ".join(map(str, res.issues[:5])))
    return list(res.records)


def radar_scenario(n_targets: int, duration_s: float, seed: int) -> Scenario:
    """The simulator's radar-only scenario with ``n_targets`` drones."""
    return simulate(RADAR_SCENARIO, seed, targets=n_targets, duration_s=duration_s)
