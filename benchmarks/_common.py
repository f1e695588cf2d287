"""Shared helpers of the benchmark scripts (not part of the library).

Every benchmark prints ONE JSON object on stdout and accepts ``--quick`` for a
CI smoke run. Times are wall-clock seconds of the tracking call alone
(``time.perf_counter``), never of simulation or evaluation. Frame: ENU metres.
"""
from __future__ import annotations

import argparse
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
    """Pin BLAS/OpenMP pools to one thread (the floors are on one core); call before numpy work."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:
        pass
    if hasattr(os, "sched_setaffinity"):
        try:
            cpus = sorted(os.sched_getaffinity(0))
            os.sched_setaffinity(0, {cpus[0]})
        except OSError:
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


@dataclass
class OursRun:
    tracks: list[TrackState]
    scan_times_s: list[float]
    stats: dict[str, Any]
    n_scans: int


def run_ours(site, batches: Sequence[Sequence[Detection]], config: Any = None, **overrides) -> OursRun:
    """Feed each batch to :class:`droneshield.tracking.Tracker`; time each ``process`` call."""
    from droneshield.tracking import Tracker

    tracker = Tracker(site, config, **overrides)
    out: list[TrackState] = []
    times: list[float] = []
    for batch in batches:
        t0 = time.perf_counter()
        snaps = tracker.process(batch)
        times.append(time.perf_counter() - t0)
        out.extend(snaps)
    out.extend(tracker.flush())
    return OursRun(out, times, dict(tracker.stats), len(batches))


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
        "false_tracks_per_step",
        "n_truth",
        "n_tracks",
    )
    return {k: summary.get(k) for k in keys}


def ratio(a, b):
    if a is None or b is None or b == 0:
        return None
    return float(a) / float(b)
