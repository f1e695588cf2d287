"""Bearings on radar-located tracks are associated by their origin probabilities (config.located_bearings).

Frame: ENU metres about the site origin; the radar at the origin, direction finders
a few hundred metres away (tests/_tracking_helpers.py).
"""
import numpy as np
import pytest
from _tracking_helpers import by_time, observe, passive_site, radar, rf, simulate
from droneshield.core.types import Detection, Sensor, Site
from droneshield.tracking import Tracker


def _two_located_tracks(**config):
    # Two drones 12 m apart (across the RF sensor's line of sight), hovering 500 m from an
    # RF direction finder whose 2 deg sigma is 17 m there; the radar locates both.
    site = Site(sensors=(radar(pd=1.0), rf("rf1", (400.0, -500.0, 2.0), sigma=2.0, pd=1.0)))
    targets = [((400.0, 0.0, 100.0), (0.0, 0.0, 0.0)), ((412.0, 0.0, 100.0), (0.0, 0.0, 0.0))]
    dets = [d for d in simulate(site, targets, 6.0, offsets=[0.0, 0.5], seed=4) if d.sensor == "r1"]
    tracker = Tracker(site, motion="cv", **config)
    for batch in by_time(dets):
        tracker.process(batch)
    return site, tracker


def _positions(tracker, t):
    # every track's position predicted to t (s), in track order
    return np.array([s.position for s in sorted(tracker.tracks("confirmed", t_s=t), key=lambda s: s.track)])


def _bearing_between(site, t):
    # One RF report from the midpoint of the two drones, without noise.
    fields = observe(site.sensors[1], np.array([406.0, 0.0, 100.0]), np.zeros(3), t, np.random.default_rng(0), noise=False)
    return [Detection(t=t, sensor="rf1", id="b", **fields)]


def test_an_ambiguous_bearing_updates_both_located_tracks_by_its_origin_probabilities():
    site, tracker = _two_located_tracks()
    assert len(tracker.tracks("confirmed")) == 2
    before = _positions(tracker, 6.2)
    tracker.process(_bearing_between(site, 6.2))
    moved = np.linalg.norm(_positions(tracker, 6.2) - before, axis=1)
    # both tracks take a share of the report: each moves, neither by a full update
    assert np.all(moved > 0.05), moved
    # the hard assignment (the configured GNN) gives it to one track only
    site, hard = _two_located_tracks(located_bearings=None)
    before = _positions(hard, 6.2)
    hard.process(_bearing_between(site, 6.2))
    moved_hard = np.linalg.norm(_positions(hard, 6.2) - before, axis=1)
    assert np.sum(moved_hard > 1e-9) == 1
    # the share of each is less than the one full update the GNN gave
    assert np.max(moved) < np.max(moved_hard)


def test_passive_only_tracks_keep_the_configured_associator():
    # No sensor measures range: no track is located, and the result is exactly the
    # configured associator's with or without the rule.
    site = passive_site()
    targets = [((700.0, 500.0, 80.0), (5.0, 0.0, 0.0)), ((730.0, 520.0, 80.0), (5.0, 0.0, 0.0))]
    dets = simulate(site, targets, 15.0, period_s=0.5, seed=2)
    runs = []
    for cfg in ({}, {"located_bearings": None}):
        tracker = Tracker(site, **cfg)
        out = []
        for batch in by_time(dets):
            out.extend(tracker.process(batch))
        runs.append([(s.track, s.t, s.position) for s in out])
    assert len(runs[0]) > 0
    assert runs[0] == runs[1]


def _formation_rmse(seed, **config):
    # Three drones abreast 15 m apart at 10 m/s, 450-650 m from two RF direction finders
    # (2 deg) and a 1 Hz radar (1 deg, 5 m; 12 m across at 700 m): the bearings of
    # neighbours sit inside each other's gates.
    rad = Site(sensors=(Sensor("r1", "radar", (0.0, -400.0, 8.0), sigma_az_deg=1.0, sigma_el_deg=1.0,
                               sigma_range_m=5.0, p_detect=0.9, max_range_m=3000.0),))
    dfs = Site(sensors=(rf("rf1", (-300.0, -300.0, 2.0), sigma=2.0, pd=0.9),
                        rf("rf2", (300.0, -300.0, 2.0), sigma=2.0, pd=0.9)))
    site = Site(sensors=rad.sensors + dfs.sensors)
    v = np.array([10.0, 0.0, 0.0])
    p0 = [np.array([-150.0, 350.0 + 15.0 * k, 90.0]) for k in range(3)]
    targets = [(p, v) for p in p0]
    dets = sorted(simulate(rad, targets, 30.0, period_s=1.0, seed=seed)
                  + simulate(dfs, targets, 30.0, period_s=0.5, seed=seed + 100), key=lambda d: (d.t, d.sensor))
    tracker = Tracker(site, **config)
    err = []
    for batch in by_time(dets):
        for s in tracker.process(batch):
            if s.t < 10.0 or s.status != "confirmed":
                continue
            truth = np.array([p + v * s.t for p in p0])
            err.append(np.min(np.linalg.norm(truth - np.array(s.position), axis=1)))
    return float(np.sqrt(np.mean(np.square(err))))


def test_a_formation_is_located_better_with_bearings_shared_by_origin_probability():
    soft = [_formation_rmse(sd) for sd in (1, 2, 3)]
    hard = [_formation_rmse(sd, located_bearings=None) for sd in (1, 2, 3)]
    assert np.mean(soft) < np.mean(hard), (soft, hard)


def test_located_bearing_config_is_validated():
    site = Site(sensors=(radar(),))
    with pytest.raises(ValueError, match="soft_association"):
        Tracker(site, soft_association="rf")
    with pytest.raises(ValueError, match="soft_association"):
        Tracker(site, soft_association=["sonar"])
    with pytest.raises(ValueError):
        Tracker(site, located_bearings="no-such-associator")
    assert Tracker(site, soft_association=[]).config.soft_association == ()


def _young_pair_and_bearing(spacing_m=30.0, **config):
    # Two drones `spacing_m` apart (north-south), 600 m north of the radar, flying east at
    # 10 m/s; the radar reports both once (t = 0), then an RF direction finder 500 m east of
    # the radar reports the first one's bearing at t = 0.5 s, the radar both again at t = 1 s,
    # and the direction finder the first one again at t = 1.5 s.
    site = Site(sensors=(radar(pd=0.9), rf("rf1", (500.0, 0.0, 2.0), sigma=2.0, pd=0.9)))
    p0 = [np.array([0.0, 600.0, 100.0]), np.array([0.0, 600.0 + spacing_m, 100.0])]
    v = np.array([10.0, 0.0, 0.0])
    rng = np.random.default_rng(3)

    def report(sensor, t, ident, which=(0,)):
        return [Detection(t=t, sensor=sensor.id, id=f"{ident}{k}", **observe(sensor, p0[k] + v * t, v, t, rng, noise=False))
                for k in which]

    tracker = Tracker(site, motion="cv", **config)
    tracker.process(report(site.sensors[0], 0.0, "r0", (0, 1)))
    return site, tracker, report


def _first(tracker, t):
    # the track nearest the first drone's path, predicted to t (s)
    return min(tracker.tracks("all", t_s=t), key=lambda s: abs(s.position[1] - 600.0))


def test_a_located_track_in_a_formation_with_the_prior_velocity_waits_for_the_radar():
    site, tracker, report = _young_pair_and_bearing()
    young = _first(tracker, 0.5)
    tracker.process(report(site.sensors[1], 0.5, "b0"))
    after = _first(tracker, 0.5)
    # not moved by the bearing, and the bearing was claimed: it started no track
    np.testing.assert_allclose(after.position, young.position, atol=1e-9)
    np.testing.assert_allclose(after.covariance, young.covariance, atol=1e-9)
    assert tracker.n_tracks == 2 and tracker.stats["tracks_started"] == 2
    # the radar's second reports give the velocities; the next bearing then updates the track
    tracker.process(report(site.sensors[0], 1.0, "r1", (0, 1)))
    located = _first(tracker, 1.5)
    tracker.process(report(site.sensors[1], 1.5, "b1"))
    assert _first(tracker, 1.5).covariance[0][0] < located.covariance[0][0]


def test_a_lone_young_track_and_one_without_the_wait_take_the_first_bearing():
    # 2 km between the drones: no neighbour within the cohort links' reach
    for spacing, config in ((2000.0, {}), (30.0, {"bearings_wait_for_velocity": False})):
        site, tracker, report = _young_pair_and_bearing(spacing, **config)
        young = _first(tracker, 0.5)
        tracker.process(report(site.sensors[1], 0.5, "b0"))
        assert _first(tracker, 0.5).covariance[0][0] < young.covariance[0][0], spacing


def test_bearing_wait_config_is_validated():
    with pytest.raises(ValueError, match="bearings_wait_for_velocity"):
        Tracker(Site(sensors=(radar(),)), bearings_wait_for_velocity="yes")


def _passive_crossing(**config):
    # Two drones whose tracks only bearings locate (three direction finders, no radar)
    # fly past each other 25 m apart; the stream's snapshots (id, time, position, covariance).
    site = passive_site()
    targets = [((300.0, 700.0, 80.0), (6.0, 0.0, 0.0)), ((480.0, 725.0, 80.0), (-6.0, 0.0, 0.0))]
    dets = simulate(site, targets, 30.0, period_s=0.5, seed=7)
    tracker = Tracker(site, **config)
    out = []
    for batch in by_time(dets):
        out += tracker.process(batch)
    return [(s.track, s.t, tuple(s.position), np.asarray(s.covariance).round(9).tobytes()) for s in out]


def test_passive_bearings_route_passive_only_tracks_through_their_own_associator():
    # On a site without range-measuring sensors every track is passive-only, so
    # passive_bearings is the associator of every direction finder's report: the stream is
    # the one the same associator gives as the site's configured associator.
    # (the default passive_bearings is JPDA)
    own = _passive_crossing()
    configured = _passive_crossing(associator="jpda")
    assert own and own == configured
    # and it is not the hard assignment's stream: the soft association changes the updates
    hard = _passive_crossing(passive_bearings=None)
    assert own != hard
    # with no passive sensor type in passive_soft_association it is the configured one again
    assert _passive_crossing(passive_soft_association=[]) == hard


def test_passive_bearing_config_is_validated():
    site = Site(sensors=(radar(),))
    with pytest.raises(ValueError, match="passive_soft_association"):
        Tracker(site, passive_soft_association="rf")
    with pytest.raises(ValueError, match="passive_soft_association"):
        Tracker(site, passive_soft_association=["sonar"])
    with pytest.raises(ValueError):
        Tracker(site, passive_bearings="no-such-associator")
    assert Tracker(site).config.passive_bearings == "jpda"
    assert Tracker(site, passive_bearings=None).config.passive_bearings is None


def test_a_bearing_a_waiting_located_track_claims_is_not_offered_to_a_passive_only_track():
    # The young located pair of the test above, and a passive-only track (no radar hit) on
    # the first drone's line of sight, which gates the direction finder's bearing at 0.5 s.
    # The waiting located track claims the bearing (it is not updated by it): the bearing is
    # then no passive-only track's either, as it would be no new track's.
    from droneshield.tracking.initiation import NewTrack

    site, tracker, report = _young_pair_and_bearing()
    x = np.array([0.0, 600.0, 100.0, 10.0, 0.0, 0.0])
    P = np.diag([25.0**2, 25.0**2, 30.0**2, 3.0**2, 3.0**2, 1.0])
    pid = tracker._next_id
    tracker._add_tracks([NewTrack(0.0, x, P, ())])
    before = {s.track: s for s in tracker.tracks("all", t_s=0.5)}
    assert pid in before
    tracker.process(report(site.sensors[1], 0.5, "b0"))
    after = {s.track: s for s in tracker.tracks("all", t_s=0.5)}
    assert pid in after
    np.testing.assert_allclose(after[pid].covariance, before[pid].covariance, atol=1e-9)
    # (and, as above, the located track it was claimed by is not moved either)
    young = _first(tracker, 0.5)
    assert young.track != pid


def test_a_bearing_a_soft_association_gives_tracks_less_than_half_of_may_start_a_track():
    # Under JPDA (passive_bearings, default) a gated report is the track's with its
    # origin probability; one that the tracks more likely hold than not (weights summing
    # to 1/2 or more) starts no track, one they hold less of is offered to the initiator
    # like a report no track took (under GNN, one no track won). In 50 false alarms per
    # scan a bearing 8 deg off the track's (3.0 sigma of the innovation) is the track's
    # with probability 0.17; on its predicted bearing, 0.95.
    import dataclasses

    from droneshield.tracking.initiation import NewTrack

    site = Site(sensors=(dataclasses.replace(rf("a", (0.0, 0.0, 2.0)), clutter_per_scan=50.0),
                         rf("b", (1500.0, 0.0, 2.0))))
    P = np.diag([30.0**2, 30.0**2, 20.0**2, 2.0**2, 2.0**2, 1.0**2])
    offered = []
    for offset_deg in (0.0, 8.0):
        tracker = Tracker(site)
        first = Detection(t=0.0, sensor="a", id="a0", az_deg=45.0)
        tracker._add_tracks([NewTrack(0.0, np.array([500.0, 500.0, 60.0, 0.0, 0.0, 0.0]), P.copy(), (first,))])
        seen = []
        propose = tracker.initiator.propose
        tracker.initiator.propose = lambda t, free, **kw: (seen.extend(d.id for d in free), propose(t, free, **kw))[1]
        tracker.process([Detection(t=0.5, sensor="a", id="a1", az_deg=45.0 + offset_deg)])
        offered.append(("a1" in seen, tracker._cols["llr"][0]))  # (its score: a hit gains, a miss loses)
    (near_offered, near_llr), (far_offered, far_llr) = offered
    assert not near_offered and near_llr > far_llr  # the track took it
    assert far_offered  # the track held it with less than half its weight: not a hit either
