"""The streaming Tracker: confirmation, deletion, gating, out-of-sequence, bad input, bounds."""
import dataclasses
import time

import numpy as np
import pytest
from _tracking_helpers import by_time, passive_site, radar, simulate
from droneshield.core.types import Detection, Sensor, Site
from droneshield.tracking import Tracker, TrackerConfig, track_file
from droneshield.tracking.config import load_tracker_config
from droneshield.tracking.scoring import DELETED, wald_thresholds
from scipy.stats import chi2


def _radar_run(targets, duration, **kw):
    site = Site(sensors=(radar(pd=1.0),))
    dets = simulate(site, targets, duration, offsets=[0.0], seed=kw.pop("seed", 0), **kw)
    return site, dets


def test_m_of_n_confirmation_happens_on_the_mth_hit():
    site, dets = _radar_run([((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 6.0)
    tracker = Tracker(site, confirm={"m": 3, "n": 5, "rule": "mofn"})
    first_confirmed = None
    for batch in by_time(dets):
        snaps = tracker.process(batch)
        if snaps and first_confirmed is None:
            first_confirmed = snaps[0].t
    assert first_confirmed == 2.0  # born at t=0 (1 hit), hits at 1 and 2 -> 3 of 3


def test_wald_thresholds_follow_the_error_probabilities():
    up, low = wald_thresholds(1e-4, 0.1)
    assert np.isclose(up, np.log(0.9 / 1e-4)) and np.isclose(low, np.log(0.1 / (1.0 - 1e-4)))
    rules = TrackerConfig(confirm={"llr_confirm": "wald", "false_track_prob": 1e-3, "missed_track_prob": 0.2})
    t = Tracker(Site(sensors=(radar(),)), rules)
    assert np.isclose(t.rules.llr_confirm, np.log(0.8 / 1e-3))


def _first_confirmed_t(site, dets, **kw):
    tracker = Tracker(site, **kw)
    for batch in by_time(dets):
        snaps = tracker.process(batch)
        if snaps:
            return snaps[0].t
    return None


def test_llr_confirmation_needs_fewer_hits_in_low_clutter():
    # One radar report per second from t=0. Declared clutter-free (density floor
    # 1e-3 per scan over the 2*pi*pi*3000 rad^2 m volume), the second report adds
    # ln P_D + ln N(y; 0, S) - ln(lambda) ~ 18 - (NIS + ln det 2 pi S) / 2 to the
    # score, far above Wald's ln(0.9 / 1e-4) = 9.2: confirmed at t=1. Declaring
    # 10^6 false alarms per scan makes -ln(lambda) ~ -2.6, so the score never
    # gets there and the 3-of-5 rule confirms at t=2, as without the score.
    site, dets = _radar_run([((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 6.0)
    assert _first_confirmed_t(site, dets) == 1.0
    noisy = Site(sensors=(dataclasses.replace(site.sensors[0], clutter_per_scan=1e6),))
    assert _first_confirmed_t(noisy, dets) == 2.0
    assert _first_confirmed_t(site, dets, confirm={"rule": "mofn"}) == 2.0
    # Score alone in that clutter: the hits never reach the threshold.
    assert _first_confirmed_t(noisy, dets, confirm={"rule": "llr"}) is None


def test_confirmed_track_is_deleted_after_max_misses():
    # Target 0 vanishes at t=10; target 1 keeps the radar reporting (scans happen).
    site = Site(sensors=(radar(pd=1.0),))
    a = simulate(site, [((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 10.0, offsets=[0.0], seed=1)
    b = simulate(site, [((-900.0, -400.0, 80.0), (0.0, 4.0, 0.0))], 30.0, offsets=[0.0], seed=2)
    tracker = Tracker(site, delete={"max_misses": 4, "max_coast_s": 100.0, "llr_drop": 1e9})
    deleted_at = None
    for batch in by_time(sorted(a + b, key=lambda d: d.t)):
        for s in tracker.process(batch):
            if s.status == "deleted":
                deleted_at = batch[0].t
    # last hit at t=9; misses at 10, 11, 12, 13 -> deleted on the 4th miss
    assert deleted_at == 13.0
    assert len(tracker.tracks("confirmed")) == 1


def test_gating_rejects_a_far_detection():
    site, dets = _radar_run([((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 8.0)
    tracker = Tracker(site)
    for batch in by_time(dets):
        tracker.process(batch)
    (before,) = tracker.tracks("confirmed")
    # 200 m off in range: ~66 sigma of the 3 m radar range noise, far outside the 99.9% gate.
    far = Detection(t=8.0, sensor="r1", id="far", az_deg=dets[-1].az_deg, el_deg=dets[-1].el_deg, range_m=dets[-1].range_m + 200.0)
    snaps = tracker.process([far])
    # The track is not updated by it: at most reported coasting (its prediction, no detections).
    assert all(s.detections == () for s in snaps)
    (after,) = tracker.tracks("confirmed")
    assert after.t == before.t and after.position == before.position
    assert tracker.n_tracks == 2  # the far detection started a tentative track instead


def _two_sensor_stream(seed=0):
    site = Site(sensors=(radar("r1", (0.0, 0.0, 0.0), pd=0.95, clutter=1.0), radar("r2", (800.0, -300.0, 0.0), pd=0.95, clutter=1.0)))
    targets = [((500.0, 300.0, 100.0), (5.0, 0.0, 0.0)), ((-300.0, 600.0, 60.0), (0.0, -6.0, 0.5))]
    return site, simulate(site, targets, 20.0, period_s=0.5, clutter=1, seed=seed)


def _feed(tracker, batches, drain=True):
    out = []
    for b in batches:
        out += tracker.process(b)
    if drain:
        out += tracker.drain()
    return [(x.track, x.t, x.status, tuple(x.position)) for x in out]


def _shifted(d, dt, tag):
    return dataclasses.replace(d, t=d.t + dt, id=f"{d.id}-{tag}")


def test_one_report_with_a_clock_error_loses_no_other_report():
    # A report stamped 20 s ahead used to move the stream time 20 s at once: every other
    # report of those 20 s was then "too_old". It waits; the stream contradicts it; it runs
    # when the stream time comes to it. Tracking is the clean run's until then.
    site, dets = _two_sensor_stream()
    glitch = _shifted(next(d for d in dets if d.t >= 8.0 and d.sensor == "r1"), 20.0, "late-clock")
    batches = by_time(dets)
    k = next(i for i, b in enumerate(batches) if b[0].t >= 8.0)
    tracker = Tracker(site)
    got = _feed(tracker, [*batches[:k], [glitch], *batches[k:]], drain=False)
    assert tracker.stats["too_old"] == 0 and tracker.stats["future"] == 0
    assert got == _feed(Tracker(site), batches, drain=False)
    # Its time (28 s) lies past the stream's end: it runs at the end of the stream, where the
    # tracks, 8 s without a report, are deleted.
    assert tracker._held and {r[2] for r in _feed(tracker, [])} == {"deleted"}
    assert tracker.stats["accepted"] == len(dets) + 1


def test_a_report_ahead_of_a_clock_it_cannot_reach_is_future_and_the_stream_is_unchanged():
    site, dets = _two_sensor_stream()
    clean = _feed(Tracker(site), by_time(dets))
    batches = by_time(dets)
    far = _shifted(batches[10][0], 1e6, "far")
    tracker = Tracker(site)
    assert _feed(tracker, [*batches[:10], [far], *batches[10:]]) == clean
    assert tracker.stats["future"] == 1


def test_a_silence_longer_than_max_future_is_followed_not_cut_off():
    # Every sensor silent for 60 s (a quiet site, a gap in a recording): the first reports
    # after it lie beyond max_future_s (30 s). They corroborate each other (two sensors),
    # the stream time jumps, and the second half is tracked like the first.
    site, dets = _two_sensor_stream()
    first = [d for d in dets if d.t < 10.0]
    second = [_shifted(d, 60.0, "after") for d in dets if d.t >= 10.0]
    tracker = Tracker(site)
    rows = _feed(tracker, by_time(first + second))
    st = tracker.stats
    assert st["future"] == 0 and st["too_old"] == 0 and st["clock_jumps"] == 1
    late = {r[0] for r in rows if r[1] >= 70.0 and r[2] == "confirmed"}
    assert len(late) == 2  # both drones tracked after the silence


def test_a_persistently_wrong_sensor_clock_does_not_move_the_stream():
    # r2's clock runs 20 s ahead for the whole stream: it never corroborates itself against
    # r1, which goes on at the true time; r1's reports are all used.
    site, dets = _two_sensor_stream()
    only_r1 = [d for d in dets if d.sensor == "r1"]
    ref_rows = _feed(Tracker(site), by_time(only_r1), drain=False)
    wrong = [d if d.sensor == "r1" else _shifted(d, 20.0, "skew") for d in dets]
    tracker = Tracker(site)
    rows = _feed(tracker, by_time(sorted(wrong, key=lambda d: d.t)), drain=False)
    assert tracker.stats["too_old"] == 0 and tracker.stats["clock_jumps"] == 0
    # r2's reports are all stamped 20-40 s: none is due (within lag_s of the stream time)
    # before r1's stream reaches 18 s, so until then the tracking is r1's alone; the rest
    # wait for the end of the stream.
    assert [r for r in rows if r[1] < 17.9] == [r for r in ref_rows if r[1] < 17.9]
    assert tracker.stats["accepted"] == len(dets) and tracker.stats["future"] == 0
    assert all(x.t >= 18.0 for x in tracker._held)


def test_a_batch_spanning_many_seconds_runs_whole_in_its_own_call():
    # Its scans carry the clock forward one after another: none waits for the next call.
    site, dets = _two_sensor_stream()
    ref = Tracker(site)
    ref_rows = _feed(ref, by_time(dets))
    tracker = Tracker(site)
    rows = []
    for t0 in np.arange(0.0, 20.0, 5.0):
        got = tracker.process([d for d in dets if t0 <= d.t < t0 + 5.0])
        assert got and all(t0 <= s.t < t0 + 5.0 for s in got if s.status == "confirmed")
        rows += [(x.track, x.t, x.status, tuple(x.position)) for x in got]
    assert tracker.stats["waited_scans"] == 0 and tracker.drain() == []
    assert sorted(rows) == sorted(ref_rows)


def test_one_batch_holding_a_whole_recording_with_silences_is_tracked_whole():
    # An integrator hands over a recording in one call: 0-10 s, a 60 s silence, 10-20 s
    # shifted to 70-80 s, another 60 s silence, and a last stretch. Its parts arrive, for the
    # stream clock, one after another: none is contradicted by the part before it.
    site, dets = _two_sensor_stream()
    parts = [d for d in dets if d.t < 8.0] + [_shifted(d, 60.0, "b") for d in dets if 8.0 <= d.t < 14.0] \
        + [_shifted(d, 120.0, "c") for d in dets if d.t >= 14.0]
    tracker = Tracker(site)
    rows = tracker.process(parts)
    st = tracker.stats
    assert st["accepted"] == len(dets) and st["future"] == st["too_old"] == 0 and st["clock_jumps"] == 2
    assert {round(r.t // 60) for r in rows if r.status == "confirmed"} == {0, 1, 2}


@pytest.mark.parametrize("head_t", [1e9, -1e9, 30.0])
def test_one_report_at_the_head_of_a_stream_does_not_set_its_clock(head_t):
    site, dets = _two_sensor_stream()
    clean = _feed(Tracker(site), by_time(dets))
    head = dataclasses.replace(dets[0], t=head_t, id="head")
    tracker = Tracker(site)
    got = _feed(tracker, [[head], *by_time(dets)])
    st = tracker.stats
    assert st["too_old"] + st["future"] == 1 and st["accepted"] == len(dets)
    # 1e9 and 30 s ran first, provisionally, and were undone (a clock restart); -1e9 ran
    # first too: the stream's reports lie beyond max_future_s of it.
    assert st["clock_restarts"] == 1
    assert got == clean


def test_a_lone_first_scan_runs_at_once_and_a_single_scan_stream_is_tracked_at_drain():
    site = Site(sensors=(radar(pd=1.0),))
    d = Detection(t=5.0, sensor="r1", id="only", az_deg=30.0, el_deg=5.0, range_m=800.0)
    tracker = Tracker(site)
    tracker.process([d])
    assert tracker.n_tracks == 1  # provisional clock: the state is there at once
    tracker.drain()
    assert tracker.stats["accepted"] == 1 and tracker.stats["future"] == tracker.stats["too_old"] == 0


def test_scans_waiting_for_the_clock_are_bounded():
    # Isolated reports 100 s apart with no stream between them never corroborate a clock
    # (each is alone in its run); at most _MAX_WAITING_SCANS wait, the rest are "future".
    from droneshield.tracking.tracker import _MAX_WAITING_SCANS

    site = Site(sensors=(radar(pd=1.0), radar("r2", (500.0, 0.0, 0.0), pd=1.0)))
    tracker = Tracker(site)
    tracker.process([Detection(t=0.0, sensor="r1", id="a", az_deg=30.0, el_deg=5.0, range_m=800.0),
                     Detection(t=0.5, sensor="r2", id="b", az_deg=30.0, el_deg=5.0, range_m=800.0)])
    n = 2 * _MAX_WAITING_SCANS
    for k in range(1, n + 1):
        tracker.process([Detection(t=100.0 * k, sensor="r1" if k % 2 else "r2", id=f"x{k}", az_deg=30.0, el_deg=5.0, range_m=800.0)])
    assert len(tracker._pending) == _MAX_WAITING_SCANS
    assert tracker.stats["future"] == n - _MAX_WAITING_SCANS and tracker.stats["clock_jumps"] == 0


def test_out_of_sequence_detection_within_lag_gives_the_in_order_estimate():
    site, dets = _two_sensor_stream()
    ref = Tracker(site)
    for batch in by_time(dets):
        ref.process(batch)
    # Same data, but every r2 detection between t=10 and 12 arrives 1.5 s late.
    late = [d for d in dets if d.sensor == "r2" and 10.0 <= d.t < 12.0]
    late_ids = {d.id for d in late}
    oos = Tracker(site)
    pending = []
    for batch in by_time([d for d in dets if d.id not in late_ids]):
        t = batch[0].t
        due = [d for d in late if d.t + 1.5 <= t and d not in pending]
        pending += due
        oos.process(due + batch)
    assert oos.stats["out_of_sequence"] > 0 and oos.stats["replays"] > 0
    assert oos.stats["too_old"] == 0
    a, b = ref.tracks("all"), oos.tracks("all")
    assert [s.track for s in a] == [s.track for s in b]
    for s, u in zip(a, b):
        assert s.t == u.t and s.status == u.status
        np.testing.assert_allclose(s.state, u.state, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.covariance_array, u.covariance_array, rtol=0, atol=1e-9)


def test_a_scan_arriving_late_in_the_streams_first_lag_is_used_like_any_other():
    # The stream's first scan runs at 0.5 s; r1's scan of t = 0 arrives after it. There was no
    # checkpoint before the first scan run, and the late scan was accepted but never run.
    site, dets = _two_sensor_stream()
    ref = Tracker(site)
    for batch in by_time(dets):
        ref.process(batch)
    first = [d for d in dets if d.t == dets[0].t]
    rest = by_time([d for d in dets if d.t != dets[0].t])
    late = Tracker(site)
    late.process(rest[0])
    late.process(first + rest[1])
    for batch in rest[2:]:
        late.process(batch)
    assert late.stats["out_of_sequence"] == len({d.sensor for d in first}) and late.stats["too_old"] == 0
    a, b = ref.tracks("all"), late.tracks("all")
    assert [s.track for s in a] == [s.track for s in b]
    for s, u in zip(a, b):
        np.testing.assert_allclose(s.state, u.state, rtol=0, atol=1e-9)


def test_random_arrival_order_within_the_lag_gives_the_in_order_tracks():
    import random

    site, dets = _two_sensor_stream(seed=5)
    ref = Tracker(site)
    for batch in by_time(dets):
        ref.process(batch)
    rng = random.Random(1)
    arrival = sorted(dets, key=lambda d: d.t + rng.uniform(0.0, 1.5))  # each up to 1.5 s late
    shuffled = Tracker(site)
    for k in range(0, len(arrival), 3):
        shuffled.process(arrival[k:k + 3])  # scans split across batches, too
    assert shuffled.stats["replays"] > 0 and shuffled.stats["too_old"] == 0
    # What processing did is counted once per scan, however often it was replayed.
    for k in ("scans", "tracks_started", "tracks_confirmed", "tracks_deleted"):
        assert shuffled.stats[k] == ref.stats[k], k
    a, b = ref.tracks("all"), shuffled.tracks("all")
    assert [s.track for s in a] == [s.track for s in b]
    for s, u in zip(a, b):
        np.testing.assert_allclose(s.state, u.state, rtol=0, atol=1e-9)


def test_detection_older_than_the_lag_is_counted_not_used():
    site, dets = _radar_run([((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 10.0)
    tracker = Tracker(site, lag_s=2.0)
    for batch in by_time(dets):
        tracker.process(batch)
    (before,) = tracker.tracks("confirmed")
    old = Detection(t=5.5, sensor="r1", id="old", az_deg=dets[5].az_deg, el_deg=dets[5].el_deg, range_m=dets[5].range_m)
    tracker.process([old])
    assert tracker.stats["too_old"] == 1
    assert tracker.stats["replays"] == 0
    assert tracker.tracks("confirmed")[0].position == before.position


def test_ten_thousand_clutter_detections_in_one_scan_keep_the_track_and_latency_bounded():
    site, dets = _radar_run([((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 8.0)
    tracker = Tracker(site)
    for batch in by_time(dets):
        tracker.process(batch)
    rng = np.random.default_rng(0)
    truth = simulate(site, [((500.0 + 5 * 8, 300.0, 100.0), (5.0, 0.0, 0.0))], 1.0, offsets=[0.0], seed=9)
    flood = [Detection(t=8.0, sensor="r1", id=f"c{k}", az_deg=float(rng.uniform(0, 360)), el_deg=float(rng.uniform(0, 40)),
                       range_m=float(rng.uniform(50, 3000))) for k in range(10_000)]
    t0 = time.perf_counter()
    snaps = tracker.process(flood + [Detection(t=8.0, sensor="r1", id="hit", az_deg=truth[0].az_deg, el_deg=truth[0].el_deg, range_m=truth[0].range_m)])
    elapsed = time.perf_counter() - t0
    assert [s.track for s in snaps if s.status == "confirmed"] == [0]
    assert "hit" in snaps[0].detections
    cap = tracker.config.max_unassociated_per_scan
    # Clutter in the confirmed track's gate never reaches initiation; of the rest, only `cap` do.
    assert tracker.stats["clutter_flood"] + tracker.stats["gated_not_initiated"] >= 10_000 - cap
    assert tracker.n_tracks <= 1 + cap
    assert elapsed < 2.0, elapsed  # generous for a shared 2-core CI box; typically well under


def test_bad_input_is_counted_per_reason_and_the_rest_processed():
    site, dets = _radar_run([((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 5.0)
    tracker = Tracker(site)
    good = dets[0]
    bad = [
        Detection(t=0.0, sensor="r1", id="n", az_deg=float("nan"), el_deg=1.0, range_m=500.0),
        Detection(t=0.0, sensor="r1", id="i", az_deg=10.0, el_deg=1.0, range_m=float("inf")),
        Detection(t=0.0, sensor="ghost", id="u", az_deg=10.0, el_deg=1.0, range_m=500.0),
        Detection(t=0.0, sensor="r1", id="e", az_deg=10.0, el_deg=95.0, range_m=500.0),
        Detection(t=1e9, sensor="r1", id="f", az_deg=10.0, el_deg=1.0, range_m=500.0),
        Detection(t=0.0, sensor="r1", id="m", az_deg=10.0, el_deg=1.0),
        good,
        good,  # same id again
        Detection(t=good.t, sensor="r1", id="copy", az_deg=good.az_deg, el_deg=good.el_deg, range_m=good.range_m),
    ]
    tracker.process(bad)
    st = tracker.stats
    assert (st["nan"], st["unknown_sensor"], st["angle_out_of_range"], st["missing_field"], st["duplicate"]) == (2, 1, 1, 1, 2)
    # Two lone scans 1e9 s apart do not say which is the stream's time: the earlier runs and
    # sets a provisional clock; the other waits as its rival.
    assert st["accepted"] == 2 and tracker.n_tracks == 1 and st["future"] == 0
    for batch in by_time(dets[1:]):
        tracker.process(batch)
    # The next scan confirms t = 0; the report stamped 1e9 s is then "future".
    assert st["future"] == 1 and st["accepted"] == len(dets)
    assert len(tracker.tracks("confirmed")) == 1


def test_reports_whose_sigma_or_position_no_sensor_has_are_rejected_and_tracking_goes_on():
    """A 1e-300 sigma is a zero noise covariance in floating point; a fix 1e300 m away overflows
    every distance. Both are counted and dropped; the track is unchanged by them."""
    site, dets = _radar_run([((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 6.0)
    site = Site(sensors=(*site.sensors, Sensor("ads", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=10.0, max_range_m=5000.0)))
    clean, dirty = Tracker(site), Tracker(site)
    bad = []
    for k, t in enumerate((1.0, 2.0, 3.0)):
        bad += [
            Detection(t=t, sensor="r1", id=f"s{k}", az_deg=30.0, el_deg=5.0, range_m=400.0, sigma_range_m=1e-300),
            Detection(t=t, sensor="r1", id=f"h{k}", az_deg=30.0, el_deg=5.0, range_m=400.0, sigma_az_deg=1e300),
            Detection(t=t, sensor="ads", id=f"p{k}", position=(1e300, 0.0, 100.0), icao24="abcdef"),
            Detection(t=t, sensor="ads", id=f"q{k}", position=(100.0, 0.0, 100.0), sigma_pos_m=1e-300, icao24="abcdef"),
        ]
    out_clean, out_dirty = [], []
    for batch in by_time(dets):
        t = batch[0].t
        out_clean += clean.process(batch)
        out_dirty += dirty.process(batch + [d for d in bad if abs(d.t - t) < 0.5])
    st = dirty.stats
    assert (st["sigma_out_of_range"], st["range_out_of_range"]) == (9, 3)
    assert [(s.track, s.t, s.position) for s in out_dirty] == [(s.track, s.t, s.position) for s in out_clean]
    assert out_clean and all(np.all(np.isfinite(s.covariance)) for s in out_dirty)


def test_a_camera_box_centred_far_off_the_image_is_no_direction_and_is_rejected():
    from droneshield.core.types import Intrinsics, Orientation

    cam = Sensor("c1", "camera", (0.0, 0.0, 2.0), orientation=Orientation(0.0, 5.0, 0.0),
                 intrinsics=Intrinsics(1000.0, 1000.0, 640.0, 360.0, 1280, 720), sigma_px=2.0)
    tracker = Tracker(Site(sensors=(cam,)))
    tracker.process([Detection(t=0.0, sensor="c1", id="far", bbox=(1e12, 1e12, 1e12 + 10, 1e12 + 10)),
                     Detection(t=0.0, sensor="c1", id="edge", bbox=(1270.0, 700.0, 1290.0, 730.0)),  # centre just off
                     Detection(t=0.0, sensor="c1", id="in", bbox=(600.0, 300.0, 620.0, 320.0))])
    assert tracker.stats["angle_out_of_range"] == 1 and tracker.stats["accepted"] == 2


def test_process_takes_a_single_detection_or_detections_jsonl_dicts():
    from droneshield.core import formats

    site, dets = _radar_run([((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 6.0)
    ref = Tracker(site)
    ref_rows = [r for d in dets for r in ref.process(d)]  # one Detection at a time, not in a list
    as_dicts = Tracker(site)
    rows = []
    for d in dets:
        obj = formats.detection_to_dict(d)
        rows += as_dicts.process([obj, {"t": d.t, "sensor": "r1", "az_deg": "north"}])  # a bad one beside it
    assert [(r.track, r.t, r.position) for r in rows] == [(r.track, r.t, r.position) for r in ref_rows] and ref_rows
    assert as_dicts.stats["invalid"] == len(dets) and as_dicts.stats["accepted"] == len(dets)
    # Dicts without an id get distinct running numbers, not all 0 (which would be duplicates).
    no_id = Tracker(site)
    no_id.process([{k: v for k, v in formats.detection_to_dict(d).items() if k != "id"} for d in dets[:3]])
    assert no_id.stats["duplicate"] == 0 and no_id.stats["accepted"] == 3


def test_silent_sensor_loses_no_confirmed_track():
    site, dets = _two_sensor_stream(seed=3)
    dets = [d for d in dets if not (d.sensor == "r1" and d.t >= 8.0)]  # r1 goes silent at t=8
    tracker = Tracker(site)
    ids_before = None
    for batch in by_time(dets):
        tracker.process(batch)
        if ids_before is None and batch[0].t >= 7.9:
            ids_before = {s.track for s in tracker.tracks("confirmed")}
    assert len(ids_before) == 2
    assert ids_before <= {s.track for s in tracker.tracks("confirmed")}


def test_memory_stays_bounded_on_a_long_stream():
    site = Site(sensors=(radar(pd=0.95, clutter=2.0),))
    # Targets keep entering and leaving: each lives 40 s.
    targets = [((-1500.0 + 10 * k, 200.0 * (k % 5), 100.0), (60.0, 0.0, 0.0)) for k in range(12)]
    dets = []
    for k, tg in enumerate(targets):
        part = simulate(site, [tg], 50.0 * (k + 1), offsets=[0.0], seed=k, clutter=2 if k == 0 else 0, start={"r1": 50.0 * k})
        dets += part
    dets = simulate(site, [], 600.0, offsets=[0.0], seed=99, clutter=2) + [d for d in dets if "-c" not in str(d.id)]
    dets.sort(key=lambda d: d.t)
    tracker = Tracker(site)
    sizes = []
    for batch in by_time(dets):
        tracker.process(batch)
        sizes.append((tracker.n_tracks, len(tracker._scans), len(tracker._checkpoints), len(tracker._seen)))
    sizes = np.array(sizes)
    half = len(sizes) // 2
    # Every buffer is bounded by the lag / duplicate windows, not by the stream length.
    assert np.all(sizes[half:].max(axis=0) <= np.maximum(sizes[:half].max(axis=0) * 1.5, 10))
    assert sizes[-1, 1] <= 3 + tracker.config.lag_s / 1.0 + 1  # scans of one 1 Hz radar in the lag window


def test_passive_only_drones_are_confirmed_and_placed_within_their_covariance():
    site = passive_site()
    targets = [((600.0, 400.0, 80.0), (8.0, 2.0, 0.0)), ((900.0, 900.0, 60.0), (-5.0, -6.0, 0.0))]
    dets = simulate(site, targets, 30.0, seed=11)
    tracker = Tracker(site)
    first = {}
    for batch in by_time(dets):
        for s in tracker.process(batch):
            first.setdefault(s.track, s.t)
    conf = tracker.tracks("confirmed")
    assert len(conf) == 2
    assert all(t <= 10.0 for t in sorted(first.values())[:2])
    for s in conf:
        truth = min((np.array(p) + np.array(v) * s.t for p, v in targets), key=lambda q: np.linalg.norm(q - s.position))
        e = np.asarray(s.position) - truth
        assert e @ np.linalg.solve(s.covariance_array[:3, :3], e) <= chi2.ppf(0.999, 3)


def test_jpda_and_config_objects_are_selectable():
    site, dets = _two_sensor_stream(seed=5)
    cfg = TrackerConfig(associator="jpda", confirm={"m": 2, "n": 3})
    out = track_file(site, dets, cfg)
    ids = {s.track for s in out if s.status == "confirmed"}
    assert len(ids) >= 2
    for s in out:
        assert np.all(np.linalg.eigvalsh(s.covariance_array) > 0)


def test_config_file_and_unknown_keys(tmp_path):
    p = tmp_path / "trk.yaml"
    p.write_text("associator: gnn\nlag_s: 1.5\nconfirm: {m: 2, n: 4}\n")
    t = Tracker(Site(sensors=(radar(),)), str(p))
    assert t.config.lag_s == 1.5 and t.config.confirm["m"] == 2 and t.config.delete["max_misses"] == 6
    with pytest.raises(ValueError, match="unknown keys"):
        TrackerConfig.from_dict({"lagg_s": 1})
    with pytest.raises(ValueError, match="max_future_s must be >= lag_s"):
        TrackerConfig(lag_s=5.0, max_future_s=3.0)


def test_adsb_reports_with_lat_lon_are_placed_about_the_site_origin():
    from droneshield.core.frames import GeodeticOrigin, enu_to_geodetic
    from droneshield.core.types import Sensor

    origin = (-1.9441, 30.0619, 1567.0)
    site = Site(sensors=(Sensor("ads", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=1.0, p_detect=1.0, max_range_m=50000.0),), origin=origin)
    tracker = Tracker(site)
    for k in range(5):
        p = np.array([1000.0 + 50.0 * k, -300.0, 900.0])
        lat, lon, alt = enu_to_geodetic(p, GeodeticOrigin(*origin))
        tracker.process([Detection(t=float(k), sensor="ads", id=k, lat=float(lat), lon=float(lon), alt_m=float(alt))])
    (s,) = tracker.tracks("confirmed")
    e = np.asarray(s.position) - np.array([1200.0, -300.0, 900.0])
    assert e @ np.linalg.solve(s.covariance_array[:3, :3], e) <= chi2.ppf(0.999, 3)
    assert tracker.stats["missing_field"] == 0


from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

_finite = {"allow_nan": False, "allow_infinity": False}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["r1", "a", "b"]),
            st.floats(0.0, 20.0, **_finite),
            st.floats(0.0, 359.99, **_finite),
            st.floats(-5.0, 60.0, **_finite),
            st.floats(20.0, 2900.0, **_finite),
        ),
        min_size=1,
        max_size=60,
    )
)
def test_update_path_keeps_covariances_positive_definite_and_states_finite(rows):
    from _tracking_helpers import rf

    site = Site(sensors=(radar(pd=0.9, clutter=1.0), rf("a", (500.0, 0.0, 0.0), el=True), rf("b", (0.0, 700.0, 0.0))))
    tracker = Tracker(site)
    dets = []
    for k, (sid, t, az, el, r) in enumerate(rows):
        kw = {"az_deg": az}
        if sid != "b":
            kw["el_deg"] = el
        if sid == "r1":
            kw["range_m"] = r
        dets.append(Detection(t=round(t, 1), sensor=sid, id=k, **kw))
    snaps = []
    for batch in by_time(sorted(dets, key=lambda d: d.t)):
        snaps += tracker.process(batch)
    snaps += tracker.tracks("all")
    for s in snaps:
        P = s.covariance_array
        assert np.all(np.isfinite(s.state)) and np.all(np.isfinite(P))
        np.testing.assert_allclose(P, P.T, atol=1e-9 * max(1.0, np.abs(P).max()))
        assert np.linalg.eigvalsh(P).min() > 0


def _radar_rf_site(radar_pd=1.0, radar_clutter=0.0):
    from _tracking_helpers import rf

    return Site(sensors=(radar("r1", (0.0, 0.0, 0.0), pd=radar_pd, clutter=radar_clutter), rf("rf1", (-600.0, 0.0, 2.0), pd=1.0)))


def test_radar_false_alarm_on_a_drones_bearing_is_not_confirmed_by_that_bearing_alone():
    # A drone the radar does not see (no radar return) but rf1 does: every rf1 bearing
    # lies on the ray through it. One radar false alarm on that ray 300 m short of the
    # drone starts a track that the bearings keep "hitting"; bearings of one sensor fit
    # any point of the ray, so they must not confirm it (no second radar report).
    site = _radar_rf_site()
    drone = ((400.0, 300.0, 80.0), (0.0, 0.0, 0.0))
    sensors = site.sensors_by_id()
    rng = np.random.default_rng(3)
    bearings = simulate(Site(sensors=(sensors["rf1"],)), [drone], 8.0, period_s=0.5, offsets=[0.05], seed=3)
    from _tracking_helpers import observe

    ray = np.array(drone[0]) - sensors["rf1"].position_array
    ghost = sensors["rf1"].position_array + ray * (1.0 - 300.0 / np.linalg.norm(ray))
    # The radar scans every second (so it has opportunities) but reports only this once.
    fa = Detection(t=0.0, sensor="r1", id="fa", **observe(sensors["r1"], ghost, np.zeros(3), 0.0, rng, noise=False))
    radar_scans = [Detection(t=float(t), sensor="r1", id=f"c{t}", az_deg=150.0 + 25.0 * t, el_deg=5.0, range_m=2500.0) for t in range(1, 8)]
    stream = sorted([fa, *bearings, *radar_scans], key=lambda d: d.t)
    confirmed = [s for s in track_file(site, stream) if s.status == "confirmed"]
    assert confirmed == []
    # The rule is what stops it: without it the bearings confirm the false alarm.
    unchecked = [s for s in track_file(site, stream, confirm={"require_localised": False}) if s.status == "confirmed"]
    assert unchecked and min(np.linalg.norm(np.array(s.position) - ghost) for s in unchecked) < 100.0


def test_tentative_duplicate_whose_detections_go_to_a_confirmed_track_is_dropped():
    # A split radar report 40 m off a confirmed track (outside its gate) starts a
    # tentative track; afterwards every detection there is the confirmed track's. The
    # duplicate must count those scans as misses (P_D says a second target would have
    # produced a second report) and be dropped when it can no longer reach M of N, even
    # with the coasting time limit out of the way.
    site = Site(sensors=(radar(pd=1.0),))
    dets = simulate(site, [((500.0, 300.0, 100.0), (0.0, 0.0, 0.0))], 14.0, offsets=[0.0], seed=4)
    split = dets[5]
    dup = Detection(t=split.t, sensor="r1", id="split", az_deg=split.az_deg, el_deg=split.el_deg, range_m=split.range_m + 40.0)
    tracker = Tracker(site, delete={"tentative_max_coast_s": 1e6})
    counts = []
    for batch in by_time(sorted([*dets, dup], key=lambda d: (d.t, str(d.id)))):
        tracker.process(batch)
        counts.append((batch[0].t, tracker.n_tracks))
    assert dict(counts)[split.t] == 2
    # n = 5 opportunities: the birth plus four misses, then it is gone.
    assert dict(counts)[split.t + 4.0] == 1
    assert len(tracker.tracks("confirmed")) == 1


def test_track_seen_by_radar_and_one_bearing_sensor_is_deleted_when_the_radar_loses_it():
    # Bearings of one passive sensor do not locate a track (any point of the ray fits),
    # so once the radar has missed it max_misses times the track is lost, although rf1
    # keeps reporting bearings along the ray.
    site = _radar_rf_site()
    drone = ((400.0, 300.0, 80.0), (3.0, 0.0, 0.0))
    other = ((-900.0, -700.0, 60.0), (0.0, 2.0, 0.0))  # keeps the radar scanning
    s = site.sensors_by_id()
    radar_dets = simulate(Site(sensors=(s["r1"],)), [drone], 10.0, offsets=[0.0], seed=5)
    radar_other = simulate(Site(sensors=(s["r1"],)), [other], 30.0, offsets=[0.0], seed=6)
    bearings = simulate(Site(sensors=(s["rf1"],)), [drone], 30.0, period_s=0.5, offsets=[0.25], seed=7)
    stream = sorted(radar_dets + radar_other + bearings, key=lambda d: (d.t, d.sensor))
    tracker = Tracker(site, delete={"max_misses": 4, "max_coast_s": 100.0, "llr_drop": 1e9, "max_position_sigma_m": 1e6})
    deleted_at = []
    for batch in by_time(stream):
        deleted_at += [batch[0].t for snap in tracker.process(batch) if snap.status == "deleted"]
    # Last radar hit at t = 9; radar misses at 10, 11, 12, 13 -> deleted at the 4th.
    assert deleted_at == [13.0]


def test_bearings_crossing_in_radar_coverage_confirm_only_with_a_radar_report_there():
    # Five passive sensors triangulate a point inside a radar's coverage. If the radar,
    # scanning every second with P_D = 0.999, never reports anything there, the
    # intersection is a ghost ((1 - P_D)^k for a real drone) and must not confirm; when
    # the radar does report the drone, the track confirms.
    passive = passive_site()
    r1 = radar("r1", (700.0, 500.0, 0.0))
    site = Site(sensors=(*passive.sensors, r1))
    drone = ((600.0, 400.0, 80.0), (8.0, 2.0, 0.0))
    bearings = simulate(passive, [drone], 12.0, seed=12)
    filler = [Detection(t=float(t) + 0.5, sensor="r1", id=f"f{t}", az_deg=(40.0 + 37.0 * t) % 360.0, el_deg=3.0, range_m=2800.0)
              for t in range(12)]
    echoes = simulate(Site(sensors=(r1,)), [drone], 12.0, offsets=[0.5], seed=13)

    def confirmed_near_drone(dets):
        snaps = track_file(site, sorted(dets, key=lambda d: (d.t, d.sensor)))
        return [s for s in snaps if s.status == "confirmed"
                and np.linalg.norm(np.array(s.position) - (np.array(drone[0]) + np.array(drone[1]) * s.t)) < 50.0]

    assert confirmed_near_drone(bearings + filler) == []
    assert confirmed_near_drone(bearings + filler + echoes)


def test_imm_gate_takes_a_manoeuvre_that_only_the_high_noise_mode_explains():
    # Two CV modes (q 0.01 and 50 m^2/s^3) with identical rows of the mode transition
    # matrix: every prediction has mode probabilities (0.9, 0.1) and both modes start
    # from the same mixed state, so with ADS-B's linear position measurement (R = 1 m^2 I)
    # the moment-matched predicted covariance is P = P_1 + 0.1 (Q_2 - Q_1) and mode 2's is
    # P_2 = P + 0.9 (Q_2 - Q_1), Q_j = q_j dt^3 / 3 I in position.
    from droneshield.core.types import Sensor

    q1, q2, dt = 0.01, 50.0, 1.0
    site = Site(sensors=(Sensor("ads", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=1.0, p_detect=1.0, max_range_m=5000.0),))
    motion = {"name": "imm", "modes": [{"name": "cv", "q_mps2": q1}, {"name": "cv", "q_mps2": q2}],
              "matrix": [[0.9, 0.1], [0.9, 0.1]]}
    tracker = Tracker(site, motion=motion)
    p0, v = np.array([100.0, 200.0, 50.0]), np.array([5.0, 0.0, 0.0])
    for k in range(10):
        tracker.process([Detection(t=float(k), sensor="ads", id=f"d{k}", position=tuple(p0 + v * k))])
    (pred,) = tracker.tracks("confirmed", t_s=10.0)
    P = pred.covariance_array[:3, :3]
    dQ = (q2 - q1) * dt**3 / 3.0 * np.eye(3)
    S_moment, S_mode2 = P + np.eye(3), P + 0.9 * dQ + np.eye(3)
    gate = chi2.ppf(0.999, 3)
    # A 2.5-sigma deviation of mode 2 along east (NIS 6.25 under mode 2) ...
    e = np.array([1.0, 0.0, 0.0])
    y = e * 2.5 / np.sqrt(e @ np.linalg.solve(S_mode2, e))
    assert y @ np.linalg.solve(S_mode2, y) < gate
    assert y @ np.linalg.solve(S_moment, y) > gate  # ... is far outside the moment-matched gate
    z = np.asarray(pred.position) + y
    snaps = tracker.process([Detection(t=10.0, sensor="ads", id="jink", position=tuple(z))])
    assert [s.detections for s in snaps if s.status == "confirmed"] == [("jink",)]
    assert tracker.n_tracks == 1  # the report updated the track; it did not start another


def test_report_coasting_reports_a_missed_track_as_its_prediction_to_the_scan_time():
    site = Site(sensors=(radar(pd=1.0),))
    a = [d for d in simulate(site, [((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 12.0, offsets=[0.0], seed=1) if d.t != 8.0]
    b = simulate(site, [((-900.0, -400.0, 80.0), (0.0, 4.0, 0.0))], 12.0, offsets=[0.0], seed=2)
    runs = {}
    for coast in (False, "range"):
        tracker = Tracker(site, report_coasting=coast)
        runs[coast] = {batch[0].t: tracker.process(batch) for batch in by_time(sorted(a + b, key=lambda d: d.t))}
    near = lambda snaps: [s for s in snaps if s.position[0] > 0]  # noqa: E731 (target a's snapshots)
    assert near(runs[False][8.0]) == []  # without it only detections update and report a track
    (coasted,) = near(runs["range"][8.0])
    (before,) = near(runs["range"][7.0])
    assert coasted.t == 8.0 and coasted.detections == () and coasted.track == before.track
    # The prediction of a constant-velocity target: about one second of 5 m/s further east,
    # with a covariance grown by the process noise (P' = F P F^T + Q is larger in position).
    assert abs(coasted.position[0] - before.position[0] - 5.0) < 3.0
    assert np.trace(coasted.covariance_array[:3, :3]) > np.trace(before.covariance_array[:3, :3])
    # ... and the track carries on with the next detection under the same id.
    (after,) = near(runs["range"][9.0])
    assert after.track == before.track and after.detections != ()


def test_report_coasting_range_reports_only_misses_of_a_sensor_that_locates_the_track():
    # Passive-only: a bearing sensor's miss is not reported under "range" (its tracks are
    # reported at the other sensors' bearing hits), but is under True.
    site = passive_site()
    targets = [((600.0, 400.0, 80.0), (8.0, 2.0, 0.0)), ((900.0, 900.0, 60.0), (-5.0, -6.0, 0.0))]
    dets = simulate(site, targets, 30.0, seed=11)
    rf1 = sorted({d.t for d in dets if d.sensor == "rf1" and d.t > 20.0})[0]
    dropped = [d for d in dets if not (d.sensor == "rf1" and d.t == rf1 and d.id.endswith("-0"))]
    coasted = {}
    for mode in ("range", True):
        tracker = Tracker(site, report_coasting=mode)
        coasted[mode] = [s for batch in by_time(dropped) for s in tracker.process(batch) if s.detections == ()]
    assert coasted["range"] == []
    assert any(s.t == rf1 for s in coasted[True])


# --- passive-only: long-range triangulation, coverage, unobserved height --------------------

_FAR_TARGET = [((1900.0, -450.0, 55.0), (-12.0, 4.0, 0.0))]  # 1.4-2 km from the sensors, ENU m, m/s


def _three_rf_site(with_acoustic=False):
    # The passive-only benchmark's RF geometry: 600 m baseline, the target 1.9 km out, so
    # the three lines of sight cross at 17-45 degrees and one scan's intersection is
    # ~10x longer along the range (about 300 m sigma) than across it.
    from _tracking_helpers import acoustic, rf

    s = (rf("rf1", (0, 0, 3), sigma=1.5, pd=1.0), rf("rf2", (600, 0, 3), sigma=1.5, pd=1.0),
         rf("rf3", (300, 520, 3), sigma=1.5, pd=1.0))
    if with_acoustic:
        s = s + (acoustic("ac1", (150, 150, 2), pd=0.9, max_range_m=1000.0),)
    return Site(sensors=s)


def _far_run(seed, duration_s, **config):
    site = _three_rf_site()
    dets = simulate(site, _FAR_TARGET, duration_s, period_s=0.5, seed=seed, offsets=[0.0, 0.17, 0.33])
    tracker = Tracker(site, **config)
    snaps = [s for b in by_time(dets) for s in tracker.process(b)]
    return tracker, snaps


def _truth_at(t):
    p0, v = _FAR_TARGET[0]
    return np.asarray(p0) + np.asarray(v) * t


def test_a_far_drone_seen_by_three_azimuth_sensors_confirms_once_its_covariance_locates_it():
    # The first triangulation is elongated far beyond delete.max_position_sigma_m (120 m);
    # the tentative track is kept while its hits pass M-of-N and confirms when temporal
    # integration has brought its horizontal sigma under that bound -- within 10 s -- with
    # its error inside the 99.9 % ellipse of that covariance.
    bound_m = load_tracker_config(None).delete["max_position_sigma_m"]
    for seed in range(3):
        tracker, snaps = _far_run(seed, 12.0)
        conf = [s for s in snaps if s.status == "confirmed"]
        assert conf, seed
        first = conf[0]
        P2 = first.covariance_array[:2, :2]
        assert np.sqrt(np.linalg.eigvalsh(P2)[-1]) <= bound_m
        assert first.t <= 10.0
        e = np.asarray(first.position[:2]) - _truth_at(first.t)[:2]
        assert e @ np.linalg.solve(P2, e) <= chi2.ppf(0.999, 2)
        assert tracker.stats["tracks_started"] == 1 and tracker.stats["deleted_vague"] == 0
        # Without the covariance rule the elongated starts are dropped as vague at once; a
        # track confirms only if a later start happens to be born within the bound, later.
        tracker, snaps = _far_run(seed, 12.0, confirm={"require_covariance": False})
        assert tracker.stats["deleted_vague"] >= 1
        assert all(s.t > first.t + 1.0 for s in snaps if s.status == "confirmed")


def test_the_unobserved_height_of_an_azimuth_only_track_stays_within_its_prior():
    # Azimuths carry no height information: the track's height stays at the prior
    # (init.height_prior_m 60 m) and its sigma near the prior's 150 m (the OU step's
    # stationary variance plus the small share of the vertical-velocity prior) instead
    # of growing with the motion model's random walk, as it does with the reversion off.
    tracker, _ = _far_run(1, 60.0)
    (s,) = tracker.tracks("all")
    assert abs(s.position[2] - 60.0) < 1.0
    assert 150.0 <= np.sqrt(s.covariance_array[2, 2]) <= 1.1 * 150.0
    tracker, _ = _far_run(1, 60.0, init={"height_reversion_s": 0.0})
    (s,) = tracker.tracks("all")
    # Reversion off: the random walk of the modes' vertical process noise (2 m^2/s^3 at most,
    # the manoeuvre mode's up axis) widens it well past the prior's 150 m over the run.
    assert np.sqrt(s.covariance_array[2, 2]) > 1.5 * 150.0


def test_the_vertical_velocity_of_an_azimuth_only_track_reverts_to_the_drones_vertical_prior():
    # Azimuths say nothing about height or climb rate, so the track's vertical velocity is
    # known only through the population prior. Drones climb and descend at a few m/s: the
    # reversion keeps its sigma at init.velocity_sigma_vertical_mps (5 m/s, the same prior
    # as a radar start's), not at the 20 m/s of a horizontal axis (what it reverts to with
    # that key null).
    for sv, expect in ((5.0, 5.0), (None, 20.0)):
        tracker, _ = _far_run(1, 60.0, init={"velocity_sigma_vertical_mps": sv})
        (s,) = tracker.tracks("all")
        assert abs(s.velocity[2]) < 1e-6
        assert abs(np.sqrt(s.covariance_array[5, 5]) - expect) <= 0.1 * expect


def test_a_height_no_sensor_has_measured_for_a_while_reverts_to_the_prior():
    # A drone 400 m from an acoustic array, tracked on RF azimuths: one array report whose
    # elevation puts it 300 m up (what a false alarm on its bearing does) gates the track
    # (its height sigma is the prior's 150 m) and lifts it. Only azimuths follow, so after
    # init.height_memory_s (default: height_reversion_s, 5 s) without a height-measuring hit
    # the height reverts to the prior like that of a track never measured: 30 s later
    # (six time constants, a = e^-6) it is back at 60 m with the prior's sigma. With the
    # memory off (-1) the one report holds the height up for good.
    site = _three_rf_site(with_acoustic=True)
    target = [((500.0, 300.0, 60.0), (2.0, 1.0, 0.0))]
    ac = site.sensors[3]
    rf_dets = [d for d in simulate(site, target, 40.0, period_s=0.5, seed=2, offsets=[0.0, 0.17, 0.33, 0.0])
               if d.sensor != "ac1"]
    p5 = np.asarray(target[0][0]) + 5.0 * np.asarray(target[0][1])
    rel = p5 - ac.position_array
    az = np.degrees(np.arctan2(rel[0], rel[1])) % 360.0
    el = np.degrees(np.arctan2(300.0 - ac.position_array[2], np.hypot(rel[0], rel[1])))
    dets = sorted(rf_dets + [Detection(t=5.0, sensor="ac1", id="ac-lift", az_deg=float(az), el_deg=float(el))],
                  key=lambda d: (d.t, d.sensor))
    for memory_s, back in ((None, True), (-1.0, False)):
        tracker = Tracker(site, init={"height_memory_s": memory_s})
        snaps = [s for b in by_time(dets) for s in tracker.process(b)]
        lifted = [s for s in snaps if "ac1" in s.sensors]
        assert lifted and lifted[0].position[2] > 200.0
        (last,) = tracker.tracks("all")
        if back:
            assert abs(last.position[2] - 60.0) < 10.0
            assert 150.0 <= np.sqrt(last.covariance_array[2, 2]) <= 1.1 * 150.0
        else:
            assert last.position[2] > 200.0


def test_an_elevation_far_above_a_diffuse_height_is_gated_at_the_posterior_mode():
    # A drone at 60 m tracked on RF azimuths, 560 m from an acoustic array: its height is
    # the prior's (60 +- 150 m), so over it the array's predicted elevation spreads by
    # ~15 deg. One array report on its azimuth at 60 deg of elevation puts it 700 m up
    # (what a false alarm on that bearing does): 3.3 sigma under the linearisation at
    # the prior height (inside the 99.9 % gate), past the gate at the posterior mode,
    # which is where the update would put it (the MAP cost: 4 prior sigmas of height).
    # With laplace_likelihood (the default) the report is not taken; with the prior
    # linearisation it lifts the track to 650 m. A report putting the drone 300 m up
    # (1.6 prior sigmas) is taken either way.
    from _tracking_helpers import acoustic, rf

    site = Site(sensors=(rf("rf1", (0, 0, 3), sigma=1.5, pd=1.0), rf("rf2", (600, 0, 3), sigma=1.5, pd=1.0),
                         rf("rf3", (300, 520, 3), sigma=1.5, pd=1.0),
                         acoustic("ac1", (450, -250, 2), pd=0.9, max_range_m=1000.0)))
    target = [((500.0, 300.0, 60.0), (2.0, 1.0, 0.0))]
    ac = site.sensors[3]
    rf_dets = [d for d in simulate(site, target, 12.0, period_s=0.5, seed=2, offsets=[0.0, 0.17, 0.33, 0.0])
               if d.sensor != "ac1"]
    rel = np.asarray(target[0][0]) + 5.0 * np.asarray(target[0][1]) - ac.position_array
    az = np.degrees(np.arctan2(rel[0], rel[1])) % 360.0
    for height_m, laplace, taken in ((700.0, True, False), (700.0, False, True), (300.0, True, True)):
        el = np.degrees(np.arctan2(height_m - ac.position_array[2], np.hypot(rel[0], rel[1])))
        dets = sorted(rf_dets + [Detection(t=5.0, sensor="ac1", id="ac-fa", az_deg=float(az), el_deg=float(el))],
                      key=lambda d: (d.t, d.sensor))
        tracker = Tracker(site, filter={"name": "ekf", "laplace_likelihood": laplace})
        snaps = [s for b in by_time(dets) for s in tracker.process(b)]
        used = [s for s in snaps if "ac1" in s.sensors]
        assert bool(used) == taken
        after = [s.position[2] for s in snaps if 5.0 <= s.t < 6.0]
        assert after
        if taken:
            assert used[0].position[2] > 0.8 * height_m
        else:
            assert max(abs(z - 60.0) for z in after) < 5.0


def test_reports_of_a_sensor_cannot_update_a_track_far_beyond_its_range():
    # An acoustic array reaching 1000 m reports, every 0.2 s, the far drone's azimuth with
    # an elevation putting it 400 m up (what a false alarm on that bearing does): the drone
    # is 1.9 km away, ~900 m beyond the array's reach, many sigmas of the track's range
    # uncertainty, so none of those reports may update its track (gate_coverage, and
    # coverage_pd's P_D * Phi(-excess / sigma_r) as well); without either they lift it.
    for gate_coverage, expect_used in ((True, False), (False, True)):
        site = _three_rf_site(with_acoustic=True)
        dets = [d for d in simulate(site, _FAR_TARGET, 20.0, period_s=0.5, seed=1, offsets=[0.0, 0.17, 0.33, 0.0])
                if d.sensor != "ac1"]
        ac = site.sensors[3]
        for k, t in enumerate(np.arange(3.0, 20.0, 0.2)):
            rel = _truth_at(t) - ac.position_array
            az = np.degrees(np.arctan2(rel[0], rel[1])) % 360.0
            el = np.degrees(np.arctan2(400.0, np.hypot(rel[0], rel[1])))
            dets.append(Detection(t=float(t), sensor="ac1", id=f"ac-{k}", az_deg=float(az), el_deg=float(el)))
        dets.sort(key=lambda d: (d.t, d.sensor))
        tracker = Tracker(site, gate_coverage=gate_coverage, coverage_pd=gate_coverage)
        snaps = [s for b in by_time(dets) for s in tracker.process(b)]
        assert any("ac1" in s.sensors for s in snaps) == expect_used
    # the soft coverage term alone keeps them out too
    tracker = Tracker(site, gate_coverage=False, coverage_pd=True)
    assert not any("ac1" in s.sensors for b in by_time(dets) for s in tracker.process(b))


def test_range_hypotheses_that_converge_on_one_point_resolve_their_group_when_merging_is_on():
    # rf2 misses the far drone's first scans, so rf3's lone bearings start a
    # range-parameterised group before the drone is triangulated; the group then holds
    # every sensor's bearings. Its two farthest hypotheses are pulled by rf1/rf2 onto
    # the same point, where each new bearing has the same likelihood under both, so
    # their score gap freezes below rp_prune_llr and, with neither merge rule
    # (rp_merge_overlap 0, rp_merge_probability 0), the group never resolves into a
    # track. Merging members whose posteriors overlap (the default, Bhattacharyya
    # coefficient >= 0.9), or dropping converged ones (rp_merge_probability), lets the
    # survivor leave the group and be confirmed.
    from _tracking_helpers import rf

    site = Site(sensors=(rf("rf1", (0, 0, 3), sigma=1.5, pd=0.9), rf("rf2", (600, 0, 3), sigma=1.5, pd=0.9),
                         rf("rf3", (300, 520, 3), sigma=1.5, pd=0.9)))
    dets = simulate(site, _FAR_TARGET, 20.0, period_s=0.5, seed=0)
    cases = (({"rp_merge_overlap": 0.0}, False), ({}, True),
             ({"rp_merge_overlap": 0.0, "rp_merge_probability": 0.99}, True))
    for init, expect in cases:
        tracker = Tracker(site, init=init)
        snaps = [s for b in by_time(dets) for s in tracker.process(b)]
        assert tracker.initiator.stats["rp_groups"] >= 1
        assert any(s.status == "confirmed" for s in snaps) == expect, init
        assert (tracker.stats["rp_merged"] >= 1) == ("rp_merge_overlap" not in init), init


def _group_of_two(x_a, x_b, P, llr_a, llr_b, ordinary=None, **init):
    """A tracker holding one range-parameterised group of two members (and optionally an
    ordinary track at ``ordinary``), both members updated at t = 1 s and seen by two sensors
    (the site's two: both members are located, see init.rp_merge_located)."""
    from _tracking_helpers import rf
    from droneshield.tracking.initiation import NewTrack

    site = Site(sensors=(rf("a", (0, 0, 0)), rf("b", (1000, 0, 0))))
    tracker = Tracker(site, init=init)
    det = Detection(t=1.0, sensor="a", id=0, az_deg=45.0)
    born = [NewTrack(1.0, np.asarray(x, float), P.copy(), (det,), group=0) for x in (x_a, x_b)]
    if ordinary is not None:
        born.append(NewTrack(1.0, np.asarray(ordinary, float), P.copy(), (det,)))
    tracker._add_tracks(born)
    c = tracker._cols
    c["smask"][:] = np.uint64(0b11)
    c["llr"][:2] = (llr_a, llr_b)
    tracker._scan_t = 1.0
    return tracker


def test_overlapping_range_hypotheses_merge_by_moment_matching():
    # Two members with one covariance P and means d apart: the Bhattacharyya
    # coefficient is exp(-d^T P^-1 d / 8), so at 0.5 sigma (BC 0.97 >= 0.9) they merge
    # into N(w_a x_a + w_b x_b, P + w_a w_b d d^T), weights from the scores
    # (w ~ exp(llr)), with the score of their union ln((e^a + e^b) / 2); at 2 sigma
    # (BC 0.61) they are two hypotheses and both stay -- unless (init.rp_merge_located,
    # default) both are located by the site's sensors and the merged posterior is located
    # too (horizontal sigma sqrt(40^2 + w_a w_b 80^2) = 53 m, within the confirmation bound,
    # delete.max_position_sigma_m 120 m): then they merge the same way; at 7 sigma (130 m)
    # they do not.
    P = np.diag([40.0**2, 40.0**2, 30.0**2, 5.0**2, 5.0**2, 2.0**2])
    x_a = np.array([500.0, 500.0, 60.0, 3.0, 0.0, 0.0])
    u = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    for k_sigma, located, merged in ((0.5, False, True), (2.0, False, False), (2.0, True, True), (7.0, True, False)):
        x_b = x_a + np.r_[k_sigma * 40.0 * u, 0.0, 0.0, 0.0]
        tracker = _group_of_two(x_a, x_b, P, 12.0, 11.0, rp_merge_located=located)
        tracker._prune_groups()
        c = tracker._cols
        alive = np.flatnonzero(c["status"] != DELETED)
        assert tracker.stats["rp_merged"] == int(merged)
        if not merged:
            assert len(alive) == 2 and np.all(c["group"] >= 0)
            continue
        assert len(alive) == 1 and c["group"][alive[0]] == -1  # the last member leaves the group
        w_a = 1.0 / (1.0 + np.exp(-1.0))
        x6, P6 = tracker._est.mean_cov({k: c[k][alive] for k in tracker._est.columns()})
        d = x_a - x_b
        np.testing.assert_allclose(x6[0], w_a * x_a + (1 - w_a) * x_b, atol=1e-9)
        np.testing.assert_allclose(P6[0], P + w_a * (1 - w_a) * np.outer(d, d), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(c["llr"][alive[0]], np.log((np.exp(12.0) + np.exp(11.0)) / 2.0))


def test_a_released_range_hypothesis_inside_an_ordinary_tracks_gate_is_dropped():
    # The group's last member would become a second track of a target an ordinary
    # track already holds (position inside the gate_probability gate of the summed
    # covariances: chi-square(3) 0.999 = 16.3): it is dropped, not released. A member
    # 10 sigma of the summed covariance away is released as usual.
    P = np.diag([20.0**2, 20.0**2, 20.0**2, 5.0**2, 5.0**2, 2.0**2])
    x_a = np.array([500.0, 500.0, 60.0, 3.0, 0.0, 0.0])
    x_far = x_a + np.r_[0.0, 2000.0, 0.0, 0.0, 0.0, 0.0]  # the other member, pruned by score
    for offset_m, dropped in ((20.0, True), (10.0 * np.sqrt(2.0) * 20.0, False)):
        ordinary = x_a + np.r_[offset_m, 0.0, 0.0, 0.0, 0.0, 0.0]
        tracker = _group_of_two(x_a, x_far, P, 20.0, 0.0, ordinary=ordinary)
        tracker._prune_groups()
        c = tracker._cols
        assert c["status"][1] == DELETED  # pruned by score (20 - 0 > rp_prune_llr)
        assert (c["status"][0] == DELETED) == dropped
        assert tracker.stats["rp_duplicates"] == int(dropped)
        if not dropped:
            assert c["group"][0] == -1


def _two_drones_in_one_gate(gated_birth):
    # Drone A flies alone for 5 s and is confirmed; then drone B appears 8 m beside it
    # (2.7 sigma of the 3 m radar noise: inside A's 99.9 % gate), same velocity.
    site = Site(sensors=(radar(pd=1.0),))
    v = (5.0, 0.0, 0.0)
    a = simulate(site, [((500.0, 300.0, 100.0), v)], 12.0, offsets=[0.0], seed=1)
    b = [d for d in simulate(site, [((500.0, 308.0, 100.0), v)], 12.0, offsets=[0.0], seed=2) if d.t >= 5.0]
    b = [dataclasses.replace(d, id=f"b-{d.id}") for d in b]
    tracker = Tracker(site, init={"gated_birth": gated_birth})
    for batch in by_time(sorted([*a, *b], key=lambda d: (d.t, str(d.id)))):
        tracker.process(batch)
    return tracker


def test_second_radar_report_in_a_confirmed_tracks_gate_starts_a_track_when_that_track_took_its_own():
    # One radar report per object: with A's track holding A's report, B's report in
    # A's gate is a second object, and B gets a track of its own.
    tracker = _two_drones_in_one_gate("resolved")
    conf = tracker.tracks("confirmed")
    assert len(conf) == 2
    north = sorted(s.position[1] for s in conf)
    for y, y_true in zip(north, (300.0, 308.0)):
        # 3 m range / 0.3 deg (2.6 m at 580 m) noise, many scans: well inside 4 m of each lane.
        assert abs(y - y_true) < 4.0
    assert tracker.stats["gated_not_initiated"] == 0


def test_gated_birth_never_keeps_the_old_rule_of_no_birth_inside_a_confirmed_gate():
    tracker = _two_drones_in_one_gate("never")
    assert len(tracker.tracks("confirmed")) == 1
    assert tracker.stats["gated_not_initiated"] >= 1


def test_radar_birth_beside_confirmed_tracks_takes_their_velocity_as_its_prior():
    # Three confirmed drones 20 m apart at 10 m/s east; a fourth appears 20 m behind them
    # (within init.group_radius_m 50 of all three: group_min_tracks 3). Its prior is their
    # mean velocity, with their mean velocity covariance plus the sample spread of their
    # velocities (group-motion prior), not N(0, 20^2).
    site = Site(sensors=(radar(pd=1.0),))
    v = (10.0, 0.0, 0.0)
    lead = simulate(site, [((500.0, 300.0 + 20.0 * k, 100.0), v) for k in range(3)], 6.0, offsets=[0.0], seed=3)
    late = [dataclasses.replace(d, id=f"c-{d.id}")
            for d in simulate(site, [((480.0, 320.0, 100.0), v)], 6.0, offsets=[0.0], seed=5) if d.t == 5.0]
    tracker = Tracker(site)
    for batch in by_time(sorted([*lead, *late], key=lambda d: (d.t, str(d.id)))):
        tracker.process(batch)
    conf = tracker.tracks("confirmed")
    new = tracker.tracks("tentative")
    assert len(conf) == 3 and len(new) == 1
    vs = np.array([s.velocity for s in conf])
    Pv = np.array([np.array(s.covariance)[3:, 3:] for s in conf])
    expect = Pv.mean(axis=0) + np.cov(vs.T)
    assert np.allclose(new[0].velocity, vs.mean(axis=0))
    assert np.allclose(np.array(new[0].covariance)[3:, 3:], expect)
    # ... which holds the true velocity within its 99.9 % ellipsoid (chi-square, 3 dof).
    e = np.array(new[0].velocity) - np.array(v)
    assert e @ np.linalg.solve(expect, e) < chi2.ppf(0.999, 3)
    # Alone (the rule off) it would start with the population prior.
    off = Tracker(site, init={"group_radius_m": 0.0})
    for batch in by_time(sorted([*lead, *late], key=lambda d: (d.t, str(d.id)))):
        off.process(batch)
    # (20 m/s per horizontal axis, init.velocity_sigma_vertical_mps 5 m/s vertically)
    assert np.allclose(np.diag(np.array(off.tracks("tentative")[0].covariance))[3:], [20.0**2, 20.0**2, 5.0**2])


def _formation(formation_sigma_mps, seed=7, extra=()):
    # Four drones abreast, 20 m apart, 10 m/s east, seen by one radar at ~600 m.
    site = Site(sensors=(radar(pd=1.0),))
    v = (10.0, 0.0, 0.0)
    targets = [((400.0, 400.0 + 20.0 * k, 100.0), v) for k in range(4)] + list(extra)
    dets = simulate(site, targets, 20.0, offsets=[0.0], seed=seed)
    tracker = Tracker(site, motion="cv", init={"formation_sigma_mps": formation_sigma_mps})
    for batch in by_time(dets):
        tracker.process(batch)
    return tracker


def test_formation_pseudo_measurement_is_the_kalman_update_with_the_neighbours_mean_velocity():
    # z = mean of the neighbours' velocities, H = [0 I], R = their sample covariance
    # + sigma_f^2 I + their mean velocity covariance; a plain linear Kalman update.
    tracker = _formation(0.5)
    assert tracker.stats["formation_updates"] > 0
    c = tracker._cols
    x0, P0 = c["x"].copy(), c["P"].copy()
    conf = np.flatnonzero(c["status"] == 1)
    assert len(conf) == 4
    # An inner member: neighbours 20, 20 and 40 m away (init.group_radius_m 50, group_min_tracks 3).
    i = conf[np.argsort(x0[conf, 1])[1]]
    nb = [j for j in conf if j != i and np.linalg.norm(x0[j, :3] - x0[i, :3]) <= 50.0]
    assert len(nb) == 3
    v = x0[nb, 3:]
    R = np.cov(v.T) + 0.25 * np.eye(3) + P0[nb, 3:, 3:].mean(axis=0)
    H = np.hstack([np.zeros((3, 3)), np.eye(3)])
    S = H @ P0[i] @ H.T + R
    K = P0[i] @ H.T @ np.linalg.inv(S)
    x_expect = x0[i] + K @ (v.mean(axis=0) - x0[i, 3:])
    P_expect = (np.eye(6) - K @ H) @ P0[i] @ (np.eye(6) - K @ H).T + K @ R @ K.T
    tracker._formation_velocity(float(c["t"][i]))
    assert np.allclose(c["x"][i], x_expect)
    assert np.allclose(c["P"][i], P_expect)


def test_formation_members_get_tighter_velocities_that_still_hold_the_truth():
    off, on = _formation(0.0), _formation(0.5)
    assert off.stats["formation_updates"] == 0 and on.stats["formation_updates"] > 0
    gate = chi2.ppf(0.999, 3)
    for tr in (off, on):
        for s in tr.tracks("confirmed"):
            e = np.array(s.velocity) - (10.0, 0.0, 0.0)
            assert e @ np.linalg.solve(np.array(s.covariance)[3:, 3:], e) < gate
    tr_off = np.mean([np.trace(np.array(s.covariance)[3:, 3:]) for s in off.tracks("confirmed")])
    tr_on = np.mean([np.trace(np.array(s.covariance)[3:, 3:]) for s in on.tracks("confirmed")])
    assert tr_on < tr_off


def test_a_drone_crossing_a_formation_is_not_pulled_to_its_velocity():
    # A fifth drone flying north at 10 m/s passes through the formation: its velocity is
    # outside the chi-square gate of the group's, so the pseudo-measurement leaves it alone.
    tracker = _formation(0.5, extra=[((430.0, 330.0, 100.0), (0.0, 10.0, 0.0))])
    conf = tracker.tracks("confirmed")
    north = [s for s in conf if s.velocity[1] > 5.0]
    assert len(north) == 1
    e = np.array(north[0].velocity) - (0.0, 10.0, 0.0)
    assert e @ np.linalg.solve(np.array(north[0].covariance)[3:, 3:], e) < chi2.ppf(0.999, 3)


def test_formation_pseudo_measurement_leaves_the_manoeuvre_mode_free():
    # Station keeping belongs to the formation-flying modes: the IMM mode of largest
    # process noise (leaving the formation) keeps its estimate, the others are updated.
    site = Site(sensors=(radar(pd=1.0),))
    v = (10.0, 0.0, 0.0)
    dets = simulate(site, [((400.0, 400.0 + 20.0 * k, 100.0), v) for k in range(4)], 12.0, offsets=[0.0], seed=7)
    tracker = Tracker(site, init={"formation_sigma_mps": 0.5})
    for batch in by_time(dets):
        tracker.process(batch)
    c = tracker._cols
    free = tracker._free_mode
    assert tracker.motion.mode_names[free] == "manoeuvre"
    x0, P0 = c["x"].copy(), c["P"].copy()
    tracker._formation_velocity(float(c["t"].max()))
    moved = np.any(np.abs(c["x"] - x0) > 0, axis=2)  # (tracks, modes)
    assert moved.any()
    assert not moved[:, free].any() and np.array_equal(c["P"][:, free], P0[:, free])


def test_a_birth_beyond_every_sensors_reach_is_not_added_and_never_needs_jitter():
    # Two RF arrays both report an elevation of exactly 90 deg with azimuths whose
    # horizontal lines cross 1 km away: the elevation-implied height is r tan(90 deg)
    # ~ 1.7e19 m, and the triangulation's information matrix there is singular in height
    # (variance ~1e67 m^2). Such a state lies beyond every sensor's reach (it would be
    # deleted as "outside" at the next scan) and, while it lived, each innovation
    # covariance H P H^T + R computed at that scale was indefinite in floating point.
    from _tracking_helpers import rf

    site = Site(sensors=(rf("a", (0, 0, 2), el=True), rf("b", (1500, 0, 2), el=True)))
    tracker = Tracker(site)
    for k in range(5):
        tracker.process([Detection(t=float(k), sensor="a", id=f"a{k}", az_deg=45.0, el_deg=90.0),
                         Detection(t=float(k), sensor="b", id=f"b{k}", az_deg=315.0, el_deg=90.0)])
    assert tracker.stats["rejected_births"] > 0
    assert tracker.stats["jittered_innovations"] == 0
    assert tracker.n_tracks == 0


def test_a_birth_whose_covariance_is_not_positive_definite_is_not_added():
    from droneshield.tracking.initiation import NewTrack

    class Indefinite:
        def propose(self, t_s, detections):
            x = np.array([400.0, 300.0, 80.0, 0.0, 0.0, 0.0])
            good = np.diag([100.0, 100.0, 100.0, 25.0, 25.0, 25.0])
            bad = good.copy()
            bad[0, 1] = bad[1, 0] = 200.0  # |rho| = 2: not a covariance
            return [NewTrack(float(t_s), x, good, tuple(detections)), NewTrack(float(t_s), x + 50.0, bad, tuple(detections))]

    site = Site(sensors=(radar(pd=1.0),))
    tracker = Tracker(site, initiator=Indefinite())
    tracker.process([Detection(t=0.0, sensor="r1", id="d0", az_deg=53.0, el_deg=9.0, range_m=500.0)])
    assert tracker.n_tracks == 1 and tracker.stats["rejected_births"] == 1
    P = tracker._est.mean_cov({k: tracker._cols[k] for k in tracker._est.columns()})[1]
    assert np.all(np.linalg.eigvalsh(P) > 0)


def _cohort(targets, seed=11, **init):
    # One radar (pd 1, 1 deg / 5 m: 12 m cross-range at 700 m), scans at t = 0 and 1 s.
    # After the first scan every drone has a young track with the population prior; the
    # cohort update is then run for the second scan, before its association.
    from droneshield.core.types import Sensor

    site = Site(sensors=(Sensor("r1", "radar", (0.0, 0.0, 0.0), sigma_az_deg=1.0, sigma_el_deg=1.0,
                                sigma_range_m=5.0, p_detect=1.0, clutter_per_scan=0.0, max_range_m=3000.0),))
    dets = simulate(site, targets, 2.0, offsets=[0.0], seed=seed)
    tracker = Tracker(site, init=init)
    first, second = by_time(dets)
    tracker.process(first)
    assert tracker.n_tracks == len(targets)
    tracker._cohort_velocity(1.0, site.sensors[0], second)
    xn, Pn = tracker._est.mean_cov({k: tracker._cols[k] for k in tracker._est.columns()})
    return tracker, xn, Pn


def test_a_young_formation_takes_its_common_velocity_before_its_second_scan_is_associated():
    # Six drones 20 m apart (two rows of three), 10 m/s east, 700 m out: each one's first
    # gate holds its neighbours' reports. Their common velocity, estimated from the two
    # scans without deciding which report is whose, becomes each member's prior: it holds
    # the truth within its 99.9 % ellipsoid and is tighter than the population prior.
    v = np.array([10.0, 0.0, 0.0])
    targets = [((700.0 + 20.0 * i, 20.0 * j, 100.0), tuple(v)) for i in range(3) for j in range(2)]
    tracker, xn, Pn = _cohort(targets)
    assert tracker.stats["cohort_velocity"] == len(targets)
    for k in range(len(targets)):
        e = xn[k, 3:] - v
        assert e @ np.linalg.solve(Pn[k, 3:, 3:], e) < chi2.ppf(0.999, 3)
        # horizontal variance at most half the population prior's (20^2 per axis); the
        # cross-range axis stays the wider (12 m reports, 20 m spacing: ambiguous pairs
        # inform less, Louis' missing information)
        assert np.trace(Pn[k, 3:5, 3:5]) < 0.5 * 2 * 20.0**2
        assert Pn[k, 3, 3] < Pn[k, 4, 4]
    # The rule off: every track keeps the population prior N(0, diag(20^2, 20^2, 5^2)).
    off, xo, Po = _cohort(targets, cohort_velocity=False)
    assert off.stats["cohort_velocity"] == 0
    assert np.allclose(xo[:, 3:], 0.0) and np.allclose(np.diagonal(Po, axis1=1, axis2=2)[:, 3:], [20.0**2, 20.0**2, 5.0**2])


def test_a_young_crowd_flying_different_velocities_keeps_priors_that_hold_each_drone():
    # Five drones within 50 m of each other but flying apart at 10 m/s (a crowd, not a
    # formation): the members' displacement velocities scatter beyond their noise, so the
    # prior each gets (if any) is wide enough to hold its own velocity.
    dirs = [(10.0, 0.0, 0.0), (-10.0, 0.0, 0.0), (0.0, 10.0, 0.0), (0.0, -10.0, 0.0), (7.0, 7.0, 0.0)]
    targets = [((700.0 + 20.0 * (k % 3), 20.0 * (k // 3), 100.0), d) for k, d in enumerate(dirs)]
    tracker, xn, Pn = _cohort(targets)
    assert tracker.stats["cohort_velocity"] == len(targets)
    for k, d in enumerate(dirs):
        e = xn[k, 3:] - np.array(d)
        assert e @ np.linalg.solve(Pn[k, 3:, 3:], e) < chi2.ppf(0.999, 3)


def test_a_young_column_whose_lead_is_missed_is_ambiguous_and_keeps_the_population_prior():
    # Five drones 30 m apart along the radar's line of sight, closing at 10 m/s. With every
    # report of the second scan their common velocity is identified; with the lead's report
    # missing, the shift by one spacing back (-20 m/s: each member to the report of the one
    # behind, the last one missed) explains as many reports as the truth (+10 m/s: the lead
    # missed), so the cohort is left alone rather than given either velocity.
    from droneshield.core.types import Sensor

    site = Site(sensors=(Sensor("r1", "radar", (0.0, 0.0, 0.0), sigma_az_deg=1.0, sigma_el_deg=1.0,
                                sigma_range_m=5.0, p_detect=1.0, clutter_per_scan=0.0, max_range_m=3000.0),))
    targets = [((0.0, 300.0 + 30.0 * k, 100.0), (0.0, -10.0, 0.0)) for k in range(5)]
    first, second = by_time(simulate(site, targets, 2.0, offsets=[0.0], seed=11))
    lead = min(second, key=lambda d: d.range_m)
    for reports, applied in ((second, True), ([d for d in second if d is not lead], False)):
        tracker = Tracker(site)
        tracker.process(first)
        tracker._cohort_velocity(1.0, site.sensors[0], reports)
        assert tracker.stats["cohort_velocity"] == (5 if applied else 0)
        assert tracker.stats["cohort_ambiguous"] == (0 if applied else 1)
        xn, Pn = tracker._est.mean_cov({k: tracker._cols[k] for k in tracker._est.columns()})
        for k in range(5):
            e = xn[k, 3:] - (0.0, -10.0, 0.0)
            assert e @ np.linalg.solve(Pn[k, 3:, 3:], e) < chi2.ppf(0.999, 3)
        if not applied:
            assert np.allclose(np.diagonal(Pn, axis1=1, axis2=2)[:, 3:], [20.0**2, 20.0**2, 5.0**2])


def _column_scans(seed=11):
    from droneshield.core.types import Sensor

    site = Site(sensors=(Sensor("r1", "radar", (0.0, 0.0, 0.0), sigma_az_deg=1.0, sigma_el_deg=1.0,
                                sigma_range_m=5.0, p_detect=1.0, clutter_per_scan=0.0, max_range_m=3000.0),))
    targets = [((0.0, 300.0 + 30.0 * k, 100.0), (0.0, -10.0, 0.0)) for k in range(5)]
    return site, by_time(simulate(site, targets, 3.0, offsets=[0.0], seed=seed))


def test_an_ambiguous_cohort_is_held_one_scan_and_registered_with_the_next():
    # The column of the test above, its lead missed in the second scan (t = 1): the
    # registration is ambiguous, so the members take no report of that scan and its reports
    # start no track (a young track taking a neighbour's report is how a formation's tracks
    # slide along it). The third scan (t = 2, every report) is registered with the held one:
    # the shift by one spacing per scan now leaves the last member without a report in both
    # scans, so the common velocity is identified and every member's prior holds the truth.
    site, (first, second, third) = _column_scans()
    lead = min(second, key=lambda d: d.range_m)
    second = [d for d in second if d is not lead]
    tracker = Tracker(site)
    tracker.process(first)
    tracker.process(second)
    assert tracker.stats["cohort_ambiguous"] == 1 and tracker.stats["cohort_held"] == 5
    assert tracker.n_tracks == 5 and np.all(tracker._cols["n_loc"] == 1)
    assert len(tracker._holds) == 1 and np.all(tracker._cols["hold"] >= 0)
    tracker._cohort_velocity(2.0, site.sensors[0], third)
    assert tracker.stats["cohort_velocity"] == 5 and tracker.stats["cohort_ambiguous"] == 1
    assert np.all(tracker._cols["hold"] == -1)
    xn, Pn = tracker._est.mean_cov({k: tracker._cols[k] for k in tracker._est.columns()})
    for k in range(5):
        e = xn[k, 3:] - (0.0, -10.0, 0.0)
        assert e @ np.linalg.solve(Pn[k, 3:, 3:], e) < chi2.ppf(0.999, 3)
        assert Pn[k, 4, 4] < 0.25 * 20.0**2
    # The rest of the third scan as usual: the five tracks take its five reports.
    tracker.process(third)
    assert tracker.n_tracks == 5 and np.all(tracker._cols["n_loc"] == 2) and not tracker._holds
    # Hold off: the members take the second scan's reports as any young track does.
    off = Tracker(site, init={"cohort_hold": False})
    off.process(first)
    off.process(second)
    assert off.stats["cohort_ambiguous"] == 1 and off.stats["cohort_held"] == 0
    assert np.sum(off._cols["n_loc"] == 2) == 4


def test_a_held_scan_survives_rollback_and_expires_with_its_members():
    site, (first, second, third) = _column_scans()
    lead = min(second, key=lambda d: d.range_m)
    tracker = Tracker(site)
    tracker.process(first)
    tracker.process([d for d in second if d is not lead])
    st = tracker._state()
    holds = dict(tracker._holds)
    tracker._holds.clear()
    tracker._restore(st)
    assert tracker._holds.keys() == holds.keys()
    # The hold expires after delete.tentative_max_coast_s (3 s) without the sensor's next scan.
    tracker._cohort_velocity(5.0, site.sensors[0], third)
    assert not tracker._holds and np.all(tracker._cols["hold"] == -1)


def test_a_cohort_chain_stays_linked_across_a_member_the_first_scan_missed():
    # The column's middle member missed by the first scan: four young tracks, 30 m apart
    # but 60 m across the gap. Linked within 2 x group_radius_m (100 m) they are one cohort
    # and get their common velocity; linked within 50 m they are two pairs, too few.
    site, (first, second, third) = _column_scans()
    middle = sorted(first, key=lambda d: d.range_m)[2]
    first = [d for d in first if d is not middle]
    for radius, members in ((None, 4), (50.0, 0)):
        tracker = Tracker(site, init={"cohort_radius_m": radius})
        tracker.process(first)
        tracker._cohort_velocity(1.0, site.sensors[0], second)
        assert tracker.stats["cohort_velocity"] == members
    for bad in (0.0, -5.0, "far", True):
        try:
            TrackerConfig(init={"cohort_radius_m": bad})
        except ValueError as e:
            assert "cohort_radius_m" in str(e)
        else:
            raise AssertionError(f"cohort_radius_m={bad!r} accepted")


def _climbing_radar_run(vz_mps, seed, duration_s=60.0, **config):
    """A drone 670 m from a radar (0.3 deg elevation: 3.5 m of height per report, 2 Hz) flying
    east at 5 m/s whose climb rate switches between +vz_mps and -vz_mps every 3 s. Returns the
    tracker and, for confirmed snapshots after 20 s, the vertical-velocity NEES and sigma."""
    from _tracking_helpers import observe

    site = Site(sensors=(radar(pd=1.0),))
    rng = np.random.default_rng(seed)
    p, v, dets, truth = np.array([600.0, 300.0, 80.0]), np.array([5.0, 0.0, 0.0]), [], {}
    for k in range(int(round(duration_s / 0.01))):  # 10 ms integration steps, a report every 0.5 s
        t = round(0.01 * k, 3)
        v[2] = vz_mps if (t // 3.0) % 2 == 0 else -vz_mps
        if k % 50 == 0:
            dets.append(Detection(t=t, sensor="r1", id=f"r1-{t:.3f}", **observe(site.sensors[0], p, v, t, rng)))
            truth[t] = np.concatenate([p, v])
        p = p + 0.01 * v
    tracker = Tracker(site, **config)
    nees, sig = [], []
    for batch in by_time(dets):
        for s in tracker.process(batch):
            if s.status == "confirmed" and s.t > 20.0:
                e = truth[round(s.t, 3)][5] - s.state[5]
                nees.append(e * e / s.covariance_array[5, 5])
                sig.append(np.sqrt(s.covariance_array[5, 5]))
    return tracker, np.array(nees), np.array(sig)


def test_a_drone_reversing_its_climb_rate_widens_its_own_vertical_covariance():
    # +-4 m/s reversed every 3 s is far more vertical acceleration than the modes' up-axis
    # densities allow (2 m^2/s^3 at most), so the vertical-velocity NEES of the fixed model
    # is many times chi-square(1)'s mean of 1. The height corrections then come in runs of
    # one sign (their fading sum, normalised, is well above its mean of 1), the track's
    # vertical noise level rises, and its vertical covariance follows its climbs more
    # closely: larger sigma, smaller NEES, on every seed.
    for seed in range(3):
        fixed, nees_fixed, sig_fixed = _climbing_radar_run(4.0, seed, vertical_noise={"adapt": False})
        adapted, nees_adapted, sig_adapted = _climbing_radar_run(4.0, seed, vertical_noise={"adapt": True})
        assert nees_fixed.mean() > chi2.ppf(0.95, 1)
        assert nees_adapted.mean() < 0.9 * nees_fixed.mean()
        assert sig_adapted.mean() > sig_fixed.mean()
        assert np.all(np.exp(adapted._cols["log_qv"]) > 1.0)


def test_a_level_flyer_keeps_the_motion_models_vertical_noise():
    # A drone holding its altitude moves vertically less than the modes allow: its
    # normalised height corrections average below 1, the estimated level goes below 1, and
    # the applied factor is clipped at vertical_noise.min_scale (1): the track is the
    # fixed model's (an altitude hold does not make it over-confident when it then climbs).
    for seed in range(2):
        fixed, nees_fixed, sig_fixed = _climbing_radar_run(0.0, seed, vertical_noise={"adapt": False})
        adapted, nees_adapted, sig_adapted = _climbing_radar_run(0.0, seed, vertical_noise={"adapt": True})
        assert np.all(adapted._cols["log_qv"] < 0.0)
        assert np.allclose(sig_adapted, sig_fixed, rtol=1e-3)
        assert np.allclose(nees_adapted, nees_fixed, rtol=1e-3, atol=1e-6)


def test_vertical_noise_config_is_validated():
    with pytest.raises(ValueError, match="min_scale"):
        TrackerConfig(vertical_noise={"min_scale": 2.0})
    with pytest.raises(ValueError, match="unknown vertical_noise keys"):
        TrackerConfig(vertical_noise={"level": 1.0})


def test_the_gate_shares_each_tracks_linearisation_and_matches_the_per_pair_gate():
    # With an additive-noise filter and one sensor's reports (rows differing in noise
    # only), the gate linearises each track once and forms every pair from it. A filter
    # that does not declare additive noise takes the per-pair path; both must track alike
    # (passive bearings with clutter, acoustic delay, radar; IMM modes; per-report sigmas).
    from droneshield.tracking.filters import EKF

    class CountingEKF(EKF):
        rows = 0

        def innovation(self, meas, x, P, z):
            self.rows += len(np.atleast_2d(x))
            return super().innovation(meas, x, P, z)

    class PerPairEKF(CountingEKF):
        additive_noise = False

    site = Site(sensors=passive_site().sensors + (radar("r1", (700.0, 500.0, 0.0), clutter=2.0),))
    targets = [((300.0 + 200.0 * k, 400.0 + 90.0 * k, 60.0 + 10.0 * k), (4.0 - k, 2.0, 0.0)) for k in range(5)]
    dets = simulate(site, targets, 12.0, clutter=3, seed=4)
    dets = [dataclasses.replace(d, sigma_az_deg=0.5 + (i % 3) * 0.4) if d.sensor.startswith("rf") else d
            for i, d in enumerate(dets)]
    runs = []
    filters = (CountingEKF(), PerPairEKF())
    for f in filters:
        tracker = Tracker(site, filter=f)
        runs.append([s for b in by_time(dets) for s in tracker.process(b)])
    shared, per_pair = runs
    assert filters[0].rows < 0.8 * filters[1].rows  # the gate linearised fewer rows
    assert len(shared) == len(per_pair) > 20
    for a, b in zip(shared, per_pair):
        assert (a.track, a.t, a.detections) == (b.track, b.t, b.detections)
        np.testing.assert_allclose(a.position, b.position, rtol=0, atol=1e-6)
        np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-6, atol=1e-6)


def test_only_rows_that_share_their_geometry_count_as_row_invariant():
    from droneshield.tracking.measurements import AzimuthModel, BBoxSizeModel

    s = passive_site().sensors[0]
    m = AzimuthModel(s.position_array, np.array([0.01, 0.02, 0.03]))
    assert m.n_rows == 3 and m.prediction_row_invariant()
    moved = AzimuthModel(np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 2.0], [5.0, 0.0, 2.0]]), np.array([0.01, 0.02, 0.03]))
    assert not moved.prediction_row_invariant()
    assert moved.take([0, 1]).prediction_row_invariant()
    from droneshield.core.types import Intrinsics, Orientation

    cam = Sensor("c1", "camera", (0.0, 0.0, 2.0), orientation=Orientation(0.0, 5.0, 0.0),
                 intrinsics=Intrinsics(1000.0, 1000.0, 640.0, 360.0, 1280, 720), sigma_px=2.0)
    sizes = BBoxSizeModel(cam.camera_model(), np.array([0.45, 0.45, 1.2]), np.array([10.0, 12.0, 30.0]), np.array([2.0, 2.0, 2.0]))
    assert not sizes.prediction_row_invariant()
    assert sizes.take([0, 1]).prediction_row_invariant()


def _state_vector_feed(hold):
    """An aircraft at 50 m/s east, one row per second, as a state-vector feed sends it: a new
    position fix only every ``hold`` seconds, the rows between repeating the last one."""
    rng = np.random.default_rng(3)
    p0, v = np.array([-2000.0, 300.0, 800.0]), np.array([50.0, 0.0, 0.0])
    rows, fix = [], None
    for k in range(40):
        if k % hold == 0:
            fix = tuple(p0 + v * k + rng.normal(0.0, 3.0, 3))
        # the held horizontal fix comes with a fresh altitude (altitude messages are separate)
        up = fix[2] if k % hold == 0 else float(p0[2] + rng.normal(0.0, 3.0))
        rows.append(Detection(t=float(k), sensor="ads", id=f"r{k}", position=(fix[0], fix[1], up), icao24="4ca1f2"))
    return rows, p0, v


def test_stale_adsb_fixes_are_rejected_and_counted_not_taken_as_fixes():
    site = Site(sensors=(Sensor("ads", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=3.0, p_detect=1.0, max_range_m=5000.0),))
    rows, p0, v = _state_vector_feed(hold=3)
    errors = {}
    for reject in (True, False):
        tracker = Tracker(site, reject_stale_fixes=reject)
        err = []
        for d in rows:
            for s in tracker.process([d]):
                if s.status == "confirmed":
                    err.append(np.linalg.norm(np.asarray(s.position) - (p0 + v * s.t)))
        errors[reject] = float(np.sqrt(np.mean(np.square(err))))
        if reject:
            assert tracker.stats["stale"] == 26 and tracker.stats["accepted"] == 14  # 40 rows, 14 fixes
            assert tracker.stats["duplicate"] == 0
        else:
            assert tracker.stats["stale"] == 0 and tracker.stats["accepted"] == 40
    # Taken as fixes, the repeats (the aircraft 'stopped' for 2 s, then 150 m on) wreck the track:
    # RMSE 4.6 m rejected, 163 m taken (measured; a fresh fix every 4 s: no track confirmed).
    assert errors[True] < 10.0 < errors[False]


def test_stale_check_is_per_aircraft_and_config_is_validated():
    site = Site(sensors=(Sensor("ads", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=3.0, p_detect=1.0, max_range_m=5000.0),))
    tracker = Tracker(site)
    pos = (100.0, 200.0, 300.0)
    tracker.process([Detection(t=0.0, sensor="ads", id="a", position=pos, icao24="aaaaaa")])
    tracker.process([Detection(t=1.0, sensor="ads", id="b", position=pos, icao24="bbbbbb")])
    tracker.process([Detection(t=2.0, sensor="ads", id="c", position=pos, icao24="aaaaaa")])
    assert tracker.stats["stale"] == 1 and tracker.stats["accepted"] == 2
    with pytest.raises(ValueError, match="reject_stale_fixes"):
        TrackerConfig(reject_stale_fixes="yes")


def _crossing_aircraft_mix(identity, seed):
    """Two aircraft crossing head-on 40 m apart, ADS-B at 1 Hz with a 30 m sigma, P_D 0.9:
    how many tracks took reports of both."""
    site = Site(sensors=(Sensor("ads", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=30.0, p_detect=0.9, max_range_m=20000.0),))
    rng = np.random.default_rng(seed)
    paths = {"a": (np.array([-1000.0, -20.0, 500.0]), np.array([40.0, 1.0, 0.0])),
             "b": (np.array([1000.0, 20.0, 500.0]), np.array([-40.0, -1.0, 0.0]))}
    tracker = Tracker(site, adsb_identity=identity)
    fed = {}
    for k in range(60):
        batch = [Detection(t=float(k), sensor="ads", id=f"{n}{k}", position=tuple(p0 + v * k + rng.normal(0.0, 30.0, 3)), icao24=n)
                 for n, (p0, v) in paths.items() if rng.random() < 0.9]
        for s in tracker.process(batch):
            for d in s.detections:
                fed.setdefault(s.track, set()).add(d[0])
    return sum(len(v) > 1 for v in fed.values())


def test_adsb_identity_keeps_each_aircraft_on_its_own_track():
    # Without the identity the reports' noise (30 m) swaps the two aircraft's reports
    # between the tracks at the crossing (measured: on 24 of 40 seeds a track took both).
    seeds = range(12)
    assert sum(_crossing_aircraft_mix(False, s) for s in seeds) > 0
    assert sum(_crossing_aircraft_mix(True, s) for s in seeds) == 0
    with pytest.raises(ValueError, match="adsb_identity"):
        TrackerConfig(adsb_identity=1)


def test_adsb_identity_codes():
    site = Site(sensors=(Sensor("ads", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=3.0, max_range_m=5000.0),
                         radar(pd=1.0)))
    tr = Tracker(site)
    code = lambda icao, sensor="ads": tr._identity(Detection(t=0.0, sensor=sensor, id=1, position=(0.0, 0.0, 0.0), icao24=icao))
    assert code("4CA1F2") == code(" 4ca1f2 ") == 0x4CA1F2
    assert code("N12345-XY") == code("N12345-XY") > 0xFFFFFF  # not hex: a stable hash above the 24-bit range
    assert code(None) == code("") == code("4ca1f2", sensor="r1") == -1  # no identity, or not ADS-B
    assert Tracker(site, adsb_identity=False)._identity(
        Detection(t=0.0, sensor="ads", id=1, position=(0.0, 0.0, 0.0), icao24="4ca1f2")) == -1


def test_a_soft_update_of_an_imm_track_weighs_each_modes_hypotheses_by_that_modes_posterior():
    # One track, two modes (quiet, agile), two hypotheses: missed (the prediction, mode
    # probabilities 0.9 / 0.1) and a report of weight 0.4 that only the agile mode
    # explains (updated mode probabilities 0.05 / 0.95). p(h, j) = w_h mu_h[j]: the merged
    # modes are 0.56 / 0.44, the quiet mode's state stays near its prediction (its share of
    # the report is 0.4 * 0.05 / 0.56 = 3.6 %) and the agile mode's moves most of the way
    # (0.4 * 0.95 / 0.44 = 86 %). The mixture of each mode is that of a brute-force sum.
    from droneshield.tracking.tracker import _imm_hypothesis_mixture

    d = 2
    x_pred = np.array([[0.0, 0.0], [0.0, 0.0]])
    x_hit = np.array([[1.0, 0.0], [10.0, 2.0]])
    P_pred = np.stack([np.eye(d), 4.0 * np.eye(d)])
    P_hit = np.stack([0.5 * np.eye(d), 2.0 * np.eye(d)])
    xs, Ps = np.stack([x_pred, x_hit]), np.stack([P_pred, P_hit])
    mus = np.array([[0.9, 0.1], [0.05, 0.95]])
    w = np.array([0.6, 0.4])
    mean, cov, mu = _imm_hypothesis_mixture(xs, Ps, mus, w, np.array([0, 0]), 1)
    np.testing.assert_allclose(mu[0], [0.56, 0.44])
    for j in range(2):
        pj = w * mus[:, j] / np.sum(w * mus[:, j])
        m = pj @ xs[:, j]
        C = sum(pj[h] * (Ps[h, j] + np.outer(xs[h, j] - m, xs[h, j] - m)) for h in range(2))
        np.testing.assert_allclose(mean[0, j], m)
        np.testing.assert_allclose(cov[0, j], C)
    assert abs(mean[0, 0, 0] - 0.4 * 0.05 / 0.56 * 1.0) < 1e-12
    assert abs(mean[0, 1, 0] - 0.4 * 0.95 / 0.44 * 10.0) < 1e-12


def test_mode_probabilities_tell_a_hovering_drone_from_a_cruising_one():
    # one drone holds station, one flies straight at 12 m/s; a 0.3 deg / 3 m radar at 1 Hz for 40 s
    site, dets = _radar_run([((600.0, 200.0, 80.0), (0.0, 0.0, 0.0)), ((-500.0, 400.0, 120.0), (12.0, 0.0, 0.0))],
                            40.0)
    tracker = Tracker(site)
    for batch in by_time(dets):
        tracker.process(batch)
    mp = tracker.mode_probabilities()
    snaps = {s.track: s for s in tracker.tracks()}
    assert set(mp) == set(snaps) and len(mp) == 2
    names = ("cruise", "turn_left", "turn_right", "hover", "manoeuvre")
    by_speed = sorted(mp, key=lambda k: np.linalg.norm(snaps[k].velocity))
    hovering, cruising = mp[by_speed[0]], mp[by_speed[1]]
    for m in (hovering, cruising):
        assert tuple(m) == names and sum(m.values()) == pytest.approx(1.0)
    # the chain's stationary prior (sojourns 20, 4, 4, 10, 3 s) gives hover 0.24 and cruise 0.49
    assert hovering["hover"] > 0.4 and hovering["hover"] > cruising["hover"] + 0.2
    assert cruising["cruise"] > 0.6 and cruising["cruise"] > hovering["cruise"] + 0.2
    assert set(tracker.mode_probabilities("all")) >= set(mp)
    single = Tracker(site, {"motion": "cv"})
    for batch in by_time(dets)[:5]:
        single.process(batch)
    assert all(m == {"cv": 1.0} for m in single.mode_probabilities("all").values())
