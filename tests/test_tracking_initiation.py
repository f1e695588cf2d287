"""Track initiation: triangulation, ghost rejection, range-parameterised and single-point starts."""
import numpy as np
import pytest
from _tracking_helpers import acoustic, by_time, observe, radar, rf, simulate
from droneshield.core.types import Detection, Site
from droneshield.tracking import Tracker
from droneshield.tracking.initiation import AutoInitiator, _pair_chi2_within_ranges, single_point, triangulate
from scipy.stats import chi2


def test_triangulation_of_known_point_from_three_bearings_is_within_its_covariance():
    # Three az/el sensors see a static point; over many noisy draws the position NEES
    # must average 3 (its 99% interval for the mean of 300 chi2(3) draws).
    site = Site(sensors=(rf("a", (0, 0, 0), el=True), rf("b", (1000, 0, 0), el=True), rf("c", (400, 900, 0), el=True)))
    truth = np.array([450.0, 350.0, 120.0])
    rng = np.random.default_rng(3)
    nees = []
    for k in range(300):
        dets = [Detection(t=0.0, sensor=s.id, id=f"{s.id}{k}", **observe(s, truth, np.zeros(3), 0.0, rng)) for s in site.sensors]
        x, P, _, dof = triangulate(site, dets, 0.0, x0=np.concatenate([truth + 30.0, np.zeros(3)]))
        e = x[:3] - truth
        nees.append(e @ np.linalg.solve(P[:3, :3], e))
        assert dof == 3
    n = len(nees)
    lo, hi = chi2.ppf(0.005, 3 * n) / n, chi2.ppf(0.995, 3 * n) / n
    assert lo <= np.mean(nees) <= hi


def test_ghost_intersections_are_rejected_with_three_sensors():
    # Two targets, three azimuth-only sensors: 2 sensors' lines cross in 4 points
    # (2 real, 2 ghosts); only the real ones are confirmed by the third sensor.
    site = Site(sensors=(rf("a", (0, 0, 0), sigma=0.5), rf("b", (1200, 0, 0), sigma=0.5), rf("c", (600, 1100, 0), sigma=0.5)))
    targets = [np.array([400.0, 500.0, 60.0]), np.array([800.0, 450.0, 60.0])]
    rng = np.random.default_rng(0)
    init = AutoInitiator(site, {s.id: 1e-3 for s in site.sensors})
    born = []
    for s in site.sensors:
        dets = [Detection(t=0.0, sensor=s.id, id=f"{s.id}{j}", **observe(s, p, np.zeros(3), 0.0, rng)) for j, p in enumerate(targets)]
        born += init.propose(0.0, dets)
    assert len(born) == 2
    for p in targets:
        d = min(np.linalg.norm(b.x[:2] - p[:2]) for b in born)
        P2 = min(born, key=lambda b: np.linalg.norm(b.x[:2] - p[:2])).P[:2, :2]
        e = min((b.x[:2] - p[:2] for b in born), key=np.linalg.norm)
        assert e @ np.linalg.solve(P2, e) <= chi2.ppf(0.999, 2), d
    assert all(len(b.sensors) == 3 for b in born)


def test_range_parameterised_init_converges_when_second_sensor_sees_it():
    # Only sensor "a" sees the drone for 8 s (range unobservable: a group of hypotheses
    # along the ray), then "b" sees it too: the surviving hypotheses converge on the truth.
    # Two of them converge onto the same point, where each bearing has the same likelihood
    # under both, so their score gap stays near rp_prune_llr (8) and whether it crosses it
    # by the run's end is the noise draw's (it does at 25 s with a 15 deg/s, isotropic
    # manoeuvre mode set, and with neither set at 30 s: docs/tracker.md, "Measured
    # performance"); with converged members merged (by overlap, the default, or dropped
    # by rp_merge_probability) one confirmed track at the truth remains.
    a, b = rf("a", (0, 0, 0), sigma=0.5, el=True, pd=1.0), rf("b", (1000, -200, 0), sigma=0.5, el=True, pd=1.0)
    site = Site(sensors=(a, b))
    target = [((600.0, 700.0, 80.0), (-3.0, 1.0, 0.0))]
    dets = simulate(site, target, 25.0, seed=1, start={"b": 8.0})

    def at_truth(s):
        truth = np.array(target[0][0]) + np.array(target[0][1]) * s.t
        e = np.asarray(s.position) - truth
        return e @ np.linalg.solve(s.covariance_array[:3, :3], e) <= chi2.ppf(0.999, 3)

    # (rp_merge_located, default on, merges members both sensors have hit once the merged
    # posterior is located, however little they overlap)
    off = {"rp_merge_overlap": 0.0, "rp_merge_located": False}
    for init, merge in ((off, False), ({}, True), ({"rp_merge_overlap": 0.0}, True),
                        ({**off, "rp_merge_probability": 0.99}, True)):
        tracker = Tracker(site, init=init)
        mid = None
        for batch in by_time(dets):
            tracker.process(batch)
            if mid is None and batch[0].t > 7.0:
                mid = tracker.n_tracks
        assert tracker.stats["tracks_started"] >= 2  # a group of several hypotheses started
        assert mid >= 2
        left = tracker.tracks("all")
        assert 1 <= len(left) <= 2 and all(at_truth(s) for s in left), merge
        if merge:
            conf = tracker.tracks("confirmed")
            assert len(conf) == 1 and at_truth(conf[0])


def test_single_point_radar_start_covers_the_truth():
    sensor = radar(pd=1.0)
    truth = np.array([-700.0, 1200.0, 150.0])
    rng = np.random.default_rng(5)
    nees = []
    for k in range(400):
        det = Detection(t=0.0, sensor="r1", id=k, **observe(sensor, truth, np.zeros(3), 0.0, rng))
        x, P = single_point(sensor, det, 20.0)
        e = x[:3] - truth
        nees.append(e @ np.linalg.solve(P[:3, :3], e))
        assert np.all(np.linalg.eigvalsh(P) > 0)
    n = len(nees)
    # Linearised polar-to-ENU covariance: the mean NEES lies in the chi-square 99% interval.
    assert chi2.ppf(0.005, 3 * n) / n <= np.mean(nees) <= chi2.ppf(0.995, 3 * n) / n


def test_acoustic_bearings_are_triangulated_at_emission_time():
    # A fast drone (40 m/s) 700-900 m from two acoustic arrays and an az/el RF sensor:
    # sound takes ~2.5 s, the drone moves ~100 m meanwhile. The emission-time
    # model puts the estimate at the reception-time position, inside its covariance.
    from _tracking_helpers import acoustic

    site = Site(sensors=(acoustic("ac1", (0, 0, 0), sigma=0.5), acoustic("ac2", (1400, 0, 0), sigma=0.5), rf("rf", (700, -600, 0), sigma=0.5, el=True)))
    p, v = np.array([600.0, 700.0, 100.0]), np.array([40.0, 0.0, 0.0])
    rng = np.random.default_rng(2)
    dets = [Detection(t=0.0, sensor=s.id, id=s.id, **observe(s, p, v, 0.0, rng, noise=False)) for s in site.sensors]
    x, P, _, _ = triangulate(site, dets, 0.0, x0=np.concatenate([p + 50.0, v]), velocity_sigma_mps=1.0, velocity_prior_mps=v)
    e = x[:3] - p
    assert e @ np.linalg.solve(P[:3, :3], e) <= chi2.ppf(0.999, 3)
    assert np.linalg.norm(e) < 5.0  # noise-free: only the linearisation error is left
    # Treating the same bearings as instantaneous (no delay) misplaces the drone by tens of metres.
    flat = Site(sensors=tuple(rf(s.id, s.position, sigma=0.5, el=True) for s in site.sensors))
    inst = [Detection(t=0.0, sensor=d.sensor, id=d.id, az_deg=d.az_deg, el_deg=d.el_deg) for d in dets]
    x_nodelay, _, _, _ = triangulate(flat, inst, 0.0, x0=np.concatenate([p + 50.0, v]), velocity_sigma_mps=1.0, velocity_prior_mps=v)
    assert np.linalg.norm(x_nodelay[:3] - p) > 30.0


def test_radar_start_has_a_drones_vertical_velocity_prior():
    # Drones climb and descend at a few m/s (a 12 m/s terminal dive is 2.4 sigma), far
    # less than they fly horizontally: a single-point start gets sigma 20 m/s per
    # horizontal axis and 5 m/s vertically (init.velocity_sigma_vertical_mps).
    site = Site(sensors=(radar(pd=1.0),))
    p0, v = np.array([300.0, 200.0, 60.0]), np.array([4.0, -3.0, 0.0])
    rng = np.random.default_rng(0)
    dets = [Detection(t=float(t), sensor="r1", id=f"d{t}", **observe(site.sensors[0], p0 + v * t, v, float(t), rng, noise=False))
            for t in (0, 1)]
    scores = {}
    for sv in (5.0, 20.0):
        tracker = Tracker(site, init={"velocity_sigma_vertical_mps": sv})
        tracker.process(dets[:1])
        (new,) = tracker.tracks("tentative")
        np.testing.assert_allclose(np.diag(new.covariance_array)[3:], [400.0, 400.0, sv**2], rtol=1e-9)
        tracker.process(dets[1:])
        (trk,) = tracker.tracks("all")
        scores[sv] = trk.extra["score"]
    # A level flight's second report: the same innovation in elevation (zero, noise-free)
    # under a narrower predicted elevation spread is more likely, so the score is higher.
    assert scores[5.0] > scores[20.0]


def test_a_triangulated_start_has_a_drones_vertical_velocity_prior():
    # Simultaneous azimuths of three sensors carry no velocity information and none on
    # height: the triangulated start's velocity covariance is its prior, 20 m/s per
    # horizontal axis and init.velocity_sigma_vertical_mps vertically (one vertical-speed
    # prior for every kind of start), and its vertical rows are uncorrelated with the rest.
    site = Site(sensors=(rf("a", (0, 0, 0)), rf("b", (1000, 0, 0)), rf("c", (400, 900, 0))))
    truth = np.array([450.0, 350.0, 60.0])
    rng = np.random.default_rng(0)
    dets = [Detection(t=0.0, sensor=s.id, id=s.id, **observe(s, truth, np.zeros(3), 0.0, rng)) for s in site.sensors]
    for sv in (5.0, 20.0):
        _, P, _, _ = triangulate(site, dets, 0.0, x0=np.concatenate([truth + 30.0, np.zeros(3)]),
                                 height_prior=(60.0, 150.0), velocity_sigma_vertical_mps=sv)
        np.testing.assert_allclose(np.diag(P)[3:], [400.0, 400.0, sv**2], rtol=1e-9)
        np.testing.assert_allclose(P[5, :5], 0.0, atol=1e-9)
        np.testing.assert_allclose(P[2, 2], 150.0**2, rtol=1e-9)


def test_three_azimuths_with_a_height_prior_leave_one_degree_of_freedom():
    # Azimuths do not depend on height: three of them fix 2 horizontal coordinates and
    # the height comes from its prior, so the tuple's chi-square has 3 + 3 + 1 - 6 = 1 dof
    # (velocity and height priors counted as pseudo-measurements). Exact bearings of a
    # point at the prior height with zero velocity leave zero cost.
    site = Site(sensors=(rf("a", (0, 0, 0)), rf("b", (1000, 0, 0)), rf("c", (400, 900, 0))))
    truth = np.array([450.0, 350.0, 60.0])
    rng = np.random.default_rng(0)
    dets = [Detection(t=0.0, sensor=s.id, id=s.id, **observe(s, truth, np.zeros(3), 0.0, rng, noise=False))
            for s in site.sensors]
    x, P, cost, dof = triangulate(site, dets, 0.0, x0=np.concatenate([truth + 30.0, np.zeros(3)]),
                                  height_prior=(60.0, 150.0))
    assert dof == 1
    assert cost < 1e-6
    assert np.linalg.norm(x[:3] - truth) < 1e-3


def _far_pair_and_third(offset_sigmas: float):
    # Two sensors 600 m apart see a point 2 km north (their lines cross at 17 degrees: the
    # intersection is ~7x longer along the range, north, than across it); a third sensor
    # between them and the point looks along that long axis, with its azimuth displaced
    # by `offset_sigmas` of its sigma.
    site = Site(sensors=(rf("a", (0, 0, 3), sigma=1.5), rf("b", (600, 0, 3), sigma=1.5), rf("c", (300, 800, 3), sigma=1.5)))
    truth = np.array([300.0, 2000.0, 60.0])
    rng = np.random.default_rng(0)
    dets = []
    for s in site.sensors:
        f = observe(s, truth, np.zeros(3), 0.0, rng, noise=False)
        if s.id == "c":
            f["az_deg"] += offset_sigmas * s.sigma_az_deg
        dets.append(Detection(t=0.0, sensor=s.id, id=s.id, **f))
    return site, dets


def test_a_third_azimuth_is_tested_against_the_intersection_spread_across_its_own_line():
    # The candidate test uses the pair intersection's covariance projected on the third
    # sensor's azimuth gradient. Here the intersection's long axis lies along the third
    # sensor's line of sight, so it hardly widens that sensor's azimuth test: a 6-sigma
    # azimuth error (the 99.9 % gate is 3.29 sigma plus the small projected spread) is
    # refused as a candidate. The isotropic allowance (the intersection's worst-axis
    # sigma, ~270 m, as extra angle at 1.2 km) lets it through to the Gauss-Newton
    # refinement, whose chi-square (1 dof for three azimuths) then rejects it. An exact
    # third azimuth starts the track.
    for projected, offset, tracks, refused_after_refinement in (
            (True, 6.0, 0, 0), (False, 6.0, 0, 1), (True, 0.0, 1, 0)):
        site, dets = _far_pair_and_third(offset)
        init = AutoInitiator(site, {s.id: 1e-3 for s in site.sensors}, projected_consistency=projected)
        born = []
        for d in dets:
            born += init.propose(0.0, [d])
        assert len([b for b in born if b.group < 0]) == tracks, (projected, offset)
        assert init.stats["rejected_tuples"] == refused_after_refinement, (projected, offset)


def test_a_tuple_whose_point_lies_beyond_a_members_range_is_rejected():
    # An acoustic array reaches 1000 m: its bearing cannot be of a target 1.9 km away,
    # whatever the chi-square of the tuple says.
    site = Site(sensors=(rf("a", (0, 0, 3)), rf("b", (600, 0, 3)), rf("c", (300, 520, 3))))
    init = AutoInitiator(site, {s.id: 1e-3 for s in site.sensors})
    x = np.array([1900.0, -450.0, 60.0, 0, 0, 0])
    P = np.diag([50.0**2, 50.0**2, 150.0**2, 400, 400, 400])
    assert init._within_reach(x, P, np.array([0, 1, 2]))
    near = Site(sensors=(rf("a", (0, 0, 3)), rf("b", (600, 0, 3)), rf("c", (300, 520, 3), max_range_m=1000.0)))
    init = AutoInitiator(near, {s.id: 1e-3 for s in near.sensors})
    assert not init._within_reach(x, P, np.array([0, 1, 2]))


def test_the_s_d_assignment_prefers_three_real_tuples_to_one_ghost_that_blocks_them():
    # Candidate 0 (score 30) takes one bearing of each of candidates 1-3 (score 20 each):
    # greedy by score would start it alone (total 30); the exact set packing starts the
    # three disjoint tuples (total 60) and tries the blocking one last.
    member = np.full((4, 9), -1)
    member[0, [0, 1, 2]] = [0, 1, 2]
    member[1, [0, 3, 4]] = [0, 3, 4]
    member[2, [1, 5, 6]] = [1, 5, 6]
    member[3, [2, 7, 8]] = [2, 7, 8]
    llr = np.array([30.0, 20.0, 20.0, 20.0])
    order = np.argsort(-llr, kind="stable")
    assert AutoInitiator._sd_order(order, member, llr, max_exact=30).tolist() == [1, 2, 3, 0]
    # Above max_exact the group keeps the greedy order.
    assert AutoInitiator._sd_order(order, member, llr, max_exact=3).tolist() == [0, 1, 2, 3]


def test_a_tuple_whose_height_one_false_elevation_set_is_not_born():
    # Two azimuth-only direction finders and an acoustic array. The array's report lies on
    # the target's azimuth (so it joins the pair's intersection), but at the elevation of a
    # point 1.1 km up: a false alarm. The height it sets is outside the birth density
    # (height_prior_m 60 +- height_sigma_m 150), and no track starts from it; the array's
    # report of the target itself (its true elevation) starts one at the target.
    site = Site(sensors=(rf("a", (0.0, 0.0, 2.0)), rf("b", (1500.0, 0.0, 2.0)), acoustic("c", (700.0, 300.0, 2.0))))
    target = np.array([400.0, 1200.0, 60.0])

    def az_el(sid, p):
        d = p - np.asarray(site.sensor(sid).position, float)
        return float(np.degrees(np.arctan2(d[0], d[1])) % 360.0), float(np.degrees(np.arctan2(d[2], np.hypot(d[0], d[1]))))

    def born_with(el_point):
        init = AutoInitiator(site, {s.id: 1e-3 for s in site.sensors})
        dets = [Detection(t=0.0, sensor=sid, id=sid, az_deg=az_el(sid, target)[0]) for sid in ("a", "b")]
        az_c, el_c = az_el("c", el_point)
        dets.append(Detection(t=0.0, sensor="c", id="c", az_deg=az_c, el_deg=el_c))
        return init.propose(0.0, dets), init.stats

    born, stats = born_with(target + np.array([0.0, 0.0, 1040.0]))
    assert born == [] and stats["implausible_height"] >= 1
    born, stats = born_with(target)
    assert len(born) == 1 and stats["implausible_height"] == 0
    assert np.linalg.norm(born[0].x[:3] - target) < 1.0


def test_a_target_just_inside_a_sensors_range_whose_intersection_falls_beyond_it_is_born():
    # a and b lie nearly on the extension of each other's line of sight to the target (their
    # pair crosses at < 2 deg and is not used); c sees it 2,450 m away, inside its 2,500 m
    # range, at a 20 deg crossing with a's and b's lines. a's and b's bearings 1.5 sigma off
    # put both intersections with c's line beyond c's range: the pair is kept within the range
    # plus 3.3 sigmas of the intersection along the lines, and the target is born.
    T = np.array([2300.0, 100.0, 60.0])
    u = (T[:2]) / np.linalg.norm(T[:2])
    phi = np.arctan2(u[1], u[0]) + np.radians(20.0)
    c_pos = (T[0] - 2450.0 * np.cos(phi), T[1] - 2450.0 * np.sin(phi), 3.0)
    b_pos = (300.0 * u[0], 300.0 * u[1] + 5.0, 3.0)
    site = Site(sensors=(rf("a", (0.0, 0.0, 3.0), max_range_m=3000.0), rf("b", b_pos, max_range_m=3000.0),
                         rf("c", c_pos, max_range_m=2500.0)))

    def az(sid):
        d = T - np.asarray(site.sensor(sid).position, float)
        return float(np.degrees(np.arctan2(d[0], d[1])) % 360.0)

    off = {"a": -1.5, "b": -1.5, "c": 0.0}
    dets = [Detection(t=0.0, sensor=s, id=s, az_deg=az(s) + off[s]) for s in ("a", "b", "c")]

    def range_from_c_of_intersection(sid):
        s0, s1 = np.asarray(site.sensor(sid).position)[:2], np.asarray(c_pos)[:2]
        a0, a1 = np.radians(az(sid) + off[sid]), np.radians(az("c"))
        d0, d1 = np.array([np.sin(a0), np.cos(a0)]), np.array([np.sin(a1), np.cos(a1)])
        r = np.linalg.solve(np.column_stack([d0, -d1]), s1 - s0)
        return r[1]

    # the premise: both usable pairs intersect beyond c's range
    assert range_from_c_of_intersection("a") > 2500.0 and range_from_c_of_intersection("b") > 2500.0
    init = AutoInitiator(site, {s.id: 1e-3 for s in site.sensors})
    born = init.propose(0.0, dets)
    assert len(born) == 1 and len(born[0].sensors) == 3
    e = born[0].x[:2] - T[:2]
    assert e @ np.linalg.solve(born[0].P[:2, :2], e) <= chi2.ppf(0.999, 2)


def test_nearly_parallel_azimuths_of_two_targets_do_not_pair_beyond_both_ranges():
    # rf1 at the origin sees a drone at (93, 395) on 13 deg; rf2, 600 m east, sees another 48 m
    # north of it on 10.6 deg. The two lines are 2.4 deg apart and meet 14 km out, far beyond
    # both 2.5 km ranges, with an along-line sigma of kilometres; inside the ranges they are
    # 450-590 m apart, against line sigmas of at most 65 m. The pair starts nothing, and with a
    # third sensor's bearings of both drones each starts at its own drone.
    site = Site(sensors=(rf("rf1", (0.0, 0.0, 3.0)), rf("rf2", (600.0, 0.0, 3.0)), rf("rf3", (300.0, 520.0, 3.0))))
    d5, d3 = np.array([93.0, 395.0, 60.0]), np.array([608.0, 48.0, 138.0])

    def az(sid, p):
        d = p - np.asarray(site.sensor(sid).position, float)
        return float(np.degrees(np.arctan2(d[0], d[1])) % 360.0)

    s1, s2 = np.array([[0.0, 0.0]]), np.array([[600.0, 0.0]])
    sig = np.radians([1.5])
    ghost = _pair_chi2_within_ranges(s1, np.radians([az("rf1", d5)]), sig, np.array([2500.0]),
                                     s2, np.radians([az("rf2", d3)]), sig, np.array([2500.0]), np.zeros(1), np.zeros(1))
    assert ghost[0] > chi2.ppf(0.999, 1)  # about 22: 4.7 sigma at the best station
    # Two lines through one point inside the ranges: that point explains both.
    real = _pair_chi2_within_ranges(s1, np.radians([az("rf1", d3)]), sig, np.array([2500.0]),
                                    s2, np.radians([az("rf2", d3)]), sig, np.array([2500.0]), np.zeros(1), np.zeros(1))
    assert real[0] < 0.1
    # Nothing inside both ranges: infinite.
    none = _pair_chi2_within_ranges(s1, np.radians([az("rf1", d5)]), sig, np.array([100.0]),
                                    s2, np.radians([az("rf2", d3)]), sig, np.array([100.0]), np.zeros(1), np.zeros(1))
    assert np.isinf(none[0])

    init = AutoInitiator(site, {s.id: 1e-3 for s in site.sensors})
    born = init.propose(0.0, [Detection(t=0.0, sensor="rf1", id="a", az_deg=az("rf1", d5)),
                              Detection(t=0.0, sensor="rf2", id="b", az_deg=az("rf2", d3))])
    assert born == []
    init = AutoInitiator(site, {s.id: 1e-3 for s in site.sensors})
    dets = [Detection(t=0.0, sensor=sid, id=f"{sid}-{k}", az_deg=az(sid, p))
            for sid in ("rf1", "rf2", "rf3") for k, p in enumerate((d5, d3))]
    born = init.propose(0.0, dets)
    assert len(born) == 2
    for b in born:
        assert len(b.sensors) == 3
        assert min(np.linalg.norm(b.x[:2] - d[:2]) for d in (d5, d3)) < 1.0


def test_range_hypotheses_that_three_sensors_located_are_merged_and_confirm():
    # a sees a drone 1.3 km out alone for 5 s (a group of range hypotheses along its ray);
    # then b and c see it too. Two members converge 40-60 m apart, each located by all three
    # sensors' bearings but not overlapping enough for the Bhattacharyya merge, and their
    # score gap stays under rp_prune_llr: without rp_merge_located the drone waits up to
    # 25 s for a confirmed track; with it (default) the members merge and confirm within 5 s
    # of the other sensors' first bearings, at the drone.
    site = Site(sensors=(rf("a", (0, 0, 3), sigma=1.5, pd=0.9), rf("b", (600, 0, 3), sigma=1.5, pd=0.9),
                         rf("c", (300, 520, 3), sigma=1.5, pd=0.9)))
    p0, v = np.array([-900.0, -1000.0, 50.0]), np.array([8.0, 10.0, 0.0])
    late = 0
    for seed in (0, 1, 6):
        dets = simulate(site, [(tuple(p0), tuple(v))], 30.0, period_s=0.5, seed=seed, start={"b": 5.0, "c": 5.0})
        first = {}
        for merge in (True, False):
            tr = Tracker(site, init={"rp_merge_located": merge})
            for batch in by_time(dets):
                for s in tr.process(batch):
                    if s.status == "confirmed" and merge not in first:
                        first[merge] = s
        on, off = first[True], first[False]
        assert on.t <= 10.0
        e = np.asarray(on.position)[:2] - (p0 + v * on.t)[:2]
        assert e @ np.linalg.solve(on.covariance_array[:2, :2], e) <= chi2.ppf(0.999, 2)
        late += off.t > 12.0
    assert late >= 2


def test_batched_triangulation_gives_each_tuple_what_it_gives_alone():
    # Tuples of different sizes, sensors, report times and priors (azimuth-only with a
    # height prior, acoustic az/el with emission delay, a moving target), solved at once,
    # match the one-tuple solutions; a tuple with no position information is flagged, not
    # raised, and leaves the others alone.
    from droneshield.tracking.initiation import triangulate_batch

    site = Site(sensors=(rf("a", (0, 0, 2)), rf("b", (1500, 0, 2)), rf("c", (700, 1300, 2)),
                         acoustic("d", (300, 500, 1)), acoustic("e", (1100, 600, 1))))
    s = {x.id: x for x in site.sensors}
    rng = np.random.default_rng(7)
    tuples, x0s, heights = [], [], []
    for k, (ids, p, v) in enumerate([
        ("abc", (450.0, 350.0, 60.0), (0.0, 0.0, 0.0)),
        ("ab", (900.0, 700.0, 80.0), (5.0, -3.0, 0.0)),
        ("ade", (600.0, 800.0, 120.0), (-8.0, 2.0, 1.0)),
        ("bcde", (1000.0, 400.0, 90.0), (3.0, 6.0, 0.0)),
    ]):
        p, v = np.array(p), np.array(v)
        dets = []
        for j, sid in enumerate(ids):
            t = 0.1 * j
            dets.append(Detection(t=t, sensor=sid, id=f"{k}{sid}", **observe(s[sid], p + v * t, v, t, rng)))
        tuples.append(dets)
        x0s.append(np.concatenate([p + 25.0, np.zeros(3)]))
        heights.append(None if any(d.el_deg is not None for d in dets) else (60.0, 150.0))
    one = [triangulate(site, d, 0.0, x0=x0, height_prior=h) for d, x0, h in zip(tuples, x0s, heights)]
    # a lone azimuth with no height prior says nothing of the height: singular information
    tuples.append(tuples[0][:1])
    x0s.append(x0s[0])
    heights.append(None)
    x, P, cost, dof, ok = triangulate_batch(site, tuples, 0.0, x0=np.array(x0s), height_prior=heights)
    for k, (xk, Pk, ck, dk) in enumerate(one):
        assert ok[k]
        np.testing.assert_allclose(x[k], xk, rtol=0, atol=1e-8)
        np.testing.assert_allclose(P[k], Pk, rtol=1e-8, atol=1e-10)
        assert np.isclose(cost[k], ck, rtol=1e-8, atol=1e-10) and dof[k] == dk
    assert [len(t) for t in tuples[:4]] == [3, 2, 3, 4] and dof[1] == 2 + 3 + 1 - 6
    assert not ok[4] and np.all(np.isnan(x[4])) and np.all(np.isnan(P[4]))
    with pytest.raises(np.linalg.LinAlgError):
        triangulate(site, tuples[4], 0.0, x0=x0s[4])


def test_single_points_of_a_radar_scan_are_each_reports_single_point():
    from droneshield.tracking.initiation import single_points

    s = radar("r", (10.0, -5.0, 3.0))
    rng = np.random.default_rng(2)
    dets = [Detection(t=0.0, sensor="r", id=f"d{k}", az_deg=float(rng.uniform(0, 360)),
                      el_deg=None if k == 3 else float(rng.uniform(-5, 60)), range_m=float(rng.uniform(50, 3000)),
                      sigma_range_m=None if k % 2 else 7.0, sigma_az_deg=0.8 if k == 1 else None)
            for k in range(6)]
    X, P = single_points(s, dets, 20.0, velocity_sigma_vertical_mps=5.0)
    for k, d in enumerate(dets):
        x1, P1 = single_point(s, d, 20.0, velocity_sigma_vertical_mps=5.0)
        np.testing.assert_allclose(X[k], x1, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(P[k], P1, rtol=1e-10, atol=1e-9)
    with pytest.raises((ValueError, TypeError)):  # a report without its range, as single_point
        single_points(s, dets[:2] + [Detection(t=0.0, sensor="r", id="bad", az_deg=10.0, el_deg=2.0)], 20.0)


def test_a_birth_whose_member_has_an_alternative_report_is_a_mixture_over_its_origins():
    # Three azimuth-only sensors see one drone; sensor c also reports a second bearing
    # 1.2 sigma from the drone's. Both tuples fit, so the birth (init.birth_origin_mixture,
    # default) is their moment-matched mixture: its mean lies between the two tuples'
    # refined points, its covariance is the weighted covariances plus their spread. Without
    # the second bearing it is the tuple's own refinement, whatever the setting.
    site = Site(sensors=(rf("a", (0, 0, 0), sigma=1.0), rf("b", (1200, 0, 0), sigma=1.0), rf("c", (600, 1100, 0), sigma=1.0)))
    target = np.array([500.0, 500.0, 60.0])
    rng = np.random.default_rng(3)
    dets = {s.id: Detection(t=0.0, sensor=s.id, id=s.id, **observe(s, target, np.zeros(3), 0.0, rng, noise=False))
            for s in site.sensors}
    other = Detection(t=0.0, sensor="c", id="c2", az_deg=dets["c"].az_deg + 1.2)

    def birth(mixture, extra=()):
        init = AutoInitiator(site, {s.id: 1e-3 for s in site.sensors}, birth_origin_mixture=mixture)
        born = []
        for sid in ("a", "b", "c"):
            born += init.propose(0.0, [dets[sid]] + [d for d in extra if d.sensor == sid])
        return [b for b in born if len(b.sensors) == 3], init.stats["mixed_births"]

    (lone, _), (lone_mixed, n_lone) = birth(False), birth(True)
    assert len(lone) == len(lone_mixed) == 1 and n_lone == 0
    np.testing.assert_array_equal(lone[0].x, lone_mixed[0].x)
    np.testing.assert_array_equal(lone[0].P, lone_mixed[0].P)
    (hard, _), (mixed, n_mixed) = birth(False, [other]), birth(True, [other])
    assert len(hard) == len(mixed) == 1 and mixed[0].detections == hard[0].detections
    assert n_mixed == 1
    # the mixture's mean moves towards the alternative's point (off c's own bearing), and
    # its covariance along that shift holds the spread: larger than the tuple's alone
    shift = mixed[0].x[:2] - hard[0].x[:2]
    assert np.linalg.norm(shift) > 0.5
    u = shift / np.linalg.norm(shift)
    assert u @ mixed[0].P[:2, :2] @ u > u @ hard[0].P[:2, :2] @ u + (0.5 * np.linalg.norm(shift)) ** 2


def test_a_tuple_waits_for_the_scan_of_a_sensor_that_covers_it_and_has_not_scanned():
    # Two drones, A and B. rf1's bearing of A and rf2's of B cross at G, and an acoustic
    # false alarm lies on G's azimuth from ac1, 0.05 s later: three sensors agree on G
    # before rf3 (which covers G, A and B, and scans 0.33 s into the stream) has scanned.
    # The true pairs (rf1 and rf2 on A, on B) have no third supporter yet. Without the wait
    # the ghost G is born at once; with it (init.birth_waits_for_scans, off by default) the
    # tuple waits for rf3, whose bearings of A and B then start the true tracks, and G,
    # which rf3 does not see, is never born.
    site = Site(sensors=(rf("rf1", (0, 0, 3), sigma=1.0, pd=0.9), rf("rf2", (600, 0, 3), sigma=1.0, pd=0.9),
                         rf("rf3", (300, 520, 3), sigma=1.0, pd=0.9),
                         acoustic("ac1", (300, 250, 2), pd=0.9, max_range_m=1000.0)))
    a, b, g = np.array([500.0, 500.0, 60.0]), np.array([100.0, 500.0, 60.0]), np.array([300.0, 300.0, 60.0])

    def az(sensor, p):
        rel = p - np.asarray(sensor.position, float)
        return float(np.degrees(np.arctan2(rel[0], rel[1])) % 360.0)

    rf1, rf2, rf3, ac1 = site.sensors
    dets = [Detection(t=0.0, sensor="rf1", id="rf1-A", az_deg=az(rf1, a)), Detection(t=0.0, sensor="rf1", id="rf1-B", az_deg=az(rf1, b)),
            Detection(t=0.0, sensor="rf2", id="rf2-A", az_deg=az(rf2, a)), Detection(t=0.0, sensor="rf2", id="rf2-B", az_deg=az(rf2, b)),
            Detection(t=0.05, sensor="ac1", id="ac1-fa", az_deg=az(ac1, g), el_deg=10.0),
            Detection(t=0.33, sensor="rf3", id="rf3-A", az_deg=az(rf3, a)), Detection(t=0.33, sensor="rf3", id="rf3-B", az_deg=az(rf3, b))]

    def births(wait):
        init = AutoInitiator(site, min_sensors=3, birth_waits_for_scans=wait, range_parameterised=False)
        out = []
        for batch in by_time(dets):
            out += [(t.t, np.asarray(t.x[:2])) for t in init.propose(batch[0].t, batch)]
        return out, init.stats

    out, stats = births(False)
    assert any(np.linalg.norm(x - g[:2]) < 20.0 for _, x in out)
    out, stats = births(True)
    assert stats["births_waiting"] >= 1
    assert not any(np.linalg.norm(x - g[:2]) < 100.0 for _, x in out)
    assert all(t >= 0.33 for t, _ in out)
    for p in (a, b):
        assert any(np.linalg.norm(x - p[:2]) < 20.0 for _, x in out)


@pytest.mark.parametrize("key", ["birth_origin_mixture", "birth_waits_for_scans"])
def test_the_birth_switches_must_be_booleans(key):
    from droneshield.tracking.config import TrackerConfig

    with pytest.raises(ValueError, match=f"init.{key} must be true or false"):
        TrackerConfig.from_dict({"init": {key: "yes"}})
    assert TrackerConfig.from_dict({"init": {key: True}}).init[key] is True
