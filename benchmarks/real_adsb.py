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

Truth velocity (``--truth-velocity``): by default the derivative of the
resampled positions, the path the sensors are simulated from
(``path_velocity``); ``recorded`` takes the recording's ground speed and
track instead, which on ``quickstart`` differ from the positions' derivative
by a median 0.72 m/s (scaled) and up to 11.6 m/s. Only the velocity half of the
6-D NEES depends on the choice.

Other samples of the package (``--sample PATH``, e.g. the calibration flights,
the ambulance helicopters, the ``savan`` and ``switzerland`` collections) are
read the same way; ``onground`` and ``vertical_rate`` are optional columns.
A file that cannot be read, or a window with no aircraft inside coverage,
prints ``{"error": ...}`` and exits 2.

``--adsb-feed`` adds the recording's own rows in the window (every airborne
row, stale repeats and glitches included, as a live state-vector feed sends
them) as the reports of an ADS-B receiver, and runs the tracker twice: with
its default ``reject_stale_fixes`` (``ours``) and with it off
(``ours_stale_fixes_taken``), against the cleaned truth.
"""
from __future__ import annotations

import glob
import io
import os
import warnings
import zipfile

import _common as C
import numpy as np

SAMPLE = "traffic/data/samples/collections/quickstart.json.gz"
FT = 0.3048
KT = 0.514444
FPM = 0.00508
GLITCH_VERTICAL_M = 150.0  # of a fix from its aircraft's running median (recording scale, m)
GLITCH_HORIZONTAL_M = 1000.0
REQUIRED = ("timestamp", "icao24", "latitude", "longitude", "altitude", "groundspeed", "track")


def find_sample(path=None):
    """Bytes of the quickstart sample, or (None, reason)."""
    if path:
        try:
            with open(path, "rb") as f:
                return f.read(), path
        except OSError as e:
            return None, f"cannot read --sample {path}: {e.strerror or e}"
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


def read_sample(data: bytes):
    """Every airborne row of the sample, as a live feed would send it: a DataFrame with ENU
    columns (m) and ENU velocity (m/s) about the median position, sorted by aircraft and
    time, with a ``stale`` column (:func:`stale_fixes`), and the origin."""
    import pandas as pd
    from droneshield.core.frames import GeodeticOrigin, geodetic_to_enu

    try:
        df = pd.read_json(io.BytesIO(data), compression="gzip")
    except ValueError as e:
        raise ValueError(f"not a traffic sample (gzipped JSON records): {e}") from None
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise ValueError(f"missing column(s) {missing}; a traffic sample needs {list(REQUIRED)} "
                         f"(optional: onground, vertical_rate), got {sorted(map(str, df.columns))}")
    df = df.dropna(subset=["latitude", "longitude", "altitude", "groundspeed", "track"])
    if "onground" in df.columns:  # not every sample has it (the calibration flights do not)
        df = df[~df["onground"].eq(True).to_numpy()]
    if df.empty:
        raise ValueError("no airborne record with a position, altitude, ground speed and track")
    df = df.sort_values(["icao24", "timestamp"], kind="stable").reset_index(drop=True)
    stale = stale_fixes(df)
    origin = GeodeticOrigin(float(df.latitude.median()), float(df.longitude.median()), 0.0)
    enu = geodetic_to_enu(df.latitude.to_numpy(), df.longitude.to_numpy(), df.altitude.to_numpy() * FT, origin)
    trk = np.radians(df.track.to_numpy())
    gs = df.groundspeed.to_numpy() * KT
    # climb rate (ft/min); a sample without the column is taken as level flight between fixes
    vz = (np.nan_to_num(df.vertical_rate.to_numpy(float)) if "vertical_rate" in df.columns else np.zeros(len(df))) * FPM
    t = (df.timestamp - df.timestamp.min()).dt.total_seconds().to_numpy()
    out = pd.DataFrame({"icao24": df.icao24.to_numpy(), "t": t, "e": enu[:, 0], "n": enu[:, 1], "u": enu[:, 2],
                        "ve": gs * np.sin(trk), "vn": gs * np.cos(trk), "vu": vz, "stale": stale})
    # A held fix repeats the same latitude/longitude, often with a fresh altitude, whose ENU
    # east/north differ from the fix's in the last bits (the ENU axes tilt with distance from
    # the origin): the feed re-sends the fix's horizontal position.
    for c in ("e", "n"):
        out[c] = out[c].where(~stale).groupby(out["icao24"]).ffill()
    return out, origin


def clean_sample(raw):
    """The rows of :func:`read_sample` without stale repeated fixes and single-fix glitches
    (:func:`stale_fixes`, :func:`position_glitches`); counts in ``attrs``."""
    stale = raw["stale"].to_numpy()
    out = raw[~stale].drop(columns="stale").reset_index(drop=True)
    glitch = position_glitches(out)
    out = out[~glitch].reset_index(drop=True)
    out.attrs["stale_fixes_removed"] = int(stale.sum())
    out.attrs["glitches_removed"] = int(glitch.sum())
    return out


def load_enu(data: bytes, clean: bool = True):
    """:func:`read_sample`, then (``clean``) :func:`clean_sample`: the DataFrame and the origin."""
    raw, origin = read_sample(data)
    return (clean_sample(raw) if clean else raw), origin


def stale_fixes(df):
    """Boolean mask of rows whose latitude and longitude repeat the aircraft's previous row
    (rows sorted by aircraft, time).

    A state-vector recording (OpenSky, the source of these samples) is a snapshot per second
    of each aircraft's last known values: when no new position message came, the row repeats
    the last position, and the next new one jumps by the distance flown meanwhile. Resampled
    as it is, the path would be a staircase (held 2-4 s, then a jump of 40-90 m at the scaled
    speeds) that no aircraft flies; interpolated between the fresh fixes it is the flown path.
    """
    same = df["icao24"].eq(df["icao24"].shift())
    return (same & df["latitude"].eq(df["latitude"].shift()) & df["longitude"].eq(df["longitude"].shift())).to_numpy()


def position_glitches(df, window: int = 5, vertical_m: float = GLITCH_VERTICAL_M,
                      horizontal_m: float = GLITCH_HORIZONTAL_M):
    """Boolean mask of single-fix position outliers of each aircraft (rows sorted by aircraft, time).

    ADS-B recordings carry isolated bad fixes: an altitude 3 km off for one sample that the
    next sample takes back (the ``quickstart`` sample has them), a position from a garbled
    message. A fix is an outlier when it lies more than ``vertical_m`` above or below, or more
    than ``horizontal_m`` across, the running median of its aircraft's ``window`` fixes
    centred on it. Where a coordinate changes monotonically across the window (steady flight,
    climbs, descents) its running median is the fix's own value, so real motion is cut only
    at a turn's apex and only if it bends by more than these bounds within five fixes; kept,
    a glitch would be a target that jumps 3 km and back, seen by the simulated sensors.
    """
    g = df.groupby("icao24", sort=False)
    med = {c: g[c].transform(lambda x: x.rolling(window, center=True, min_periods=3).median()) for c in ("e", "n", "u")}
    dz = (df["u"] - med["u"]).abs().to_numpy()
    dh = np.hypot((df["e"] - med["e"]).to_numpy(), (df["n"] - med["n"]).to_numpy())
    return (np.nan_to_num(dz) > vertical_m) | (np.nan_to_num(dh) > horizontal_m)


def path_velocity(P, dt_s: float, fallback=None):
    """Velocity (n, k, 3) of the positions (n, k, 3) on a grid of step ``dt_s``: the derivative of
    the path the simulated sensors see (central differences, one-sided at a segment's ends; NaN
    positions end a segment). Where a sample has no neighbour, ``fallback`` (or NaN).

    A recording's own velocity (ground speed and track from the ADS-B velocity messages) need
    not be the derivative of its positions (separate messages, separate timestamps): on the
    ``quickstart`` window the two differ by a median 0.72 m/s (scaled; 90th percentile 2.6, the
    largest 11.6 m/s) and on the ``bornholm`` calibration flight by 3.3 m/s. The sensors are simulated from
    the positions, so the tracker can only estimate this velocity; scoring its 6-D NEES against
    the other would score the recording's inconsistency.
    """
    V = np.full(P.shape, np.nan) if fallback is None else np.array(fallback, dtype=float, copy=True)
    if P.shape[1] < 2:
        return V
    step = np.diff(P, axis=1) / dt_s  # NaN across a gap
    side = np.full((2,) + P.shape, np.nan)
    side[0, :, 1:], side[1, :, :-1] = step, step  # backward and forward difference at each sample
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a sample with neither neighbour
        d = np.nanmean(side, axis=0)  # central where both exist, one-sided at a segment's ends
    has = np.all(np.isfinite(d), axis=-1)
    V[has] = d[has]
    return V


def build_trajectories(df, scale: float, radius_m: float, window_s: float, dt_s: float = 1.0,
                       truth_velocity: str = "path"):
    """Pick the densest window and resample each aircraft onto a common grid (sim ``Trajectories``).

    ``truth_velocity``: ``"path"`` (default) the derivative of the resampled positions
    (:func:`path_velocity`), ``"recorded"`` the recording's ground speed, track and climb rate.
    """
    if truth_velocity not in ("path", "recorded"):
        raise ValueError(f"truth_velocity must be 'path' or 'recorded', got {truth_velocity!r}")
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
    if truth_velocity == "path":
        V = path_velocity(P, dt_s, fallback=V)
    keep = A.any(axis=1)
    P[~A] = np.nan
    V[~A] = np.nan
    traj = Trajectories(t_s=grid, position=P[keep], velocity=V[keep], alive=A[keep])
    return traj, [str(x) for x, kp in zip(ids, keep) if kp], t0


def adsb_feed(raw, t0: float, window_s: float, scale: float, radius_m: float, sensor: str = "adsb"):
    """The recording's own rows in the window as reports of an ADS-B receiver (scaled ENU
    positions, ``icao24``; stale repeats and glitches included, as a state-vector feed
    sends them), time-sorted."""
    from droneshield.core.types import Detection

    w = raw[(raw.t >= t0) & (raw.t < t0 + window_s)]
    w = w[np.hypot(w.e.to_numpy(), w.n.to_numpy()) * scale <= radius_m].sort_values("t", kind="stable")
    return [Detection(t=float(r.t - t0), sensor=sensor, id=f"adsb{i}", position=(r.e * scale, r.n * scale, r.u * scale),
                      icao24=str(r.icao24))
            for i, r in enumerate(w.itertuples(index=False))]


def make_site(radius_m: float, adsb: bool = False):
    from droneshield.core.types import Sensor, Site

    radar = Sensor(id="radar", type="radar", position=(0.0, 0.0, 5.0), sigma_az_deg=0.5, sigma_el_deg=0.5,
                   sigma_range_m=5.0, p_detect=0.9, clutter_per_scan=2.0, max_range_m=radius_m, scan_period_s=1.0)
    rf = [Sensor(id=f"rf{i}", type="rf", position=(1500.0 * np.sin(a), 1500.0 * np.cos(a), 5.0), sigma_az_deg=1.0,
                 sigma_el_deg=2.0, p_detect=0.8, clutter_per_scan=0.5, max_range_m=radius_m + 1500.0,
                 scan_period_s=0.5)
          for i, a in enumerate(np.radians([60.0, 240.0]))]
    extra = ()
    if adsb:  # the recording's own reports (scaled: a 10-30 m real position error is 1-3 m here)
        extra = (Sensor(id="adsb", type="adsb", position=(0.0, 0.0, 0.0), sigma_pos_m=2.0, p_detect=1.0,
                        clutter_per_scan=0.0, max_range_m=radius_m, scan_period_s=1.0),)
    return Site(sensors=(radar, *rf, *extra))


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--window-s", type=float, default=300.0)
    p.add_argument("--scale", type=float, default=0.1)
    p.add_argument("--radius-m", type=float, default=4000.0, help="coverage radius of the site (m)")
    p.add_argument("--sample", default=None, help="path of quickstart.json.gz")
    p.add_argument("--cutoff-m", type=float, default=50.0)
    p.add_argument("--adsb-feed", action="store_true",
                   help="also feed the recording's own rows (stale repeats and glitches included) as an ADS-B "
                        "receiver's reports, and run the tracker a second time with reject_stale_fixes off")
    p.add_argument("--truth-velocity", choices=("path", "recorded"), default="path",
                   help="truth velocity: the derivative of the positions the sensors see (default) or the "
                        "recording's ground speed and track")
    args = p.parse_args(argv)
    if args.quick:
        args.window_s = 30.0
    data, where = find_sample(args.sample)
    if data is None:
        if args.sample:  # asked for a file that is not there: an error, not a skip
            C.emit({"benchmark": "real_adsb", "error": where})
            return 2
        C.emit({"benchmark": "real_adsb", "skipped": where})
        return 0
    C.single_core()
    from droneshield.evaluation import evaluate_tracks

    try:
        raw, origin = read_sample(data)
        df = clean_sample(raw)
    except (ValueError, OSError) as e:  # a sample we cannot read (gzip, JSON, columns): say which and why
        C.emit({"benchmark": "real_adsb", "sample": where, "error": str(e)})
        return 2
    traj, ids, t0 = build_trajectories(df, args.scale, args.radius_m, args.window_s,
                                       truth_velocity=args.truth_velocity)
    if not ids:
        C.emit({"benchmark": "real_adsb", "sample": where, "error":
                f"no aircraft inside the {args.radius_m:g} m coverage at scale {args.scale:g} (a smaller --scale brings more of the airspace in)"})
        return 2
    site = make_site(args.radius_m)
    dets = C.observe(site, traj, ids, ["drone"] * len(ids), args.seed, args.window_s)
    truth = C.truth_states(traj, ids)
    feed_rows = None
    if args.adsb_feed:
        feed_rows = adsb_feed(raw, t0, args.window_s, args.scale, args.radius_m)
        site = make_site(args.radius_m, adsb=True)
        dets = sorted([*dets, *feed_rows], key=lambda d: d.t)
    batches = C.scan_batches(dets, 1.0)
    ours = C.run_ours(site, batches)
    s = evaluate_tracks(truth, ours.tracks, cutoff_m=args.cutoff_m).summary()
    stale_taken = None
    if args.adsb_feed:
        alt = C.run_ours(site, batches, reject_stale_fixes=False)
        sa = evaluate_tracks(truth, alt.tracks, cutoff_m=args.cutoff_m).summary()
        stale_taken = {**C.metric_subset(sa), "id_switches_per_10_track_min": sa["id_switches_per_10_track_min"],
                       "stale_rejected": alt.stats.get("stale", 0)}
    speeds = np.linalg.norm(traj.velocity[traj.alive], axis=-1)
    C.emit({
        "benchmark": "real_adsb",
        "sample": where,
        "quick": bool(args.quick),
        "origin_lat_lon": [origin.lat, origin.lon],
        "window_start_s": t0,
        "window_s": args.window_s,
        "scale": args.scale,
        "truth_velocity": args.truth_velocity,
        "stale_fixes_removed": df.attrs.get("stale_fixes_removed", 0),
        "glitches_removed": df.attrs.get("glitches_removed", 0),
        "n_aircraft": len(ids),
        "max_simultaneous": int(traj.alive.sum(axis=0).max()) if ids else 0,
        "scaled_speed_mps_median": float(np.median(speeds)) if speeds.size else None,
        "n_detections": len(dets),
        "sensors": [x.id for x in site.sensors],
        "adsb_feed_reports": None if feed_rows is None else len(feed_rows),
        "ours": {**C.metric_subset(s), "id_switches_per_10_track_min": s["id_switches_per_10_track_min"],
                 "time_per_scan": C.timing_summary(ours.scan_times_s), "stats": ours.stats},
        **({} if stale_taken is None else {"ours_stale_fixes_taken": stale_taken}),
    })
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
