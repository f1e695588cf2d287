"""An RF direction finder can miss a track that another direction finder has detected.

Whether a drone is heard in RF is a property of the drone (its control link), not of the receiver:
every direction finder in range hears the emitter with its own P_D. With ``shared_visibility``
including ``"rf"`` (default), a fourth direction finder that covers the track but never reports it
counts a miss, ``ln(1 - P_D)``, at each of its scans; without it, a sensor misses a track only once
it has detected it. This is what removes a triangulation ghost of two sensors' bearings: the third
sensor, which sees no target there, misses it at its rate.
"""
import numpy as np
import pytest
from droneshield.core.types import Detection, Sensor, Site

from droneshield.tracking import Tracker
from droneshield.tracking.config import TrackerConfig

TARGET = np.array([100.0, 900.0, 60.0])
RF = [("rf1", (-300.0, 0.0, 3.0)), ("rf2", (300.0, 0.0, 3.0)), ("rf3", (0.0, 300.0, 3.0)),
      ("rf4", (600.0, 600.0, 3.0))]
PD = 0.9


def _az_deg(p, s):
    d = np.asarray(p, float) - np.asarray(s, float)
    return float(np.degrees(np.arctan2(d[0], d[1])) % 360.0)


def _site():
    return Site(sensors=tuple(Sensor(i, "rf", p, sigma_az_deg=1.5, p_detect=PD, clutter_per_scan=0.1,
                                     max_range_m=2500.0, scan_period_s=0.5) for i, p in RF))


def _rf_bearings(target, k, t, rng):
    """Scan k of rf1-rf3: each one's noisy bearing of the target, 10 ms apart."""
    return [Detection(t=t + 0.01 * j, sensor=i, id=f"{i}-{k}", az_deg=_az_deg(target, p) + rng.normal(0.0, 1.5))
            for j, (i, p) in enumerate(RF[:3])]


def _run(shared, miss_run_prob=0.0):
    """rf1-rf3 report the target every scan; rf4 reports only a bearing 150 deg away from it."""
    tr = Tracker(_site(), shared_visibility=shared, delete={"miss_run_prob": miss_run_prob})
    rng = np.random.default_rng(3)
    snaps = []
    for k in range(30):
        t = 0.5 * k
        dets = _rf_bearings(TARGET, k, t, rng)
        dets.append(Detection(t=t + 0.04, sensor="rf4", id=f"rf4-{k}",
                              az_deg=(_az_deg(TARGET, RF[3][1]) + 150.0) % 360.0))
        snaps += tr.process(dets)
    return [s for s in snaps if s.status == "confirmed"], tr.stats


def test_a_direction_finder_that_never_reported_the_track_misses_it_at_each_scan():
    (shared, _), (own, _) = _run(("rf",)), _run(())
    assert shared and own
    assert {s.track for s in shared} == {s.track for s in own}  # one track, the same updates
    a, b = shared[-1], own[-1]
    assert [d for s in shared for d in s.detections] == [d for s in own for d in s.detections]
    # the only difference is rf4's misses: a whole number of ln(1 - P_D), one per rf4 scan
    # since the track was born (at most 30)
    diff = (b.extra["score"] - a.extra["score"]) / -np.log(1.0 - PD)
    assert diff == pytest.approx(round(diff), abs=1e-6)
    assert 20 <= round(diff) <= 30


def test_shared_visibility_is_validated_and_round_trips():
    assert TrackerConfig().shared_visibility == ("rf", "acoustic")
    assert TrackerConfig.from_dict({"shared_visibility": ["rf", "acoustic"]}).shared_visibility == ("rf", "acoustic")
    assert TrackerConfig(shared_visibility=["rf"]).to_dict()["shared_visibility"] == ["rf"]
    with pytest.raises(ValueError, match="shared_visibility"):
        TrackerConfig(shared_visibility=["sonar"])
    with pytest.raises(ValueError, match="shared_visibility"):
        TrackerConfig(shared_visibility="rf")


def test_a_run_of_misses_too_unlikely_for_a_target_rejects_the_track():
    # delete.miss_run_prob 1e-6 (default): rf4's sixth miss in a row, 0.1^6, rejects the
    # track (as tentative or confirmed), which rf1-rf3 alone would keep; rf1-rf3's bearings
    # start it again, and it goes again, each time within six rf4 scans (3 s)
    snaps, stats = _run(("rf",), miss_run_prob=1e-6)
    assert stats["dropped_unseen"] + stats["deleted_unseen"] >= 3
    spans = {}
    for s in snaps:
        spans.setdefault(s.track, []).append(s.t)
    assert max(max(v) - min(v) for v in spans.values()) <= 3.0 + 1e-9
    # without shared visibility rf4 never counts, and the track lives to the end
    snaps, stats = _run((), miss_run_prob=1e-6)
    assert stats["dropped_unseen"] + stats["deleted_unseen"] == 0
    assert len({s.track for s in snaps}) == 1 and snaps[-1].t > 14.0


def _acoustic_run(ac2_half_range_m, shared=("rf", "acoustic")):
    """rf1-rf3 and ac1 report a drone 300 m from ac2; ac2 scans but reports only a bearing 150 deg off."""
    target = np.array([100.0, 900.0, 60.0])
    ac = [("ac1", (0.0, 700.0, 2.0)), ("ac2", (300.0, 1100.0, 2.0))]
    sensors = [Sensor(i, "rf", p, sigma_az_deg=1.5, p_detect=PD, clutter_per_scan=0.1, max_range_m=2500.0,
                      scan_period_s=0.5) for i, p in RF[:3]]
    sensors += [Sensor(i, "acoustic", p, sigma_az_deg=2.0, sigma_el_deg=3.0, p_detect=PD, clutter_per_scan=0.2,
                       max_range_m=1000.0, scan_period_s=0.5, pd_half_range_m=500.0 if i == "ac1" else ac2_half_range_m)
                for i, p in ac]
    tr = Tracker(Site(sensors=tuple(sensors)), shared_visibility=shared, delete={"miss_run_prob": 0.0})
    rng = np.random.default_rng(4)
    d = target - np.asarray(ac[0][1])
    el = float(np.degrees(np.arctan2(d[2], np.hypot(d[0], d[1]))))
    snaps = []
    for k in range(30):
        t = 0.5 * k
        dets = _rf_bearings(target, k, t, rng)
        dets.append(Detection(t=t + 0.03, sensor="ac1", id=f"ac1-{k}", az_deg=_az_deg(target, ac[0][1]) + rng.normal(0.0, 2.0),
                              el_deg=el + rng.normal(0.0, 3.0)))
        dets.append(Detection(t=t + 0.04, sensor="ac2", id=f"ac2-{k}", az_deg=(_az_deg(target, ac[1][1]) + 150.0) % 360.0,
                              el_deg=10.0))
        snaps += tr.process(dets)
    conf = [s for s in snaps if s.status == "confirmed"]
    assert conf and {s.track for s in conf} == {conf[0].track}
    return conf[-1].extra["score"]


def test_an_acoustic_array_shares_visibility_only_where_its_reach_is_stated():
    # ac2 states its reach (half P_D at 600 m; the drone is 300 m away): it misses the track
    # at each scan, as a direction finder would
    stated = _acoustic_run(600.0)
    # it does not: its max_range_m is where it may still report, not where it hears, so it keeps
    # the per-sensor rule (it never heard the track, so it never misses it) -- exactly as if
    # acoustic visibility were not shared at all
    unstated = _acoustic_run(None)
    assert unstated == pytest.approx(_acoustic_run(None, shared=("rf",)), abs=1e-9)
    assert unstated == pytest.approx(_acoustic_run(600.0, shared=("rf",)), abs=1e-9)
    # about 28 misses at P_D 0.9 x 0.99 each: far lower
    assert stated < unstated - 20 * -np.log(1.0 - 0.85)
