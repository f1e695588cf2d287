"""Self-calibration of sensor azimuth biases and positions; pilot emitter localisation."""
import numpy as np
import pytest
from _smoothing_helpers import errors, passive_site, recording
from droneshield.core.angles import az_el_from_enu
from droneshield.core.types import Detection, Sensor, Site
from droneshield.tracking.motion import ConstantVelocity
from droneshield.tracking.smoothing import (
    calibrate_sensors,
    corrected_site,
    error_ellipse,
    locate_emitter,
)
from scipy.stats import chi2

CV = ConstantVelocity(1.0)


def _three_tracks(site, bias=None, seed=0):
    dets, rows = [], []
    starts = [(300.0, 250.0, 80.0, 6.0, 3.0, 0.0), (600.0, 500.0, 60.0, -5.0, 2.0, 0.0),
              (200.0, 550.0, 100.0, 4.0, -4.0, 0.0)]
    for i, x0 in enumerate(starts):
        d, _X, r = recording(site, duration_s=40.0, seed=seed + i, x0=x0, bias_deg=bias, track_id=i,
                            id_offset=10000 * i)
        dets += d
        rows += r
    return dets, rows


def test_azimuth_bias_of_one_sensor_is_recovered_within_three_sigma():
    site = passive_site(rf_el=True)
    dets, rows = _three_tracks(site, bias={"rf2": 3.0})
    res = calibrate_sensors(site, dets, rows, motion=CV)
    rf2 = res.sensors["rf2"]
    assert abs(rf2.az_bias_deg - 3.0) < 3.0 * rf2.sigma_deg
    assert rf2.sigma_deg < 0.3  # the acceptance tolerance is several sigma wide here
    for sid in ("rf1", "rf3", "ac1"):  # the unbiased ones stay at zero
        assert abs(res.sensors[sid].az_bias_deg) < 3.5 * res.sensors[sid].sigma_deg, sid


def test_calibrated_tracks_are_as_good_as_unbiased_ones():
    site = passive_site(rf_el=True)
    dets_b, rows_b = _three_tracks(site, bias={"rf2": 3.0}, seed=20)
    dets_u, rows_u = _three_tracks(site, seed=20)
    cal = calibrate_sensors(site, dets_b, rows_b, motion=CV)
    clean = calibrate_sensors(site, dets_u, rows_u, motion=CV)
    truth = np.concatenate([recording(site, duration_s=40.0, seed=20 + i, x0=x0)[1] for i, x0 in enumerate(
        [(300.0, 250.0, 80.0, 6.0, 3.0, 0.0), (600.0, 500.0, 60.0, -5.0, 2.0, 0.0), (200.0, 550.0, 100.0, 4.0, -4.0, 0.0)])])
    e_cal, _ = errors(cal.tracks, truth)
    e_clean, _ = errors(clean.tracks, truth)
    assert np.sqrt(np.mean(np.sum(e_cal**2, 1))) < 1.1 * np.sqrt(np.mean(np.sum(e_clean**2, 1)))


def test_sensor_without_detections_is_reported_and_others_calibrated():
    site = passive_site(rf_el=True)
    site2 = Site(sensors=site.sensors + (Sensor("rf9", "rf", (3000.0, 0.0, 0.0), sigma_az_deg=1.0),))
    dets, rows = _three_tracks(site, seed=3)
    res = calibrate_sensors(site2, dets, rows, motion=CV)
    assert "rf9" not in res.sensors and set(res.sensors) == {"rf1", "rf2", "rf3", "ac1"}
    assert any("sensor rf9" in str(i) and "no detections" in str(i) for i in res.issues)


def test_position_offsets_are_estimated_with_the_bias_and_written_back():
    site = passive_site(rf_el=True)
    dets, rows = _three_tracks(site, seed=5)
    res = calibrate_sensors(site, dets, rows, motion=CV, estimate_position=True, prior_offset_m=5.0,
                            reference=("rf1",))
    assert "rf1" not in res.sensors  # the reference is held fixed
    for c in res.sensors.values():  # no true offset: estimates are zero within their sigmas
        z = np.asarray(c.offset_m) / np.asarray(c.offset_sigma_m)
        assert np.sum(z**2) < chi2.ppf(0.999, 3)
    fixed = corrected_site(site, res)
    s2 = fixed.sensor("rf2")
    assert s2.extra["az_bias_deg"] == pytest.approx(res.sensors["rf2"].az_bias_deg)
    assert np.allclose(s2.position, np.asarray(site.sensor("rf2").position) + res.sensors["rf2"].offset_m)


def _pilot_bearings(sensors, pilot, seconds=60.0, rate_hz=2.0, sigma=1.5, seed=0):
    rng = np.random.default_rng(seed)
    dets = []
    for s in sensors:
        az, _ = az_el_from_enu(pilot - s.position_array)
        for k, t in enumerate(np.arange(0.0, seconds, 1.0 / rate_hz)):
            dets.append(Detection(t=float(t), sensor=s.id, id=f"{s.id}-{k}", az_deg=float(az + rng.normal(0, sigma)) % 360))
    return dets


RF3 = (Sensor("rf1", "rf", (0.0, 0.0, 3.0), sigma_az_deg=1.5), Sensor("rf2", "rf", (600.0, 0.0, 3.0), sigma_az_deg=1.5),
       Sensor("rf3", "rf", (300.0, 520.0, 3.0), sigma_az_deg=1.5))


def test_pilot_emitter_error_is_consistent_with_its_reported_covariance():
    pilot = np.array([850.0, 1100.0, 0.0])
    total = 0.0
    runs = 12
    for seed in range(runs):
        est = locate_emitter(Site(sensors=RF3), _pilot_bearings(RF3, pilot, seed=seed))
        e = np.asarray(est.position[:2]) - pilot[:2]
        total += float(e @ np.linalg.solve(est.covariance[:2, :2], e))
    lo, hi = chi2.ppf([0.001, 0.999], 2 * runs)
    assert lo < total < hi


def test_emitter_ellipse_points_along_the_bearings_at_long_range():
    # one far-away pilot due north of a short east-west baseline: the ellipse's major axis is north-south
    sensors = (Sensor("a", "rf", (0.0, 0.0, 0.0), sigma_az_deg=1.0), Sensor("b", "rf", (300.0, 0.0, 0.0), sigma_az_deg=1.0))
    est = locate_emitter(Site(sensors=sensors), _pilot_bearings(sensors, np.array([150.0, 2000.0, 0.0]), seed=1))
    assert est.semi_major_m > 5 * est.semi_minor_m
    assert min(est.major_bearing_deg, 180 - est.major_bearing_deg) < 5.0
    a, b, brg = error_ellipse(np.array([[4.0, 0.0], [0.0, 1.0]]))
    assert (a, b, brg) == pytest.approx((2.0, 1.0, 90.0))


def test_emitter_with_parallel_bearings_or_one_sensor_gives_a_clear_error():
    with pytest.raises(ValueError, match="at least two RF sensors"):
        locate_emitter(Site(sensors=RF3), _pilot_bearings(RF3[:1], np.array([500.0, 900.0, 0.0])))
    # two sensors on a line with the emitter: every bearing parallel
    sensors = (Sensor("a", "rf", (0.0, 0.0, 0.0), sigma_az_deg=1.0), Sensor("b", "rf", (0.0, 100.0, 0.0), sigma_az_deg=1.0))
    dets = [Detection(t=0.0, sensor="a", id=1, az_deg=0.0), Detection(t=0.0, sensor="b", id=2, az_deg=0.0)]
    with pytest.raises(ValueError, match="parallel"):
        locate_emitter(Site(sensors=sensors), dets)
