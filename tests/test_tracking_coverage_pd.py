"""A track's detection probability by a sensor includes the probability that it lies inside the sensor's range.

An azimuth-only track 1.8 km from three RF direction finders has a range sigma of about 60 m along
their line of sight and the height prior's 150 m. An acoustic array placed so that the track lies
2.5 of those sigmas beyond its 1,000 m reach (inside the 3.3-sigma coverage gate) reports a false
alarm on the track's azimuth at 25 deg elevation. With ``coverage_pd`` (default) the association
weighs the report by P_D * Phi(-2.5) and leaves it to clutter; without it the report lifts the
track's height to the false elevation's ray.
"""
import numpy as np
import pytest
from droneshield.core.types import Detection, Sensor, Site

from droneshield.tracking import Tracker
from droneshield.tracking.measurements import range_beyond_sensor

TARGET = np.array([0.0, 1800.0, 60.0])
RF = [("rf1", (-300.0, 0.0, 3.0)), ("rf2", (300.0, 0.0, 3.0)), ("rf3", (0.0, 300.0, 3.0))]


def _az_deg(p, s):
    d = np.asarray(p, float) - np.asarray(s, float)
    return float(np.degrees(np.arctan2(d[0], d[1])) % 360.0)


def _sensors(ac_position=None):
    out = [Sensor(i, "rf", p, sigma_az_deg=1.5, p_detect=0.9, clutter_per_scan=0.1, max_range_m=2500.0,
                  scan_period_s=0.5) for i, p in RF]
    if ac_position is not None:
        out.append(Sensor("ac", "acoustic", tuple(ac_position), sigma_az_deg=2.0, sigma_el_deg=3.0, p_detect=0.9,
                          clutter_per_scan=0.2, max_range_m=1000.0, scan_period_s=0.2))
    return tuple(out)


def _rf_phase(tracker, n_scans=20):
    rng = np.random.default_rng(0)
    last = []
    for k in range(n_scans):
        t = 0.5 * k
        snaps = tracker.process([Detection(t=t + 0.01 * j, sensor=i, id=f"{i}-{k}",
                                           az_deg=_az_deg(TARGET, p) + rng.normal(0.0, 1.5))
                                 for j, (i, p) in enumerate(RF)])
        last = [s for s in snaps if s.status == "confirmed"][-1:] or last
    return last


@pytest.mark.parametrize("coverage_pd, takes_it", [(True, False), (False, True)])
def test_a_false_alarm_of_a_sensor_the_track_is_likely_beyond_does_not_lift_its_height(coverage_pd, takes_it):
    # where the RF-only track is, and how uncertain its range is from the north
    ref = _rf_phase(Tracker(Site(sensors=_sensors())))
    assert len(ref) == 1
    x, P = np.asarray(ref[0].state), ref[0].covariance_array
    ac = x[:3] - np.array([0.0, 1.0, 0.0]) * 1000.0
    ac[2] = 2.0
    _, sig_r = range_beyond_sensor(x[None, :3], P[None, :3, :3], ac, 1000.0)
    ac = ac - np.array([0.0, 2.5 * sig_r[0], 0.0])
    excess, sig_r = range_beyond_sensor(x[None, :3], P[None, :3, :3], ac, 1000.0)
    assert excess[0] == pytest.approx(2.5 * sig_r[0], rel=0.05)

    tr = Tracker(Site(sensors=_sensors(ac)), coverage_pd=coverage_pd)
    snaps = _rf_phase(tr)
    assert np.allclose(snaps[0].state, x)  # a silent array changes nothing
    fa = Detection(t=10.0, sensor="ac", id="fa", az_deg=_az_deg(x[:3], ac), el_deg=25.0)
    out = tr.process([fa])
    took = [s for s in out if s.status == "confirmed" and "fa" in (s.detections or ())]
    assert bool(took) is takes_it
    if takes_it:  # the ray at 25 deg from ~1.15 km: hundreds of metres up
        assert took[0].state[2] > 300.0
