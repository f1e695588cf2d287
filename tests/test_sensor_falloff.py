"""A sensor's detection probability falls off with range (``pd_half_range_m``).

An acoustic array's reach is set by the ambient noise, well inside the range at which it could
still report: the simulator's law is ``p_detect / (1 + exp((r - r_half) / falloff))``. The site
states it per sensor, the simulator writes it into the site it hands on, and the tracker's
association P_D, miss counting and candidate scoring use it (``Sensor.log_visibility``).
"""
import io

import numpy as np
import pytest
from droneshield.core import formats
from droneshield.core.formats import FormatError
from droneshield.core.types import Detection, Sensor, Site
from droneshield.sim.environment import Environment
from droneshield.sim.scenario import load_scenario, scenario_from_dict, simulate
from droneshield.sim.sensors import acoustic_half_range_m, acoustic_pd

from droneshield.tracking import Tracker


def _acoustic(**kw):
    return Sensor("ac", "acoustic", (0.0, 0.0, 2.0), sigma_az_deg=2.0, sigma_el_deg=3.0, p_detect=0.9,
                  max_range_m=1000.0, **kw)


def test_visibility_at_a_known_range_is_the_simulators_law():
    env = Environment(acoustic_noise="suburban")
    r = np.linspace(0.0, 1000.0, 41)
    for s in (_acoustic(pd_half_range_m=450.0), _acoustic(pd_half_range_m=600.0, pd_falloff_m=40.0)):
        np.testing.assert_allclose(np.exp(s.log_detection_probability(r)), acoustic_pd(s, r, env), rtol=1e-12)
    # beyond max_range_m nothing is detected
    assert np.exp(_acoustic(pd_half_range_m=450.0).log_detection_probability([1000.5])) == 0.0


def test_visibility_of_a_vague_track_is_the_average_over_its_range_spread():
    s = _acoustic(pd_half_range_m=700.0)
    rng = np.random.default_rng(0)
    for mean in (400.0, 550.0, 650.0, 700.0, 750.0, 800.0, 900.0, 1000.0, 1100.0):
        for sig in (20.0, 60.0, 150.0, 280.0):  # up to 4x the fall-off scale (70 m)
            draws = mean + sig * rng.standard_normal(100_000)
            truth = np.mean(np.exp(s.log_detection_probability(draws)))  # exact law, step at max range
            approx = float(np.exp(s.log_detection_probability(mean, sig)))
            assert approx == pytest.approx(truth, abs=0.015), (mean, sig)
    # without a fall-off only the range cut is left: Phi((max_range - r) / sigma)
    plain = _acoustic()
    assert float(np.exp(plain.log_visibility(1000.0, 50.0))) == pytest.approx(0.5)
    assert float(np.exp(plain.log_visibility(900.0))) == 1.0
    assert float(np.exp(plain.log_visibility(1100.0, range_cut=False))) == 1.0
    assert plain.coverage_range_m == 1000.0 and s.coverage_range_m == 700.0


def test_site_json_round_trips_the_falloff_and_names_a_bad_value():
    site = Site(sensors=(_acoustic(pd_half_range_m=450.0, pd_falloff_m=45.0), _acoustic().__class__(
        "rf1", "rf", (10.0, 0.0, 3.0), sigma_az_deg=1.5)))
    buf = io.StringIO()
    formats.write_site(buf, site)
    back = formats.read_site(io.StringIO(buf.getvalue()))
    assert back.sensors[0].pd_half_range_m == 450.0 and back.sensors[0].pd_falloff_m == 45.0
    assert back.sensors[1].pd_half_range_m is None and "pd_half_range_m" not in buf.getvalue().split('"rf1"')[1]
    bad = buf.getvalue().replace('"pd_falloff_m": 45.0', '"pd_falloff_m": -45.0')
    with pytest.raises(FormatError) as err:
        formats.read_site(io.StringIO(bad))
    assert "sensors[0].pd_falloff_m" in str(err.value)


def test_the_simulated_site_states_each_acoustic_arrays_reach():
    sim = simulate(load_scenario("passive-only"), seed=1)
    reach = {s.id: s.pd_half_range_m for s in sim.site.sensors}
    assert reach == {"rf1": None, "rf2": None, "rf3": None, "ac1": 700.0, "ac2": 700.0}  # rural ambient noise
    # a site that states the reach keeps it, and the simulator detects by it
    doc = {"name": "x", "duration_s": 5, "environment": {"acoustic_noise": "rural"},
           "site": {"assets": [{"id": "A1", "position": [0, 0, 0], "radius_m": 50}],
                    "sensors": [{"id": "ac1", "type": "acoustic", "position": [0, 0, 2], "sigma_az_deg": 2,
                                 "sigma_el_deg": 3, "max_range_m": 1000, "pd_half_range_m": 300}]},
           "objects": [{"kind": "drone", "intent": "CIVILIAN_DELIVERY", "start": [600, 0, 50]}]}
    sc = scenario_from_dict(doc)
    assert acoustic_half_range_m(sc.site.sensors[0], sc.environment) == 300.0
    out = simulate(sc, seed=2)
    assert out.site.sensors[0].pd_half_range_m == 300.0
    # a drone about 600 m out (P_D 0.9 / (1 + e^10)) is not heard in 5 s
    assert not [d for d in out.detections if d.extra.get("truth_id") is not None]


RF = [("rf1", (-300.0, 0.0, 3.0)), ("rf2", (300.0, 0.0, 3.0)), ("rf3", (0.0, -300.0, 3.0))]
TARGET = np.array([0.0, 900.0, 60.0])


def _az(p, s):
    d = np.asarray(p, float) - np.asarray(s, float)
    return float(np.degrees(np.arctan2(d[0], d[1])) % 360.0)


def _track_with_false_alarm(half_range_m):
    """Azimuth-only RF tracks of a drone 900 m from an acoustic array, then one acoustic false
    alarm on the drone's azimuth at 20 deg elevation (a height of about 330 m there)."""
    sensors = [Sensor(i, "rf", p, sigma_az_deg=1.5, p_detect=0.9, clutter_per_scan=0.1, max_range_m=2500.0,
                      scan_period_s=0.5) for i, p in RF]
    sensors.append(Sensor("ac", "acoustic", (0.0, 0.0, 2.0), sigma_az_deg=2.0, sigma_el_deg=3.0, p_detect=0.9,
                          clutter_per_scan=0.2, max_range_m=1000.0, scan_period_s=0.2, pd_half_range_m=half_range_m))
    tr = Tracker(Site(sensors=tuple(sensors)))
    rng = np.random.default_rng(5)
    snaps = []
    for k in range(24):
        t = 0.5 * k
        snaps += tr.process([Detection(t=t + 0.01 * j, sensor=i, id=f"{i}-{k}",
                                       az_deg=_az(TARGET, p) + rng.normal(0.0, 1.5)) for j, (i, p) in enumerate(RF)])
    snaps += tr.process([Detection(t=12.1, sensor="ac", id="fa", az_deg=_az(TARGET, (0, 0, 2)), el_deg=20.0)])
    conf = [s for s in snaps if s.status == "confirmed"]
    assert conf and {s.track for s in conf} == {conf[0].track}
    return conf


def test_a_false_alarm_beyond_an_acoustic_arrays_reach_does_not_lift_an_azimuth_only_track():
    # premise: an array that hears out to its max range (P_D 0.9 at 900 m) takes the report,
    # and the elevation lifts the track far above the drone
    blind = _track_with_false_alarm(None)
    assert "fa" in blind[-1].detections and blind[-1].position[2] > 200.0
    # with the array's reach stated (half P_D at 500 m: P_D 3e-4 at 900 m) the report is clutter
    heard = _track_with_false_alarm(500.0)
    assert all("fa" not in s.detections for s in heard)
    assert heard[-1].position[2] < 200.0
