"""Real aircraft motion: ADS-B recordings from the ``traffic`` package through simulated sensors and our tracker.

    .venv/bin/python benchmarks/real_adsb.py [--window-s 300] [--scale 0.1] [--sample PATH] [--quick]

Data: the ``quickstart`` collection of ``traffic`` (``traffic/data/samples/
collections/quickstart.json.gz``: 213 aircraft over France, 1 s spacing).
Found, in order, at ``--sample``, inside an installed ``traffic`` package, or
inside a ``traffic-*.whl`` in ``<repo>/.whl/`` (``pip download traffic
--no-deps -d .whl`` fetches it; read straight from the wheel, nothing is
installed). Without it the script prints ``{"skipped": ...}`` and exits 0.

Geometry: latitude/longitude/altitude (ft) go to ENU metres about the
recording's median position (``droneshield.core.frames.geodetic_to_enu``);
then positions and velocities are scaled by ``--scale`` (default 0.1) about
the origin so that the airspace falls into the site's coverage. Scaling space
but not time keeps every heading change and its timing (turn rates are
unchanged) while speeds (and accelerations) shrink by the same factor:
airliners at 230 m/s become 23 m/s targets, with real, not simulated,
manoeuvres. The window of ``--window-s`` seconds with the most aircraft inside
coverage is used.

Sensors (simulated with ``droneshield.sim.sensors``): a radar at the origin
(az/el/range, 1 Hz) and two RF direction finders 1.5 km away (az/el, 2 Hz);
the objects are simulated as emitting targets (kind ``drone``, standard RF
link) so every sensor can see them. Prints one JSON object: our tracker's
GOSPA, RMSE, NEES, MOTA, ID switches and time per scan.
"""
from __future__ import annotations

import glob
import io
import os
import zipfile

import _common as C
import numpy as np

SAMPLE = "traffic/data/samples/collections/quickstart.json.gz"
FT = 0.3048
KT = 0.514444
FPM = 0.00508


def find_sample(path=None):
    """Bytes of the quickstart sample, or (None, reason)."""
    if path:
        with open(path, "rb") as f:
            return f.read(), path
    import importlib.util

    spec = importlib.util.find_spec("traffic")
    if spec is not None and spec.submodule_search_locations:
        cand = os.path.join(next(iter(spec.submodule_search_locations)), "data/samples/collections/quickstart.json.gz")
        if os.path.exists(cand):
            with open(cand, "rb") as f:
                return f.read(), cand
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for whl in sorted(glob.glob(os.path.join(root, ".whl", "traffic-*.whl"))):
        with zipfile.ZipFile(whl) as z:
            if SAMPLE in z.namelist():
                return z.read(SAMPLE), f"{whl}!{SAMPLE}"
    return None, "traffic quickstart sample not found (pip download traffic --no-deps -d .whl)"


def load_enu(data: bytes):
    """DataFrame of the sample with ENU columns (m) and ENU velocity (m/s) about the median position."""
    import pandas as pd
    from droneshield.core.frames import GeodeticOrigin, geodetic_to_enu

    df = pd.read_json(io.BytesIO(data), compression="gzip")
    df = df.dropna(subset=["latitude", "longitude", "altitude", "groundspeed", "track"])
    df = df[~df["onground"].astype(bool)]
    origin = GeodeticOrigin(float(df.latitude.median()), float(df.longitude.median()), 0.0)
    enu = geodetic_to_enu(df.latitude.to_numpy(), df.longitude.to_numpy(), df.altitude.to_numpy() * FT, origin)
    trk = np.radians(df.track.to_numpy())
    gs = df.groundspeed.to_numpy() * KT
    vz = np.nan_to_num(df.vertical_rate.to_numpy(float)) * FPM
    t = (df.timestamp - df.timestamp.min()).dt.total_seconds().to_numpy()
    out = pd.DataFrame({"icao24": df.icao24.to_numpy(), "t": t, "e": enu[:, 0], "n": enu[:, 1], "u": enu[:, 2],
                        "ve": gs * np.sin(trk), "vn": gs * np.cos(trk), "vu": vz})
    return out, origin


def build_trajectories(df, scale: float, radius_m: float, window_s: float, dt_s: float = 1.0):
    """Pick the densest window and resample each aircraft onto a common grid (sim ``Trajectories``)."""
    from droneshield.sim.kinematics import Trajectories

    inside = np.hypot(df.e.to_numpy(), df.n.to_numpy()) * scale <= radius_m
    d = df[inside]
    starts = np.arange(0.0, max(d.t.max() - window_s, 0.0) + 1.0, 60.0)
    counts = [d[(d.t >= s) & (d.t < s + window_s)].icao24.nunique() for s in starts]
    t0 = float(starts[int(np.argmax(counts))])
    w = d[(d.t >= t0) & (d.t < t0 + window_s)]
    ids = sorted(w.icao24.unique())
    grid = np.arange(0.0, window_s + 1e-9, dt_s)
    n, k = len(ids), grid.size
    P = np.full((n, k, 3), np.nan)
    V = np.full((n, k, 3), np.nan)
    A = np.zeros((n, k), bool)
    for i, a in enumerate(ids):
        g = w[w.icao24 == a].sort_values("t")
        tt = g.t.to_numpy() - t0
        tt, first = np.unique(tt, return_index=True)
        if tt.size < 2:
            continue
        ok = (grid >= tt[0]) & (grid <= tt[-1])
        # no bridging across gaps longer than 5 s in the recording
        j = np.clip(np.searchsorted(tt, grid), 1, tt.size - 1)
        ok &= (tt[j] - tt[j - 1]) <= 5.0
        for c, col in enumerate(("e", "n", "u")):
            P[i, ok, c] = np.interp(grid[ok], tt, g[col].to_numpy()[first]) * scale
        for c, col in enumerate(("ve", "vn", "vu")):
            V[i, ok, c] = np.interp(grid[ok], tt, g[col].to_numpy()[first]) * scale
        A[i] = ok & (np.hypot(P[i, :, 0], P[i, :, 1]) <= radius_m)
    keep = A.any(axis=1)
    P[~A] = np.nan
    V[~A] = np.nan
    traj = Trajectories(t_s=grid, position=P[keep], velocity=V[keep], alive=A[keep])
    return traj, [str(x) for x, kp in zip(ids, keep) if kp], t0


def make_site(radius_m: float):
    from droneshield.core.types import Sensor, Site

    radar = Sensor(id="radar", type="radar", position=(0.0, 0.0, 5.0), sigma_az_deg=0.5, sigma_el_deg=0.5,
                   sigma_range_m=5.0, p_detect=0.9, clutter_per_scan=2.0, max_range_m=radius_m, scan_period_s=1.0)
    rf = [Sensor(id=f"rf{i}", type="rf", position=(1500.0 * np.sin(a), 1500.0 * np.cos(a), 5.0), sigma_az_deg=1.0,
                 sigma_el_deg=2.0, p_detect=0.8, clutter_per_scan=0.5, max_range_m=radius_m + 1500.0,
                 scan_period_s=0.5)
          for i, a in enumerate(np.radians([60.0, 240.0]))]
    return Site(sensors=(radar, *rf))


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--window-s", type=float, default=300.0)
    p.add_argument("--scale", type=float, default=0.1)
    p.add_argument("--radius-m", type=float, default=4000.0, help="coverage radius of the site (m)")
    p.add_argument("--sample", default=None, help="path of quickstart.json.gz")
    p.add_argument("--cutoff-m", type=float, default=50.0)
    args = p.parse_args(argv)
    if args.quick:
        args.window_s = 30.0
    data, where = find_sample(args.sample)
    if data is None:
        C.emit({"benchmark": "real_adsb", "skipped": where})
        return 0
    C.single_core()
    from droneshield.evaluation import evaluate_tracks

    df, origin = load_enu(data)
    traj, ids, t0 = build_trajectories(df, args.scale, args.radius_m, args.window_s)
    site = make_site(args.radius_m)
    dets = C.observe(site, traj, ids, ["drone"] * len(ids), args.seed, args.window_s)
    truth = C.truth_states(traj, ids)
    batches = C.scan_batches(dets, 1.0)
    ours = C.run_ours(site, batches)
    s = evaluate_tracks(truth, ours.tracks, cutoff_m=args.cutoff_m).summary()
    speeds = np.linalg.norm(traj.velocity[traj.alive], axis=-1)
    C.emit({
        "benchmark": "real_adsb",
        "sample": where,
        "quick": bool(args.quick),
        "origin_lat_lon": [origin.lat, origin.lon],
        "window_start_s": t0,
        "window_s": args.window_s,
        "scale": args.scale,
        "n_aircraft": len(ids),
        "max_simultaneous": int(traj.alive.sum(axis=0).max()) if ids else 0,
        "scaled_speed_mps_median": float(np.median(speeds)) if speeds.size else None,
        "n_detections": len(dets),
        "sensors": [x.id for x in site.sensors],
        "ours": {**C.metric_subset(s), "id_switches_per_10_track_min": s["id_switches_per_10_track_min"],
                 "time_per_scan": C.timing_summary(ours.scan_times_s), "stats": ours.stats},
    })
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
