"""Memory on an endless stream: 1 hour of 10 Hz radar scans of 20 targets through one Tracker.

    .venv/bin/python benchmarks/memory_stream.py [--hours 1] [--targets 20] [--chunk-s 60] [--quick]

The detections are generated lazily, ``--chunk-s`` seconds at a time, from
closed analytic paths (each target circles its own centre at its own radius,
speed and height wobble, so it stays in coverage for the whole hour) through
the simulator's radar model (``droneshield.sim.sensors``); one chunk is in
memory at a time and nothing of it is kept. The resident set size is read
from ``/proc/self/status`` (VmRSS) after the first chunk (start) and after
every ``--sample-every-s``; "flat" means the RSS at the end is within
``--flat-mib`` of the RSS at the first sample after warm-up. Also reported:
the tracker's track count over time and a GOSPA of the last chunk (to show
the tracker was still tracking, not merely small).
"""
from __future__ import annotations

import gc
import time

import _common as C
import numpy as np


def paths(n: int, seed: int):
    rng = np.random.default_rng([seed, 77])
    centre = rng.uniform(-1200.0, 1200.0, (n, 2))
    radius = rng.uniform(80.0, 300.0, n)
    speed = rng.uniform(5.0, 18.0, n)
    phase = rng.uniform(0, 2 * np.pi, n)
    sense = rng.choice([-1.0, 1.0], n)
    h0 = rng.uniform(40.0, 150.0, n)
    return centre, radius, speed / radius * sense, phase, h0


def chunk_trajectories(params, t0_s: float, dur_s: float, dt_s: float):
    from droneshield.sim.kinematics import Trajectories

    centre, radius, omega, phase, h0 = params
    t = np.arange(0.0, dur_s + 1e-9, dt_s)
    T = (t0_s + t)[None, :]
    ang = phase[:, None] + omega[:, None] * T
    e = centre[:, 0:1] + radius[:, None] * np.sin(ang)
    n = centre[:, 1:2] + radius[:, None] * np.cos(ang)
    u = h0[:, None] + 10.0 * np.sin(0.05 * T + phase[:, None])
    ve = radius[:, None] * omega[:, None] * np.cos(ang)
    vn = -radius[:, None] * omega[:, None] * np.sin(ang)
    vu = 0.5 * np.cos(0.05 * T + phase[:, None])
    P = np.stack([e, n, u], -1)
    V = np.stack([ve, vn, vu], -1)
    return Trajectories(t_s=t, position=P, velocity=V, alive=np.ones(P.shape[:2], bool))


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--hours", type=float, default=1.0)
    p.add_argument("--targets", type=int, default=20)
    p.add_argument("--chunk-s", type=float, default=60.0)
    p.add_argument("--rate-hz", type=float, default=10.0)
    p.add_argument("--sample-every-s", type=float, default=300.0)
    p.add_argument("--flat-mib", type=float, default=20.0)
    args = p.parse_args(argv)
    if args.quick:
        args.hours, args.chunk_s, args.sample_every_s, args.targets = 30.0 / 3600.0, 10.0, 10.0, 10
    C.single_core()

    from droneshield.core.types import Sensor, Site
    from droneshield.tracking import Tracker

    from droneshield.evaluation import evaluate_tracks

    dt = 1.0 / args.rate_hz
    radar = Sensor(id="radar", type="radar", position=(0.0, 0.0, 5.0), sigma_az_deg=0.5, sigma_el_deg=0.5,
                   sigma_range_m=5.0, p_detect=0.9, clutter_per_scan=1.0, max_range_m=3000.0, scan_period_s=dt,
                   extra={"phase_s": 0.0})
    site = Site(sensors=(radar,))
    params = paths(args.targets, args.seed)
    ids = [f"d{i}" for i in range(args.targets)]
    tracker = Tracker(site)
    total_s = args.hours * 3600.0
    n_chunks = int(np.ceil(total_s / args.chunk_s - 1e-9))
    samples = []
    next_sample = 0.0
    t_proc = 0.0
    n_det = 0
    id_next = 0
    last = None
    wall0 = time.perf_counter()
    for c in range(n_chunks):
        t0 = c * args.chunk_s
        dur = min(args.chunk_s, total_s - t0)
        traj = chunk_trajectories(params, t0, dur, dt)
        # the sim's scans cover [0, dur]; the next chunk starts at dur, so drop the shared end scan
        dets = [d for d in C.observe(site, traj, ids, ["drone"] * len(ids), args.seed, dur, t_offset_s=t0,
                                     id_start=id_next) if d.t < t0 + dur - 1e-9 or c == n_chunks - 1]
        id_next += len(dets)
        n_det += len(dets)
        out = []
        for batch in C.scan_batches(dets, dt, t0_s=t0):
            a = time.perf_counter()
            out.extend(tracker.process(batch))
            t_proc += time.perf_counter() - a
        if t0 + dur >= next_sample - 1e-9 or c == n_chunks - 1:
            gc.collect()
            samples.append({"t_s": t0 + dur, "rss_mib": C.rss_mib(), "n_tracks": int(tracker.n_tracks),
                            "n_confirmed": len(tracker.tracks("confirmed"))})
            next_sample += args.sample_every_s
        if c == n_chunks - 1:  # kept after the last RSS sample: only to score the last chunk
            last = (C.truth_states(traj, ids, t_offset_s=t0), out)
        del traj, dets
    truth, snaps = last
    g = evaluate_tracks(truth, snaps).summary()
    start, end = samples[0]["rss_mib"], samples[-1]["rss_mib"]
    C.emit({
        "benchmark": "memory_stream",
        "quick": bool(args.quick),
        "duration_s": total_s,
        "targets": args.targets,
        "rate_hz": args.rate_hz,
        "n_detections": n_det,
        "rss_start_mib": start,
        "rss_end_mib": end,
        "rss_growth_mib": end - start,
        "rss_growth_after_first_sample_period_mib": end - samples[min(1, len(samples) - 1)]["rss_mib"],
        "rss_max_mib": max(s["rss_mib"] for s in samples),
        "flat": abs(end - start) <= args.flat_mib,
        "flat_threshold_mib": args.flat_mib,
        "samples": samples,
        "tracking_time_s": t_proc,
        "wall_time_s": time.perf_counter() - wall0,
        "last_chunk": {k: g[k] for k in ("gospa_mean", "rmse_m", "n_truth", "n_tracks", "mota")},
        "stats": dict(tracker.stats),
    })
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
