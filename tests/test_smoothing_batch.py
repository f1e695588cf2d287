"""Batch factor-graph smoothing of recorded tracks: accuracy, consistency, bad input."""
from dataclasses import replace

import numpy as np
from _smoothing_helpers import errors, passive_site, recording
from droneshield.core.types import Detection, Sensor, Site
from droneshield.tracking.motion import ConstantVelocity
from droneshield.tracking.smoothing import (
    rts_smooth_tracks,
    smooth_track,
    smooth_tracks,
)
from scipy.stats import chi2

from droneshield.evaluation.pcrlb import trajectory_pcrlb

Q = 1.0
CV = ConstantVelocity(Q)


def test_smoothed_track_beats_filter_and_stays_near_the_smoothing_bound():
    site = passive_site()
    sq_f = sq_s = sq_b = 0.0
    n = 0
    for seed in range(4):
        dets, X, rows = recording(site, duration_s=30.0, seed=seed, q_mps2=Q)
        rep = smooth_tracks(site, dets, rows, motion=CV, q_segment_s=None)  # the bound is for this fixed model
        assert not rep.issues and all(r.smoothed for r in rep.results.values())
        ef, _ = errors(rows, X)
        es, _ = errors(rep.tracks, X)
        b = trajectory_pcrlb(site, [d.t for d in dets], X, [[d.sensor] for d in dets], CV,
                             prior_cov=rows[0].covariance_array * 100.0)
        sq_f += np.sum(ef**2)
        sq_s += np.sum(es**2)
        sq_b += np.sum(b.smooth_rmse_pos_m**2)
        n += len(rows)
    rmse_f, rmse_s, bound = (np.sqrt(v / n) for v in (sq_f, sq_s, sq_b))
    assert rmse_s < 0.8 * rmse_f  # the future bearings halve the cross-range error of a bearings-only filter
    # 4 runs x 120 rows: an efficient estimator's MSE is the bound to within its sampling spread (~30% here)
    assert 0.6 * bound < rmse_s < 1.4 * bound


def test_smoothed_covariances_are_consistent_across_independent_runs():
    # NEES of one mid-track state over independent runs: sum ~ chi2(6 * runs)
    site = passive_site(rf_el=True)
    total, runs = 0.0, 16
    for seed in range(runs):
        dets, X, rows = recording(site, duration_s=20.0, seed=100 + seed, q_mps2=Q)
        rep = smooth_tracks(site, dets, rows, motion=CV, q_segment_s=None)  # matched fixed model
        k = len(rows) // 2
        e = rep.tracks[k].state - X[k]
        total += float(e @ np.linalg.solve(rep.tracks[k].covariance_array, e))
    lo, hi = chi2.ppf([0.001, 0.999], 6 * runs)
    assert lo < total < hi


def test_smoothing_matches_rts_when_the_filter_linearisation_is_already_good():
    # az/el sensors, matched CV model: the EKF linearises near the truth, so RTS and the graph estimate
    # the same posterior; a Huber kernel tuned to the 95% tail costs only a few percent of efficiency
    site = passive_site(rf_el=True)
    sq_s = sq_r = 0.0
    tail = slice(40, None)  # after the EKF's start-up transient
    for seed in range(7, 11):
        dets, X, rows = recording(site, duration_s=30.0, seed=seed, q_mps2=Q)
        es, _ = errors(smooth_tracks(site, dets, rows, motion=CV, q_segment_s=None).tracks, X)
        er, _ = errors(rts_smooth_tracks(rows, CV), X)
        sq_s += np.sum(es[tail] ** 2)
        sq_r += np.sum(er[tail] ** 2)
    assert np.sqrt(sq_s) < 1.1 * np.sqrt(sq_r)


def test_huber_kernel_resists_uniform_outlier_bearings():
    site = passive_site(rf_el=True)
    out = {}
    for kernel in ("huber", "none"):
        sq = n = 0.0
        for seed in range(3):
            dets, X, rows = recording(site, duration_s=30.0, seed=seed, q_mps2=Q, outlier_fraction=0.08)
            rep = smooth_tracks(site, dets, rows, motion=CV, kernel=kernel, q_segment_s=None)
            e, _ = errors(rep.tracks, X)
            sq += np.sum(e[20:] ** 2)
            n += len(e) - 20
        out[kernel] = np.sqrt(sq / n)
    assert out["huber"] < 0.7 * out["none"]


def test_track_with_one_detection_is_passed_through_with_a_message():
    site = passive_site()
    dets, _X, rows = recording(site, duration_s=5.0, seed=1)
    single = [replace(rows[0], track=9)]
    rep = smooth_tracks(site, dets, rows + single, motion=CV)
    assert rep.results[9].smoothed is False and rep.tracks[-1] == single[0]
    assert any("track 9" in str(i) and "1 usable detection" in str(i) for i in rep.issues)
    assert rep.results[1].smoothed


def test_unknown_detection_id_and_unknown_sensor_are_reported_and_the_rest_smoothed():
    site = passive_site()
    dets, _X, rows = recording(site, duration_s=10.0, seed=2)
    rows[5] = replace(rows[5], detections=("no-such-id",))
    dets = dets + [Detection(t=3.0, sensor="ghost", id="g1", az_deg=10.0)]
    rows[6] = replace(rows[6], detections=rows[6].detections + ("g1",))
    rep = smooth_tracks(site, dets, rows, motion=CV)
    msgs = [str(i) for i in rep.issues]
    assert any("'no-such-id'" in m and "not found" in m for m in msgs)
    assert any("sensor ghost" in m and "unknown sensor" in m for m in msgs)
    assert rep.results[1].smoothed and rep.results[1].n_detections == len(dets) - 2


def test_all_bearings_parallel_is_reported_as_degenerate_not_a_crash():
    # one azimuth-only sensor, target flying straight away from it: range and height are unobservable
    site = Site(sensors=(Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=1.0),))
    dets, _X, rows = recording(site, duration_s=10.0, seed=3, x0=(0.0, 500.0, 50.0, 0.0, 8.0, 0.0), q_mps2=1e-6)
    res = smooth_track(site, rows, {d.id: d for d in dets}, motion=ConstantVelocity(1e-6), q_segment_s=None)
    if res.smoothed:  # the weak prior can make it determinate: then the covariance must show the ignorance
        P = res.states[-1].covariance_array
        assert np.sqrt(P[1, 1]) > 10.0 * np.sqrt(P[0, 0])
    else:
        assert any("degenerate" in str(i) for i in res.issues)


def test_optimiser_stops_at_its_iteration_limit():
    site = passive_site()
    dets, _X, rows = recording(site, duration_s=10.0, seed=4)
    far = [replace(r, position=(r.position[0] + 400.0, r.position[1] - 300.0, r.position[2])) for r in rows]
    res = smooth_track(site, far, {d.id: d for d in dets}, motion=CV, max_iterations=1, q_segment_s=None)
    assert res.solve.iterations == 1 and res.solve.stop in ("max_iterations", "converged")


def test_sensor_with_no_detections_does_not_disturb_smoothing():
    site = passive_site()
    site2 = Site(sensors=site.sensors + (Sensor("rf9", "rf", (5000.0, 5000.0, 0.0), sigma_az_deg=1.0),))
    dets, _X, rows = recording(site, duration_s=10.0, seed=5)
    a = smooth_tracks(site, dets, rows, motion=CV).tracks
    b = smooth_tracks(site2, dets, rows, motion=CV).tracks
    assert np.allclose([r.state for r in a], [r.state for r in b])


def test_optimiser_stops_at_its_time_limit_and_says_so():
    site = passive_site()
    dets, _X, rows = recording(site, duration_s=20.0, seed=6)
    far = [replace(r, position=(r.position[0] + 400.0, r.position[1] - 300.0, r.position[2])) for r in rows]
    res = smooth_track(site, far, {d.id: d for d in dets}, motion=CV, time_limit_s=1e-9)
    assert res.solve.stop == "time_limit" and res.solve.iterations == 0
    assert any("time limit" in str(i) for i in res.issues)
    both = rows + [replace(r, track=2) for r in rows]
    rep = smooth_tracks(site, dets, both, motion=CV, total_time_limit_s=1e-9)
    assert sum("total time limit" in str(i) for i in rep.issues) == 2 and rep.tracks == both  # filter rows kept


def test_evidence_picks_a_larger_process_noise_for_a_manoeuvring_target():
    # truth with q = 8 (and a smoother told q = 1): the evidence must prefer the larger scales
    site = passive_site(rf_el=True)
    dets, X, rows = recording(site, duration_s=20.0, seed=8, q_mps2=8.0)
    res = smooth_track(site, rows, {d.id: d for d in dets}, motion=CV, q_scales=(0.25, 1.0, 4.0, 16.0),
                       q_segment_s=None)
    assert res.q_scale in (4.0, 16.0) and res.states[0].extra["q_scale"] == res.q_scale
    fixed = smooth_track(site, rows, {d.id: d for d in dets}, motion=CV, q_segment_s=None)
    e_a, _ = errors(res.states, X)
    e_f, _ = errors(fixed.states, X)
    assert np.sum(e_a**2) < np.sum(e_f**2)


def test_evidence_picks_a_larger_vertical_process_noise_for_a_climbing_target_only():
    # truth q = 8 on every axis, the smoother told q = 1 horizontally and 0.1 vertically: the vertical sweep
    # must raise the up-axis scale, and the result must beat the fixed model
    site = passive_site(rf_el=True)
    dets, X, rows = recording(site, duration_s=20.0, seed=8, q_mps2=8.0)
    cv = ConstantVelocity(1.0, q_vertical_mps2=0.1)
    res = smooth_track(site, rows, {d.id: d for d in dets}, motion=cv, q_scales=(1.0, 4.0, 16.0),
                       q_vertical_scales=(1.0, 4.0, 16.0, 64.0, 256.0), q_segment_s=None)
    assert res.q_vertical_scale >= 16.0 and res.states[0].extra["q_vertical_scale"] == res.q_vertical_scale
    fixed = smooth_track(site, rows, {d.id: d for d in dets}, motion=cv, q_segment_s=None)
    e_a, _ = errors(res.states, X)
    e_f, _ = errors(fixed.states, X)
    assert np.sum(e_a**2) < np.sum(e_f**2)


def test_per_axis_scaled_cv_equals_cv_with_the_scaled_densities():
    from droneshield.tracking.smoothing import ScaledMotion

    dt = np.array([0.01, 0.5, 2.0])
    got = ScaledMotion(ConstantVelocity(3.0, q_vertical_mps2=0.3), 4.0, 16.0).process_noise(dt)
    want = ConstantVelocity(12.0, q_vertical_mps2=4.8).process_noise(dt)
    assert np.allclose(got, want, rtol=1e-12, atol=0.0)


def test_default_smoother_estimates_process_noise_per_four_second_segment():
    from droneshield.tracking.smoothing import DEFAULT_Q_SEGMENT_S

    site = passive_site(rf_el=True)
    dets, X, rows = recording(site, duration_s=20.0, seed=12, q_mps2=Q)
    default = smooth_tracks(site, dets, rows, motion=CV)
    explicit = smooth_tracks(site, dets, rows, motion=CV, q_segment_s=4.0)
    fixed = smooth_tracks(site, dets, rows, motion=CV, q_segment_s=None)
    assert DEFAULT_Q_SEGMENT_S == 4.0
    assert np.array_equal([r.state for r in default.tracks], [r.state for r in explicit.tracks])
    sc = np.array([r.extra["q_segment_scales"] for r in default.tracks])
    assert sc.shape == (len(rows), 2) and np.all(sc > 0)
    # 20 s = 5 segments: at most 5 distinct horizontal scales along the track
    assert len(np.unique(sc[:, 0])) <= 5
    assert all("q_segment_scales" not in r.extra for r in fixed.tracks)
    # on the matched model both smooth: below the filter's error
    ef, _ = errors(rows, X)
    es, _ = errors(default.tracks, X)
    assert np.sum(es**2) < np.sum(ef**2)


def test_per_track_scales_and_invalid_segment_lengths_are_refused_with_the_default():
    import pytest

    site = passive_site()
    dets, _X, rows = recording(site, duration_s=5.0, seed=1)
    by_id = {d.id: d for d in dets}
    with pytest.raises(ValueError, match="q_segment_s=None"):
        smooth_track(site, rows, by_id, motion=CV, q_scales=(1.0, 2.0))
    for bad in (0.0, -4.0):
        with pytest.raises(ValueError, match="q_segment_s must be > 0"):
            smooth_tracks(site, dets, rows, motion=CV, q_segment_s=bad)


def test_smoother_uses_adsb_reports_given_as_lat_lon_like_the_tracker():
    # The simulator writes ADS-B reports as WGS84 lat/lon/alt (no ENU position); the
    # tracker converts them about the site origin, and so must the smoother: before,
    # every ADS-B detection of the cooperative aircraft's track was an issue
    # ("lacks an ENU position") and the track was smoothed without them.
    from droneshield.core.frames import with_enu_position
    from droneshield.sim.scenario import load_scenario, simulate
    from droneshield.tracking import track_file
    from droneshield.tracking.smoothing import smooth_tracks

    sim = simulate(load_scenario("default").with_duration(20.0))
    adsb = [d for d in sim.detections if d.sensor == "adsb1"]
    assert adsb and all(d.position is None and d.lat is not None for d in adsb)
    enu = with_enu_position(adsb[0], sim.site)
    assert enu.position is not None and np.linalg.norm(enu.position) < 20_000.0
    rf = next(d for d in sim.detections if d.sensor.startswith("rf"))
    assert with_enu_position(rf, sim.site) is rf  # not an ADS-B report: unchanged
    rows = track_file(sim.site, sim.detections)
    report = smooth_tracks(sim.site, sim.detections, rows)
    assert not [i for i in report.issues if "ENU position" in str(i)]
    ids = {d.id for d in adsb}
    used = {i for r in report.tracks if r.status == "confirmed" for i in r.detections}
    assert used & ids  # the aircraft's smoothed rows still list its ADS-B reports
