"""Online fixed-lag smoothing: bounded window, smoothed lagged states, bad input."""
from dataclasses import replace

import numpy as np
from _smoothing_helpers import passive_site, recording
from droneshield.tracking.motion import ConstantVelocity
from droneshield.tracking.smoothing import FixedLagSmoother, smooth_tracks
from scipy.stats import chi2


def _stream(fl, dets, rows):
    by_id = {d.id: d for d in dets}
    out = []
    for r in rows:
        out += fl.update([r], [by_id[i] for i in r.detections])
    return out


def test_window_holds_only_the_last_lag_seconds_and_is_smoothed():
    site = passive_site(rf_el=True)
    dets, X, rows = recording(site, duration_s=30.0, seed=1, q_mps2=1.0)
    fl = FixedLagSmoother(site, lag_s=5.0, motion=ConstantVelocity(1.0))
    newest = _stream(fl, dets, rows)
    assert len(newest) == len(rows)
    win = fl.window(1)
    assert 4.0 <= win[-1].t - win[0].t <= 5.0 + 1e-9
    # the oldest state of the window has 5 s of future data: closer to the batch smoother than the filter is
    k = next(i for i, r in enumerate(rows) if r.t == win[0].t)
    batch = smooth_tracks(site, dets, rows, motion=ConstantVelocity(1.0), q_segment_s=None).tracks
    e_lag = np.linalg.norm(win[0].state[:3] - X[k, :3])
    e_filter = np.linalg.norm(rows[k].state[:3] - X[k, :3])
    e_batch = np.linalg.norm(batch[k].state[:3] - X[k, :3])
    P = win[0].covariance_array
    assert np.trace(P[:3, :3]) < np.trace(rows[k].covariance_array[:3, :3])
    e = win[0].state - X[k]
    assert e @ np.linalg.solve(P, e) < chi2.ppf(0.999, 6)
    assert e_lag < max(e_filter, 3.0 * e_batch + 1.0)


def test_fixed_lag_errors_over_a_track_are_below_the_filter():
    site = passive_site(rf_el=True)
    sq_l = sq_f = 0.0
    for seed in range(3):
        dets, X, rows = recording(site, duration_s=30.0, seed=10 + seed, q_mps2=1.0)
        fl = FixedLagSmoother(site, lag_s=5.0, motion=ConstantVelocity(1.0))
        by_id = {d.id: d for d in dets}
        lagged = {}
        for r in rows:
            fl.update([r], [by_id[i] for i in r.detections])
            w = fl.window(1)
            if w and rows[-1].t - w[0].t >= 0:
                lagged[w[0].t] = w[0]
        ts = np.array([r.t for r in rows])
        for t, s in lagged.items():
            k = int(np.argmin(np.abs(ts - t)))
            if t > 5.0 and t < ts[-1] - 5.0:
                sq_l += np.sum((s.state[:3] - X[k, :3]) ** 2)
                sq_f += np.sum((rows[k].state[:3] - X[k, :3]) ** 2)
    assert sq_l < 0.8 * sq_f


def test_missing_detection_ids_and_deleted_tracks_are_handled():
    site = passive_site(rf_el=True)
    dets, _X, rows = recording(site, duration_s=6.0, seed=2)
    fl = FixedLagSmoother(site)
    fl.update(rows[:3], dets[:2])  # the third row's detection is not given
    assert any("not given" in str(i) for i in fl.issues)
    fl.update([replace(rows[3], status="deleted")], [])
    assert 1 not in fl.track_ids and fl.window(1) == []
    fl.update([replace(r, track=2) for r in rows[4:8]], dets[4:8])
    assert fl.track_ids == [2]


def _fed(duration_s, seed, n_rows):
    """A fixed-lag smoother fed the first ``n_rows`` rows of a passive recording, row by row."""
    site = passive_site(rf_el=True)
    dets, _X, rows = recording(site, duration_s=duration_s, seed=seed)
    fl = FixedLagSmoother(site)
    by_id = {d.id: d for d in dets}
    for r in rows[:n_rows]:
        fl.update([r], [by_id[i] for i in r.detections])
    return fl, rows, by_id


def test_rows_older_than_the_track_are_skipped_with_a_message():
    fl, rows, by_id = _fed(6.0, 3, 10)
    n = len(fl.window(1))
    fl.update([rows[2]], [by_id[i] for i in rows[2].detections])
    assert any("older than the track's last row" in str(i) for i in fl.issues)
    assert len(fl.window(1)) == n


def test_a_detection_its_model_cannot_use_is_reported_and_the_scan_still_smoothed():
    fl, rows, by_id = _fed(4.0, 4, 6)
    bad = replace(by_id[rows[6].detections[0]], az_deg=None)
    out = fl.update([rows[6]], [bad])
    assert len(out) == 1 and any("lacks" in str(i) for i in fl.issues)
