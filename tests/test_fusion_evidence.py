"""Per-track evidence: hit rates, classes, missing modalities and context."""
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import norm
from droneshield.core.types import (
    Asset,
    Detection,
    Intrinsics,
    Orientation,
    Sensor,
    Site,
    TrackState,
)
from droneshield.fusion.assess import assess_tracks
from droneshield.fusion.evidence import (
    EvidenceBuilder,
    EvidenceConfig,
    asset_entry_time_s,
    association_weights,
    context_score,
    evidence_for_tracks,
)

COV = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))


HQ = (Asset("hq", (0.0, 0.0, 0.0), 100.0),)


def _site(time_of_day_h=12.0, assets=HQ):
    cam = Sensor("cam", "camera", (0.0, 0.0, 2.0), orientation=Orientation(0.0, 5.0, 0.0),
                 intrinsics=Intrinsics(1000.0, 1000.0, 640.0, 360.0, 1280, 720), sigma_px=2.0,
                 p_detect=0.9, max_range_m=2000.0, scan_period_s=1.0)
    rf = Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=2.0, p_detect=0.9, max_range_m=3000.0, scan_period_s=1.0)
    ac = Sensor("ac1", "acoustic", (0.0, 0.0, 0.0), sigma_az_deg=3.0, sigma_el_deg=3.0, p_detect=0.8,
                max_range_m=300.0, scan_period_s=1.0)
    adsb = Sensor("adsb", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=10.0, max_range_m=50000.0)
    return Site(sensors=(cam, rf, ac, adsb), assets=assets, extra={"time_of_day_h": time_of_day_h})


def _flight(start, vel, n=11, dt=1.0, dets_per_step=()):
    """Snapshots of a constant-velocity track and per-step detections from the given makers."""
    snaps, dets = [], []
    for k in range(n):
        t = k * dt
        p = tuple(float(v) for v in np.asarray(start) + np.asarray(vel) * t)
        ids = []
        for make in dets_per_step:
            d = make(k, t, p)
            if d is not None:
                dets.append(d)
                ids.append(d.id)
        snaps.append(TrackState(t, 7, "confirmed", p, tuple(map(float, vel)), COV, tuple(ids), ()))
    return snaps, dets


def _rf(conf):
    return lambda k, t, p: Detection(t, "rf1", f"rf{k}", confidence=conf, az_deg=0.0)


def _ac(conf):
    """Acoustic DOA when the drone is within the array's 300 m (the site's max_range_m)."""
    return lambda k, t, p: (Detection(t, "ac1", f"ac{k}", confidence=conf, az_deg=0.0, el_deg=10.0)
                            if np.linalg.norm(p) <= 300.0 else None)


def _cam(conf, cls):
    return lambda k, t, p: Detection(t, "cam", f"cam{k}", confidence=conf, bbox=(630, 350, 650, 370), cls=cls)


def test_rf_hit_rate_and_confidence_make_r_and_far_acoustic_is_missing_not_zero():
    site = _site()
    snaps, dets = _flight((0, 1000, 100), (0, -10, 0), dets_per_step=[_rf(0.9), _cam(0.8, "drone")])
    b = EvidenceBuilder(site, dets, EvidenceConfig(window_s=10.0))
    ev = [b.update(s) for s in snaps][-1]
    # 11 RF detections, expected 0.9 * 10 s / 1 s = 9: hit rate capped at 1.
    assert ev.rf == pytest.approx(0.9)
    assert ev.visual == pytest.approx(0.8)
    assert ev.acoustic is None and ev.missing["acoustic"] == "not in coverage"
    assert ev.counts["rf"][1] == pytest.approx(9.0)


def test_missed_detections_lower_evidence_by_the_hit_rate():
    site = _site()
    every_third = lambda k, t, p: Detection(t, "rf1", f"rf{k}", confidence=0.9, az_deg=0.0) if k % 3 == 0 else None
    snaps, dets = _flight((0, 1000, 100), (0, -10, 0), dets_per_step=[every_third])
    b = EvidenceBuilder(site, dets)
    ev = [b.update(s) for s in snaps][-1]
    assert ev.rf == pytest.approx(0.9 * 4 / 9.0)  # k = 0, 3, 6, 9 of 9 expected


def test_camera_bird_class_reads_as_low_drone_likeness_and_rf_silence_is_weak_evidence():
    site = _site()
    snaps, dets = _flight((0, 1000, 60), (0, -8, 0), dets_per_step=[_cam(0.9, "bird")])
    b = EvidenceBuilder(site, dets)
    ev = [b.update(s) for s in snaps][-1]
    assert ev.visual == pytest.approx(0.5 * (1 - 0.9))  # half the mass a "bird" label leaves over
    # RF covered the track 10 s (9 reports expected) and heard nothing: with 20 % of drones
    # RF-silent (the default prior), P(silent | drone) = 0.2 + 0.8 e^-9, P(silent | not a drone) = 1,
    # so R = P(drone | silent) at even odds = p0 / (1 + p0): weak evidence, neither 0 nor missing.
    p0 = 0.2 + 0.8 * np.exp(-9.0)
    assert ev.rf == pytest.approx(p0 / (1 + p0)) and "rf" not in ev.missing
    assert ev.counts["rf"] == (0, pytest.approx(9.0))
    # Without a stated share, RF silence is missing (the FHSS blind spot), as is acoustic silence.
    b_missing = EvidenceBuilder(site, dets, EvidenceConfig(silent_drone_share={}))
    ev_m = [b_missing.update(s) for s in snaps][-1]
    assert ev_m.rf is None and "FHSS" in ev_m.missing["rf"]
    with pytest.raises(ValueError, match="silent_drone_share"):
        EvidenceConfig(silent_drone_share={"rf": 1.5})


def test_silent_camera_is_missing_by_day_and_at_night_and_the_old_rule_read_it_as_zero():
    # 160 m out: a 0.35 m drone spans 1000 * 0.35 / 160 = 2.2 px >= 2 px, so the camera could resolve it.
    snaps, dets = _flight((0, 160, 14), (0, -1, 0), dets_per_step=[_rf(0.9)])
    b_night, b_day = EvidenceBuilder(_site(time_of_day_h=23.0), dets), EvidenceBuilder(_site(time_of_day_h=12.0), dets)
    night = [b_night.update(s) for s in snaps][-1]
    day = [b_day.update(s) for s in snaps][-1]
    assert night.visual is None and night.missing["visual"].startswith("night")
    # By day the camera expected 0.9 * 10 s / 1 s = 9 frames and saw nothing. A camera images birds
    # as well as drones (P(silent | drone) = P(silent | bird) = e^-9), so the likelihood ratio of its
    # silence between the two is 1: "no object there", not "not a drone" -> missing, not 0.
    assert day.visual is None and day.missing["visual"].startswith("camera silent")
    assert day.counts["visual"] == (0, pytest.approx(9.0))
    old = EvidenceBuilder(_site(time_of_day_h=12.0), dets, EvidenceConfig(silence_is_missing=("rf", "acoustic")))
    assert [old.update(s) for s in snaps][-1].visual == 0.0  # the rule before 2026-12-12
    # 1 km out the same camera cannot resolve a small drone: its silence is "not in coverage".
    snaps_far, _ = _flight((0, 1000, 100), (0, -10, 0))
    b_far = EvidenceBuilder(_site(time_of_day_h=12.0), dets)
    far = [b_far.update(s) for s in snaps_far][-1]
    assert far.visual is None and far.missing["visual"] == "not in coverage"


def test_a_silent_camera_is_renormalised_away_not_read_as_zero():
    # Two tracks on the same resolvable path, RF 0.9 on one, nothing on the other: the camera's
    # silence must not move either score (it is renormalised away), so T is Eq. 2 over R and C.
    from droneshield.fusion.score import PAPER_WEIGHTS, fuse

    snaps, dets = _flight((0, 160, 14), (0, -1, 0), dets_per_step=[_rf(0.9)])
    b = EvidenceBuilder(_site(), dets)
    ev = [b.update(s) for s in snaps][-1]
    assert ev.visual is None and ev.rf is not None and ev.context is not None
    w = PAPER_WEIGHTS.as_dict()
    expect = (w["rf"] * ev.rf + w["context"] * ev.context) / (w["rf"] + w["context"])
    assert fuse(ev.as_dict()).threat == pytest.approx(expect, abs=1e-12)


def test_context_rises_with_proximity_and_closing_speed():
    site = _site(time_of_day_h=None)
    far_leaving = context_score(np.array([0, 2000, 100.0]), np.array([0, 10, 0.0]), site, None)
    far_closing = context_score(np.array([0, 2000, 100.0]), np.array([0, -20, 0.0]), site, None)
    near_closing = context_score(np.array([0, 400, 100.0]), np.array([0, -20, 0.0]), site, None)
    inside = context_score(np.array([0, 50, 30.0]), np.array([0, -5, 0.0]), site, None)
    assert 0 <= far_leaving < far_closing < near_closing < inside <= 1
    # Leaving, d = |p - a| - r outside the radius, hour unknown: C = w_p exp(-d/300) / (w_p + w_a), no approach part.
    d = np.hypot(2000.0, 100.0) - 100.0
    assert far_leaving == pytest.approx(0.45 * np.exp(-d / 300.0) / 0.80, rel=1e-9)
    assert context_score(np.zeros(3), np.zeros(3), _site(time_of_day_h=None, assets=()), None) is None


def test_track_matched_to_adsb_aircraft_is_cooperative_with_zero_context():
    site = _site()
    adsb = lambda k, t, p: Detection(t + 0.3, "adsb", f"a{k}", position=(p[0] + 20, p[1] - 3 + 0.3 * -60, p[2]), icao24="abc123")
    snaps, _ = _flight((0, 3000, 600), (0, -60, 0), dets_per_step=[])
    _, reports = _flight((0, 3000, 600), (0, -60, 0), dets_per_step=[adsb])
    b = EvidenceBuilder(site, reports)
    ev = [b.update(s) for s in snaps][-1]
    assert ev.cooperative and ev.context == 0.0
    # A drone 1 km from the aircraft is not matched.
    snaps2, _ = _flight((1000, 3000, 100), (0, -60, 0))
    b2 = EvidenceBuilder(site, reports)
    ev2 = [b2.update(s) for s in snaps2][-1]
    assert not ev2.cooperative and ev2.context > 0


def test_assess_rows_say_what_was_renormalised_and_escalate_an_inbound_drone():
    site = _site()
    snaps, dets = _flight((0, 1200, 80), (0, -15, 0), n=75, dets_per_step=[_rf(0.95), _cam(0.9, "drone"), _ac(0.85)])
    rows = assess_tracks(site, snaps, dets)
    assert len(rows) == 75
    first, last = rows[0], rows[-1]
    assert last.evidence["acoustic"] is not None  # inside 300 m at the end
    assert first.extra["fusion"]["renormalised_over"] == ["rf", "visual", "context"]
    assert last.threat > first.threat
    assert last.alert == "CRITICAL"


def test_daylight_camera_detections_count_at_night_and_the_old_rule_dropped_them():
    snaps, dets = _flight((0, 1000, 100), (0, -10, 0), dets_per_step=[_cam(0.5, "drone")])
    night = {"environment": {"time_of_day": "night"}}
    # 1 km out a 0.35 m drone spans 0.35 px: no frame expected (e = 0), so h = 1 and V = q = 0.5.
    b = EvidenceBuilder(Site(_site().sensors, HQ, extra=night), dets)
    ev = [b.update(s) for s in snaps][-1]
    assert ev.visual == pytest.approx(0.5) and "visual" not in ev.missing
    b_old = EvidenceBuilder(Site(_site().sensors, HQ, extra=night), dets, EvidenceConfig(camera_at_night="missing"))
    ev_old = [b_old.update(s) for s in snaps][-1]
    assert ev_old.visual is None and ev_old.missing["visual"] == "night: daylight cameras are blind"
    thermal = tuple(replace(x, extra={"thermal": True}) if x.type == "camera" else x for x in _site().sensors)
    b2 = EvidenceBuilder(Site(thermal, HQ, extra=night), dets, EvidenceConfig(camera_at_night="missing"))
    ev2 = [b2.update(s) for s in snaps][-1]
    assert ev2.visual == pytest.approx(0.5) and "visual" not in ev2.missing
    with pytest.raises(ValueError, match="camera_at_night"):
        EvidenceConfig(camera_at_night="sometimes")


def test_night_frames_of_a_resolvable_track_give_label_likeness_times_hit_rate():
    # 160 m out (resolvable, 9 frames expected in the 10 s window), night: the camera sees every
    # third frame (k = 0, 3, 6, 9 -> 4 of 9 in the window): V = q * h = 0.6 * 4 / 9 for "drone"
    # labels; (1 - 0.6) / 2 * 4 / 9 for "bird" labels. Silent frames at night are not evidence.
    night = Site(_site().sensors, HQ, extra={"environment": {"time_of_day": "night"}})
    for cls, q in (("drone", 0.6), ("bird", 0.2)):
        cam = lambda k, t, p, cls=cls: (Detection(t, "cam", f"cam{k}", confidence=0.6, bbox=(630, 350, 650, 370), cls=cls)
                                        if k % 3 == 0 else None)
        snaps, dets = _flight((0, 160, 14), (0, -1, 0), dets_per_step=[cam])
        b = EvidenceBuilder(night, dets)
        ev = [b.update(s) for s in snaps][-1]
        assert ev.counts["visual"] == (4, pytest.approx(9.0))
        assert ev.visual == pytest.approx(q * 4 / 9)


def test_asset_entry_time_solves_the_straight_line_crossing_of_the_radius():
    site = _site()  # asset "hq" at the origin, radius 100 m
    tau, aid = asset_entry_time_s((0.0, 1000.0, 50.0), (0.0, -20.0, 0.0), site)
    assert aid == "hq" and tau == pytest.approx((1000.0 - 100.0) / 20.0)
    # Offset path: crosses the circle where x^2 + y^2 = 100^2 with x = 60 -> y = 80.
    tau, _ = asset_entry_time_s((60.0, 1000.0, 50.0), (0.0, -20.0, 0.0), site)
    assert tau == pytest.approx((1000.0 - 80.0) / 20.0)
    assert asset_entry_time_s((150.0, 1000.0, 50.0), (0.0, -20.0, 0.0), site)[0] == float("inf")  # misses
    assert asset_entry_time_s((0.0, 1000.0, 50.0), (0.0, 20.0, 0.0), site)[0] == float("inf")  # leaving
    assert asset_entry_time_s((10.0, 10.0, 50.0), (0.0, 20.0, 0.0), site)[0] == 0.0  # inside


# -- soft association (JPDA marginals) -------------------------------------------------------------

def _rf_site(p_detect=0.9):
    rf = Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=2.0, p_detect=p_detect, max_range_m=3000.0,
                scan_period_s=1.0)
    return Site(sensors=(rf,), assets=())


def _cov(sigma_pos_m):
    return tuple(tuple(float(i == j) * (sigma_pos_m**2 if i < 3 else 1.0) for j in range(6)) for i in range(6))


def _static(track, pos, t_s=(0.0,), dets=(), sigma_pos_m=5.0):
    return [TrackState(t, track, "confirmed", tuple(map(float, pos)), (0.0, 0.0, 0.0), _cov(sigma_pos_m),
                       tuple(dets) if k == len(t_s) - 1 else (), ()) for k, t in enumerate(t_s)]


def _bearing_deg(p):
    return float(np.degrees(np.arctan2(p[0], p[1])) % 360.0)


def test_a_bearing_two_tracks_explain_equally_is_shared_half_and_half():
    # A bird at 400 m and a drone at 1200 m on bearings 0.1 deg apart: a 2 deg RF bearing fits both.
    bird, drone = (0.0, 400.0, 50.0), (np.sin(np.radians(0.1)) * 1200.0, np.cos(np.radians(0.1)) * 1200.0, 80.0)
    det = Detection(1.0, "rf1", "b1", confidence=0.9, az_deg=0.05)
    tracks = _static(1, bird, (0.0, 1.0), ["b1"]) + _static(2, drone, (0.0, 1.0))
    beta = association_weights(_rf_site(), tracks, [det])
    # Residuals of 0.05 deg against S^(1/2) ~ 2 deg: the likelihoods differ by < 1 %, the clutter
    # term (1 false report / 2 pi rad vs a peak of 1 / (sqrt(2 pi) 2 deg) ~ 11 / rad) takes ~1.6 %.
    assert beta[("1", "b1")] == pytest.approx(0.5, abs=0.02)
    assert beta[("2", "b1")] == pytest.approx(0.5, abs=0.02)
    assert beta[("1", "b1")] + beta[("2", "b1")] <= 1.0


def test_a_bearing_one_track_explains_far_better_goes_almost_all_to_it():
    bird = (np.sin(np.radians(10.0)) * 400.0, np.cos(np.radians(10.0)) * 400.0, 50.0)  # 10 deg = 5 sigma off
    drone = (0.0, 1200.0, 80.0)
    det = Detection(1.0, "rf1", "b1", confidence=0.9, az_deg=0.0)
    tracks = _static(1, bird, (0.0, 1.0), ["b1"]) + _static(2, drone, (0.0, 1.0))
    beta = association_weights(_rf_site(), tracks, [det])
    # The bird's innovation is >= 5 sigma (its 5 m position sigma adds < 1 deg at 400 m): exp(-12.5) vs 1.
    assert beta[("1", "b1")] < 1e-3
    assert beta[("2", "b1")] == pytest.approx(1.0, abs=0.03)


def test_a_track_beyond_the_sensors_range_takes_no_share_of_its_bearing():
    # Same ray as the half-and-half case, but rf1 reaches 1000 m: the drone at 1200 m (5 m sigma)
    # cannot have produced the bearing (P_D(x) = Phi((1000 - 1200) / 5) ~ 0), so the bird keeps it.
    rf = Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=2.0, p_detect=0.9, max_range_m=1000.0, scan_period_s=1.0)
    site = Site(sensors=(rf,), assets=())
    bird, drone = (0.0, 400.0, 50.0), (np.sin(np.radians(0.1)) * 1200.0, np.cos(np.radians(0.1)) * 1200.0, 80.0)
    det = Detection(1.0, "rf1", "b1", confidence=0.9, az_deg=0.05)
    tracks = _static(1, bird, (0.0, 1.0), ["b1"]) + _static(2, drone, (0.0, 1.0))
    beta = association_weights(site, tracks, [det])
    assert beta.get(("2", "b1"), 0.0) < 1e-3
    assert beta[("1", "b1")] == pytest.approx(1.0, abs=0.03)
    # A 150 m sigma straddles the limit: P_D(x) = Phi(-200 / 150) = 0.091 scales track 2's
    # likelihood ratio r against the bird's (beta_2 = r / (1 + r) without the coverage term).
    vague = _static(1, bird, (0.0, 1.0), ["b1"]) + _static(2, drone, (0.0, 1.0), sigma_pos_m=150.0)
    b_off = association_weights(site, vague, [det], EvidenceConfig(association_coverage=False))[("2", "b1")]
    r = b_off / (1.0 - b_off)
    pd = float(norm.cdf(-200.0 / 150.0))
    b_on = association_weights(site, vague, [det])[("2", "b1")]
    assert b_on == pytest.approx(pd * r / (1.0 + pd * r), rel=0.1)
    # The old behaviour (no coverage term) shares it half and half.
    off = association_weights(site, tracks, [det], EvidenceConfig(association_coverage=False))
    assert off[("2", "b1")] == pytest.approx(0.5, abs=0.02)


def test_an_arrays_stated_reach_rules_out_a_track_beyond_it_and_sets_the_expected_count():
    # A bird at 200 m and a drone at 700 m on nearly one azimuth and elevation from an acoustic
    # array that reaches to 1,000 m: without a stated fall-off the report is shared (both within
    # range); with half P_D at 350 m (P_D at 700 m: 0.9 / (1 + e^10)) the drone cannot have made it.
    def site(**kw):
        return Site(sensors=(Sensor("ac1", "acoustic", (0.0, 0.0, 0.0), sigma_az_deg=3.0, sigma_el_deg=3.0,
                                    p_detect=0.9, max_range_m=1000.0, scan_period_s=1.0, **kw),), assets=())
    bird = (0.0, 200.0, 20.0)
    drone = (np.sin(np.radians(0.1)) * 700.0, np.cos(np.radians(0.1)) * 700.0, 70.0)
    det = Detection(1.0, "ac1", "a1", confidence=0.8, az_deg=0.05, el_deg=5.7)
    tracks = _static(1, bird, (0.0, 1.0), ["a1"]) + _static(2, drone, (0.0, 1.0))
    shared = association_weights(site(), tracks, [det])
    assert shared[("2", "a1")] > 0.2
    heard = association_weights(site(pd_half_range_m=350.0), tracks, [det])
    assert heard.get(("2", "a1"), 0.0) < 1e-3 and heard[("1", "a1")] == pytest.approx(1.0, abs=0.03)
    # the detections expected of a track there follow the stated law, not the default guess
    from droneshield.fusion.evidence import _detect_weight
    s = site(pd_half_range_m=350.0, pd_falloff_m=20.0).sensors[0]
    pts = np.array([[0.0, r, 0.0] for r in (100.0, 350.0, 500.0, 1200.0)])
    np.testing.assert_allclose(_detect_weight(s, pts, EvidenceConfig()),
                               [1.0 / (1.0 + np.exp(-12.5)), 0.5, 1.0 / (1.0 + np.exp(7.5)), 0.0], rtol=1e-9)


def test_duplicate_tracks_of_one_target_are_not_rivals():
    # Two tracks 2 m apart with 5 m sigmas are one target twice: each keeps the full marginal.
    det = Detection(1.0, "rf1", "b1", confidence=0.9, az_deg=0.0)
    tracks = _static(1, (0.0, 800.0, 60.0), (0.0, 1.0), ["b1"]) + _static(2, (2.0, 800.0, 60.0), (0.0, 1.0))
    beta = association_weights(_rf_site(), tracks, [det])
    assert beta[("1", "b1")] == pytest.approx(1.0, abs=0.03)
    assert beta[("2", "b1")] == pytest.approx(1.0, abs=0.03)
    off = association_weights(_rf_site(), tracks, [det], EvidenceConfig(association_duplicate_gate=0.0))
    assert off[("1", "b1")] == pytest.approx(0.5, abs=0.02)


def test_shared_bearings_halve_the_rf_evidence_of_a_track_on_a_drones_ray():
    # 10 s of one RF bearing a second, all given by the tracker to the bird track; the drone shares the ray.
    site = _rf_site(p_detect=1.0)
    ts = tuple(float(k) for k in range(11))
    bird, drone = (0.0, 400.0, 50.0), (0.0, 1200.0, 80.0)
    dets = [Detection(t, "rf1", f"b{k}", confidence=0.9, az_deg=0.0) for k, t in enumerate(ts)]
    tracks = [TrackState(t, 1, "confirmed", bird, (0.0, 0.0, 0.0), _cov(5.0), (f"b{k}",), ()) for k, t in enumerate(ts)]
    tracks += _static(2, drone, ts)
    hard = evidence_for_tracks(site, tracks, dets, EvidenceConfig(soft_association=()))
    soft = evidence_for_tracks(site, tracks, dets)
    last_bird = lambda evs: [e for e in evs if e.track == 1][-1]
    assert last_bird(hard).rf == pytest.approx(0.9)  # 11 received >= 10 expected
    # Soft: each bearing counts ~0.49 for the bird -> n ~ 5.4 of 10 expected, R ~ 0.9 * 0.54.
    n_soft = last_bird(soft).counts["rf"][0]
    assert n_soft == pytest.approx(11 * 0.49, abs=0.3)
    assert last_bird(soft).rf == pytest.approx(0.9 * n_soft / 10.0, rel=1e-3)  # counts are rounded to 1e-3
    # The drone track, given nothing by the tracker, collects the other half.
    assert [e for e in soft if e.track == 2][-1].rf == pytest.approx(last_bird(soft).rf, abs=0.03)


def test_a_deletion_record_stamped_before_a_later_snapshot_still_ends_the_track_last():
    # A tracker stamps a deletion with the track's last update; a coasted report of a later
    # scan can carry a later time. The track must not be forgotten and re-born in between
    # (a second "first" alert inside the dwell time).
    site = _site()
    snaps, dets = _flight((0, 1200, 80), (0, -15, 0), n=12, dets_per_step=[_rf(0.95)])
    last = snaps[-1]
    ended = [*snaps, replace(last, t=last.t - 1.5, status="deleted", detections=())]
    events = []
    rows = assess_tracks(site, ended, dets, events=events)
    assert len(rows) == 12
    assert sum(e.previous is None for e in events) <= 1
    # ... and a track that really ends early (deleted, then no snapshot) stops being assessed.
    early = [*snaps[:5], replace(snaps[4], status="deleted", detections=())]
    assert len(assess_tracks(site, early, dets)) == 5
