"""Simulated sensors: geometry, acoustic delay, camera boxes, clutter and Pd statistics."""
import numpy as np
import pytest
from droneshield.core.angles import az_el_range_from_enu
from droneshield.core.camera import Intrinsics
from droneshield.core.types import Orientation, Sensor
from droneshield.sim.environment import Environment
from droneshield.sim.kinematics import Trajectories
from droneshield.sim.sensors import ObjectInfo, simulate_sensor

DT = 0.1


def _traj(p0, v, duration_s):
    """Constant-velocity truth for objects p0 (n, 3) with velocities v (n, 3)."""
    t = np.arange(round(duration_s / DT) + 1) * DT
    p0, v = np.atleast_2d(p0).astype(float), np.atleast_2d(v).astype(float)
    pos = p0[:, None, :] + v[:, None, :] * t[None, :, None]
    vel = np.repeat(v[:, None, :], t.size, axis=1)
    return Trajectories(t, pos, vel, np.ones(pos.shape[:2], bool))


def _info(n, kind="drone", rf_link="standard", size_m=0.5):
    return ObjectInfo(ids=np.array([f"D{i}" for i in range(n)], dtype=object),
                      kind=np.array([kind] * n, dtype=object), rf_link=np.array([rf_link] * n, dtype=object),
                      size_m=np.full(n, size_m), icao24=np.array([None] * n, dtype=object),
                      callsign=np.array([None] * n, dtype=object))


def test_rf_bearing_of_a_known_point_is_unbiased_within_its_noise():
    s = Sensor("rf1", "rf", (100.0, 100.0, 0.0), sigma_az_deg=1.0, sigma_el_deg=1.0, p_detect=1.0,
               scan_period_s=0.1, extra={"phase_s": 0.0})
    target = np.array([[200.0, 200.0, 100.0]])
    traj = _traj(target, np.zeros((1, 3)), 60.0)
    dets = simulate_sensor(s, traj, _info(1), Environment(), 60.0, np.random.default_rng(1))
    az = np.array([d.fields["az_deg"] for d in dets])
    el = np.array([d.fields["el_deg"] for d in dets])
    assert len(dets) == 601
    # az 45 deg (north-east), el = atan(100 / (100 sqrt 2)) = 35.264 deg
    tol = 4.0 * 1.0 / np.sqrt(len(dets))
    assert abs(az.mean() - 45.0) < tol
    assert abs(el.mean() - np.degrees(np.arctan(1 / np.sqrt(2)))) < tol
    # the sample spread matches sigma: chi-square bound at ~4 sigma for n = 601
    assert 0.8 < az.std(ddof=1) < 1.2


def test_rf_reports_wrap_around_north_without_bias():
    s = Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=2.0, p_detect=1.0, scan_period_s=0.1,
               extra={"phase_s": 0.0})
    traj = _traj([[0.0, 500.0, 50.0]], np.zeros((1, 3)), 30.0)  # due north: az 0
    dets = simulate_sensor(s, traj, _info(1), Environment(), 30.0, np.random.default_rng(2))
    az = np.array([d.fields["az_deg"] for d in dets])
    assert np.all((az >= 0) & (az < 360))
    assert np.any(az > 350) and np.any(az < 10)  # noise crosses north both ways
    signed = (az + 180.0) % 360.0 - 180.0
    assert abs(signed.mean()) < 4 * 2.0 / np.sqrt(az.size)
    assert "el_deg" not in dets[0].fields  # azimuth-only sensor


def test_acoustic_doa_points_where_the_drone_was_when_the_sound_left_it():
    c = 343.0
    s = Sensor("ac1", "acoustic", (0.0, 0.0, 0.0), sigma_az_deg=1e-9, sigma_el_deg=1e-9, p_detect=1.0,
               max_range_m=2000.0, scan_period_s=0.5, speed_of_sound_mps=c, extra={"phase_s": 0.25})
    p0 = np.array([[-300.0, 400.0, 60.0]])  # ~500 m away
    v = np.array([[20.0, 0.0, 0.0]])  # crossing at 20 m/s
    traj = _traj(p0, v, 20.0)
    dets = simulate_sensor(s, traj, _info(1), Environment(acoustic_noise="rural"), 20.0, np.random.default_rng(3))
    dets = [d for d in dets if d.truth_id is not None and d.t > 2.0]
    assert len(dets) > 10
    for d in dets:
        # exact emission time for constant velocity: |p0 + v te - s| = c (t - te), a quadratic in te
        a = v[0] @ v[0] - c * c
        b = 2 * p0[0] @ v[0] + 2 * c * c * d.t
        cc = p0[0] @ p0[0] - c * c * d.t ** 2
        roots = (-b + np.array([-1.0, 1.0]) * np.sqrt(b * b - 4 * a * cc)) / (2 * a)
        te = roots[roots < d.t].max()  # the emission before reception
        assert d.t - 2.0 < te < d.t
        az_true, el_true, _ = az_el_range_from_enu(p0[0] + v[0] * te)
        assert abs(np.radians(d.fields["az_deg"] - az_true)) < 1e-6
        assert abs(np.radians(d.fields["el_deg"] - el_true)) < 1e-6
        az_now, _, _ = az_el_range_from_enu(p0[0] + v[0] * d.t)
        assert abs(d.fields["az_deg"] - az_now) > 1.0  # the delay is not negligible here


def _camera():
    return Sensor("cam1", "camera", (0.0, 0.0, 0.0), orientation=Orientation(0.0, 0.0, 0.0),
                  intrinsics=Intrinsics(1000.0, 1000.0, 640.0, 360.0, 1280, 720, (-0.1, 0.02, 0.001, -0.001, 0.0)),
                  sigma_px=1e-9, p_detect=1.0, max_range_m=2000.0, scan_period_s=0.1, extra={"phase_s": 0.0})


def test_camera_bbox_is_centred_on_the_projected_target_and_sized_by_range():
    cam = _camera()
    pts = np.array([[10.0, 100.0, 5.0], [-20.0, 200.0, 10.0]])
    traj = _traj(pts, np.zeros((2, 3)), 30.0)
    dets = simulate_sensor(cam, traj, _info(2, size_m=0.5), Environment(), 30.0, np.random.default_rng(4))
    model = cam.camera_model()
    uv, _ = model.project(pts)
    depth = model.to_camera(pts)[:, 2]
    widths = {0: [], 1: []}
    for d in dets:
        i = int(d.truth_id[1:])
        u0, v0, u1, v1 = d.fields["bbox"]
        assert np.allclose([(u0 + u1) / 2, (v0 + v1) / 2], uv[i], atol=1e-6)
        w = u1 - u0
        # width = fx * size / depth, with the simulator's +-5 % size jitter
        assert abs(w - 1000.0 * 0.5 / depth[i]) <= 0.05 * 1000.0 * 0.5 / depth[i] + 1e-9
        widths[i].append(w)
    assert abs(np.mean(widths[0]) / np.mean(widths[1]) - depth[1] / depth[0]) < 0.05
    # occlusion p = 0.08 per step: detections per object ~ Binomial(301, 0.92)
    for i in (0, 1):
        n, p = 301, 0.92
        assert abs(len(widths[i]) - n * p) < 4 * np.sqrt(n * p * (1 - p))


def test_camera_does_not_see_targets_behind_or_outside_the_field_of_view():
    cam = _camera()
    pts = np.array([[0.0, -100.0, 0.0], [300.0, 100.0, 0.0]])  # behind; ~72 deg off axis
    traj = _traj(pts, np.zeros((2, 3)), 10.0)
    dets = simulate_sensor(cam, traj, _info(2), Environment(), 10.0, np.random.default_rng(5))
    assert [d for d in dets if d.truth_id is not None] == []


@pytest.mark.parametrize("typ", ["radar", "rf", "camera"])
def test_clutter_count_matches_the_poisson_mean(typ):
    lam, scans = 3.0, 2000
    kw = {"p_detect": 1.0, "clutter_per_scan": lam, "max_range_m": 1500.0, "scan_period_s": 1.0, "extra": {"phase_s": 0.0}}
    if typ == "radar":
        s = Sensor("r", "radar", (0.0, 0.0, 0.0), sigma_az_deg=1.0, sigma_el_deg=1.0, sigma_range_m=5.0, **kw)
    elif typ == "rf":
        s = Sensor("r", "rf", (0.0, 0.0, 0.0), sigma_az_deg=1.0, **kw)
    else:
        s = Sensor("r", "camera", (0.0, 0.0, 0.0), orientation=Orientation(0.0, 0.0), sigma_px=1.0,
                   intrinsics=Intrinsics(1000.0, 1000.0, 640.0, 360.0, 1280, 720), **kw)
    traj = _traj(np.zeros((0, 3)), np.zeros((0, 3)), scans - 1.0)
    dets = simulate_sensor(s, traj, _info(0), Environment(), scans - 1.0, np.random.default_rng(6))
    mean = lam * scans
    assert abs(len(dets) - mean) < 4 * np.sqrt(mean)  # Poisson variance = mean
    assert all(d.truth_id is None for d in dets)
    conf = np.array([d.fields["confidence"] for d in dets])
    assert np.all((conf >= 0) & (conf <= 1))
    if typ == "radar":
        r = np.array([d.fields["range_m"] for d in dets])
        assert r.min() >= 50.0 and r.max() <= 1500.0


def test_detection_probability_matches_p_detect_within_binomial_tolerance():
    p, scans = 0.7, 2000
    s = Sensor("r", "radar", (0.0, 0.0, 0.0), sigma_az_deg=1.0, sigma_el_deg=1.0, sigma_range_m=5.0, p_detect=p,
               max_range_m=3000.0, scan_period_s=1.0, extra={"phase_s": 0.0})
    traj = _traj([[500.0, 500.0, 80.0]], np.zeros((1, 3)), scans - 1.0)
    dets = simulate_sensor(s, traj, _info(1), Environment(), scans - 1.0, np.random.default_rng(7))
    k = len(dets)
    assert abs(k - p * scans) < 4 * np.sqrt(scans * p * (1 - p))


def test_rf_is_blind_to_drones_without_a_link_and_to_birds_and_fhss_scores_lower():
    s = Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=2.0, p_detect=1.0, scan_period_s=0.5,
               extra={"phase_s": 0.0})
    pts = np.array([[100.0, 300.0, 50.0], [-200.0, 100.0, 50.0], [300.0, -100.0, 40.0], [0.0, -300.0, 30.0]])
    traj = _traj(pts, np.zeros((4, 3)), 60.0)
    info = _info(4)
    info.rf_link[:] = ["standard", "fhss", "none", "none"]
    info.kind[3] = "bird"
    dets = simulate_sensor(s, traj, info, Environment(), 60.0, np.random.default_rng(8))
    seen = {d.truth_id for d in dets}
    assert seen == {"D0", "D1"}
    c_std = np.array([d.fields["confidence"] for d in dets if d.truth_id == "D0"])
    c_fhss = np.array([d.fields["confidence"] for d in dets if d.truth_id == "D1"])
    se = np.hypot(c_std.std() / np.sqrt(c_std.size), c_fhss.std() / np.sqrt(c_fhss.size))
    assert c_std.mean() - c_fhss.mean() > 4 * se


def test_adsb_reports_only_aircraft_with_gps_noise_of_half_a_metre():
    s = Sensor("adsb1", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=0.5, p_detect=1.0, max_range_m=50000.0,
               scan_period_s=1.0, extra={"phase_s": 0.0})
    pts = np.array([[-3000.0, 0.0, 800.0], [0.0, 100.0, 50.0]])
    v = np.array([[60.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    traj = _traj(pts, v, 100.0)
    info = _info(2)
    info.kind[0] = "aircraft"
    info.icao24[0], info.callsign[0] = "abc123", "TEST1"
    dets = simulate_sensor(s, traj, info, Environment(), 100.0, np.random.default_rng(9))
    assert {d.truth_id for d in dets} == {"D0"}
    err = np.array([np.asarray(d.fields["position"]) - (pts[0] + v[0] * d.t) for d in dets])
    n = err.size
    # sample variance of n normals: within 4 sigma of its chi-square spread
    assert abs(err.var() / 0.25 - 1.0) < 4 * np.sqrt(2.0 / n)
    assert dets[0].fields["icao24"] == "abc123" and dets[0].fields["callsign"] == "TEST1"


def test_dropouts_silence_a_sensor_for_spells_and_the_rest_keeps_its_period():
    s = Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=1.0, p_detect=1.0, scan_period_s=0.5,
               extra={"phase_s": 0.0, "dropouts": {"rate_per_min": 2.0, "mean_s": 10.0}})
    traj = _traj([[0.0, 300.0, 50.0]], np.zeros((1, 3)), 600.0)
    dets = simulate_sensor(s, traj, _info(1), Environment(), 600.0, np.random.default_rng(10))
    t = np.array([d.t for d in dets])
    gaps = np.diff(t)
    assert np.allclose(gaps[gaps < 0.75], 0.5)
    # silent on average mean / (mean + 1 / rate) = 10 / 40 of the time: clearly some gaps, clearly not all
    silent_share = 1.0 - t.size / 1201
    assert 0.05 < silent_share < 0.5
    assert gaps.max() > 5.0


def test_acoustic_hears_less_and_scores_lower_in_urban_noise_and_birds_score_low():
    s = Sensor("ac1", "acoustic", (0.0, 0.0, 0.0), sigma_az_deg=2.0, sigma_el_deg=2.0, p_detect=1.0,
               max_range_m=1000.0, scan_period_s=0.2, extra={"phase_s": 0.0})
    pts = np.array([[0.0, 300.0, 40.0], [200.0, 0.0, 30.0]])
    traj = _traj(pts, np.zeros((2, 3)), 120.0)
    info = _info(2)
    info.kind[1] = "bird"
    res = {}
    for noise in ("rural", "urban"):
        dets = simulate_sensor(s, traj, info, Environment(acoustic_noise=noise), 120.0, np.random.default_rng(11))
        res[noise] = {k: np.array([d.fields["confidence"] for d in dets if d.truth_id == k]) for k in ("D0", "D1")}
    # drone at 300 m: Pd(rural, r50 700 m) ~ 1, Pd(urban, r50 250 m) = 1 / (1 + e^2) ~ 0.12
    n = 601
    assert abs(res["rural"]["D0"].size - n) < 4 * np.sqrt(n * 0.02)
    p_urban = 1.0 / (1.0 + np.exp((300.0 - 250.0) / 25.0))
    assert abs(res["urban"]["D0"].size - n * p_urban) < 4 * np.sqrt(n * p_urban * (1 - p_urban))
    assert res["rural"]["D0"].mean() > res["urban"]["D0"].mean() + 0.1
    assert res["rural"]["D1"].mean() < 0.35 < res["rural"]["D0"].mean()  # no rotor harmonics


def test_visual_confidence_and_detection_fall_at_night_and_in_fog():
    cam = _camera()
    traj = _traj([[0.0, 150.0, 5.0]], np.zeros((1, 3)), 60.0)
    out = {}
    for env in (Environment(), Environment(time_of_day="night"), Environment(weather="fog")):
        dets = simulate_sensor(cam, traj, _info(1), env, 60.0, np.random.default_rng(12))
        mine = [d for d in dets if d.truth_id == "D0"]
        out[(env.time_of_day, env.weather)] = (len(mine), np.mean([d.fields["confidence"] for d in mine]))
    day, night, fog = out[("day", "clear")], out[("night", "clear")], out[("day", "fog")]
    assert night[0] < 0.7 * day[0] and fog[0] < 0.8 * day[0]
    assert night[1] < day[1] - 0.2 and fog[1] < day[1] - 0.2


def test_a_drone_flying_when_the_scenario_begins_was_heard_before_it():
    """Sound that reaches an array in its first r / c seconds left the drone before t = 0: at its
    starting state extrapolated back at its starting velocity. A drone that appears later emits
    from its first sample on."""
    from droneshield.sim.kinematics import Trajectories
    from droneshield.sim.sensors import acoustic_emission_times

    t = np.round(np.arange(0.0, 5.0, 0.1), 10)
    pos = np.full((2, t.size, 3), np.nan)
    vel = np.full((2, t.size, 3), np.nan)
    alive = np.zeros((2, t.size), bool)
    pos[0] = np.c_[343.0 + 10.0 * t, np.zeros_like(t), np.zeros_like(t)]  # east at 10 m/s from 343 m out
    vel[0] = [10.0, 0.0, 0.0]
    alive[0] = True
    late = t >= 2.0 - 1e-9  # hovers 343 m north from t = 2 s on
    pos[1, late] = [0.0, 343.0, 0.0]
    vel[1, late] = 0.0
    alive[1, late] = True
    traj = Trajectories(t, pos, vel, alive)
    te, p, ok = acoustic_emission_times(traj, [0.0, 0.0, 0.0], np.array([0.5, 2.5, 3.5]), 343.0)
    # te = 0.5 - (343 + 10 te) / 343  ->  te = -0.5 / (1 + 10 / 343)
    expect = -0.5 / (1.0 + 10.0 / 343.0)
    assert ok[0].all()
    assert te[0, 0] == pytest.approx(expect, abs=1e-9)
    assert p[0, 0] == pytest.approx([343.0 + 10.0 * expect, 0.0, 0.0], abs=1e-6)
    # the late drone: nothing emitted before it appeared
    assert not ok[1, 0] and not ok[1, 1] and ok[1, 2]
    assert te[1, 2] == pytest.approx(2.5, abs=1e-9)
