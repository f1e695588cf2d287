"""The ADS-B recording loader of ``benchmarks/real_adsb.py``: cleaning, truth velocity, bad files.

Synthetic recordings in the ``traffic`` samples' format (gzipped JSON records),
so these run without the ``traffic`` wheel.
"""
import gzip
import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pd = pytest.importorskip("pandas")

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def R():
    sys.path.insert(0, str(BENCH))
    try:
        yield importlib.import_module("real_adsb")
    finally:
        sys.path.remove(str(BENCH))


def _recording(n=40, stale_every=0, glitch_at=None, drop=(), onground=True):
    """One aircraft flying north-east at 100 kt, 1 fix per second, in the samples' columns."""
    t0 = pd.Timestamp("2020-01-01T00:00:00Z")
    lat0, lon0 = 45.0, 5.0
    rows = []
    for k in range(n):
        kk = k - (k % stale_every) if stale_every else k  # a held (stale) fix repeats the last one
        d_m = 100 * 0.514444 * kk
        lat = lat0 + d_m * np.cos(np.radians(45)) / 111_320.0
        lon = lon0 + d_m * np.sin(np.radians(45)) / (111_320.0 * np.cos(np.radians(lat0)))
        alt = 3000.0 + (10_000.0 if k == glitch_at else 0.0)
        row = {"timestamp": (t0 + pd.Timedelta(seconds=k)).isoformat(), "icao24": "abc123", "latitude": lat,
               "longitude": lon, "altitude": alt, "groundspeed": 100.0, "track": 45.0, "vertical_rate": 0.0}
        if onground:
            row["onground"] = False
        rows.append({c: v for c, v in row.items() if c not in drop})
    return gzip.compress(json.dumps(rows).encode())


def test_load_enu_drops_stale_fixes_and_altitude_glitches(R):
    df, _ = R.load_enu(_recording(n=40, stale_every=3, glitch_at=18))
    # 40 rows: fixes repeat in threes (26 stale repeats); row 18, a fresh fix, has a 3 km altitude spike
    assert df.attrs["stale_fixes_removed"] == 26
    assert df.attrs["glitches_removed"] == 1
    assert len(df) == 40 - 26 - 1
    assert df.u.max() - df.u.min() < 1.0  # the spike is gone, the level flight stays


def test_load_enu_without_optional_columns(R):
    df, _ = R.load_enu(_recording(onground=False, drop=("vertical_rate",)))
    assert len(df) == 40 and np.all(df.vu == 0.0)


def test_load_enu_names_missing_required_columns(R):
    with pytest.raises(ValueError, match=r"missing column\(s\) \['track'\]"):
        R.load_enu(_recording(drop=("track",)))
    with pytest.raises(ValueError, match="not a traffic sample"):
        R.load_enu(gzip.compress(b'{"a": 1}'))


def test_path_velocity_is_the_derivative_of_the_positions(R):
    t = np.arange(10.0)
    P = np.stack([2.0 * t, -1.0 * t, 0.5 * t**2], axis=-1)[None]  # (1, 10, 3)
    P[0, 6] = np.nan  # a gap ends one segment and starts another
    V = R.path_velocity(P, 1.0)
    assert np.allclose(V[0, 1:5, :2], [2.0, -1.0])
    assert np.allclose(V[0, 2, 2], 0.5 * (2 * 2.0))  # central difference of t^2 / 2 is exact: t
    assert np.allclose(V[0, 5], [2.0, -1.0, 0.5 * (25 - 16)])  # one-sided before the gap
    assert np.allclose(V[0, 7], [2.0, -1.0, 0.5 * (64 - 49)])  # one-sided after it
    assert np.all(np.isnan(V[0, 6]))


def test_truth_velocity_path_matches_a_straight_flight(R):
    df, _ = R.load_enu(_recording(n=40))
    traj, ids, _ = R.build_trajectories(df, 0.1, 4000.0, 30.0)
    v = traj.velocity[traj.alive]
    assert ids == ["abc123"]
    assert np.allclose(np.linalg.norm(v[:, :2], axis=-1), 100 * 0.514444 * 0.1, rtol=1e-3)
    with pytest.raises(ValueError, match="truth_velocity"):
        R.build_trajectories(df, 0.1, 4000.0, 30.0, truth_velocity="smooth")


def test_main_bad_sample_is_an_error_not_a_traceback(R, tmp_path, capsys):
    assert R.main(["--sample", str(tmp_path / "nope.json.gz")]) == 2
    assert "cannot read --sample" in json.loads(capsys.readouterr().out)["error"]
    bad = tmp_path / "bad.json.gz"
    bad.write_bytes(_recording(drop=("latitude",)))
    assert R.main(["--sample", str(bad)]) == 2
    assert "latitude" in json.loads(capsys.readouterr().out)["error"]
