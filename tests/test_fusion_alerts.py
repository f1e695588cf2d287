"""Alert engine: Table II levels, Table D-III presets, hysteresis, dwell, swarm verdict."""
import numpy as np
import pytest
from droneshield.fusion.alerts import (
    LEVEL_INFO,
    LEVELS,
    PRESETS,
    AlertConfig,
    AlertEngine,
    alert_config,
)


def test_levels_follow_table_ii_bounds_in_the_default_preset():
    for threat, level in [(0.10, "BASELINE"), (0.30, "ELEVATED"), (0.50, "HIGH"), (0.70, "CRITICAL"), (0.95, "CRITICAL")]:
        eng = AlertEngine("default")
        assert eng.update("t1", 0.0, threat).level == level
    assert LEVEL_INFO["HIGH"].response_protocol == "Jamming recommendation"
    assert LEVEL_INFO["SWARM_CRITICAL"].escalation == "National level"


def test_presets_move_the_high_trigger_as_table_d_iii():
    assert [PRESETS[p].high for p in ("conservative", "default", "operational")] == [0.35, 0.45, 0.60]
    assert AlertEngine("conservative").update(1, 0.0, 0.40).level == "HIGH"
    assert AlertEngine("operational").update(1, 0.0, 0.50).level == "ELEVATED"
    with pytest.raises(ValueError, match="unknown alert preset"):
        alert_config("paranoid")


def test_steady_noisy_evidence_changes_level_at_most_once_per_10_s():
    # Score sits on the HIGH bound with noise of sd 0.03 (within the 0.05 hysteresis most of the time,
    # outside it sometimes): dwell must still bound the change rate.
    rng = np.random.default_rng(0)
    eng = AlertEngine("default")
    t = np.arange(0.0, 600.0, 0.5)
    changes = []
    for ti in t:
        d = eng.update("x", ti, float(np.clip(0.45 + 0.03 * rng.standard_normal(), 0, 1)))
        if d.changed:
            changes.append(ti)
    gaps = np.diff(changes)
    assert len(changes) >= 1
    assert np.all(gaps >= 10.0 - 1e-9)


def test_hysteresis_holds_a_level_until_the_score_falls_below_bound_minus_margin():
    eng = AlertEngine(AlertConfig(min_dwell_s=0.0))
    assert eng.update("x", 0.0, 0.70).level == "CRITICAL"
    assert eng.update("x", 1.0, 0.61).level == "CRITICAL"  # 0.61 >= 0.65 - 0.05
    assert eng.update("x", 2.0, 0.59).level == "HIGH"
    assert eng.update("x", 3.0, 0.64).level == "HIGH"  # re-entry needs the full 0.65
    assert eng.update("x", 4.0, 0.66).level == "CRITICAL"


def test_minimum_dwell_delays_a_change_but_the_level_follows_once_it_expires():
    eng = AlertEngine(AlertConfig(min_dwell_s=10.0))
    assert eng.update("x", 0.0, 0.30).level == "ELEVATED"
    d = eng.update("x", 5.0, 0.90)
    assert d.level == "ELEVATED" and d.target == "CRITICAL"
    d = eng.update("x", 10.0, 0.90)
    assert d.level == "CRITICAL" and d.changed and d.previous == "ELEVATED"


def test_swarm_verdict_raises_swarm_critical_and_a_lone_track_never_gets_it():
    eng = AlertEngine(AlertConfig(min_dwell_s=0.0))
    assert eng.update("a", 0.0, 0.99).level == "CRITICAL"
    assert eng.update("b", 0.0, 0.40, swarm={"collective_intent": "coordinated_attack"}).level == "SWARM_CRITICAL"
    assert eng.update("c", 0.0, 0.40, swarm={"hostile": False}).level == "ELEVATED"
    # A bird flock flagged by the swarm layer but with bird-like evidence stays BASELINE.
    assert eng.update("d", 0.0, 0.05, swarm=True).level == "BASELINE"
    assert "SWARM_CRITICAL" == LEVELS[-1]


@pytest.mark.parametrize("bad", [float("nan"), -0.1, 1.5, "high"])
def test_bad_threat_is_a_clear_error(bad):
    with pytest.raises(ValueError, match="threat must be"):
        AlertEngine().update("x", 0.0, bad)


def test_time_going_backwards_is_an_error():
    eng = AlertEngine()
    eng.update("x", 5.0, 0.2)
    with pytest.raises(ValueError, match="backwards"):
        eng.update("x", 4.0, 0.2)


def test_drone_on_course_into_an_asset_is_critical_within_the_30_s_horizon():
    eng = AlertEngine(AlertConfig(min_dwell_s=0.0))
    assert eng.update("x", 0.0, 0.35, time_to_asset_s=90.0).level == "ELEVATED"
    assert eng.update("x", 1.0, 0.35, time_to_asset_s=59.0).level == "HIGH"
    assert eng.update("x", 2.0, 0.35, time_to_asset_s=29.0).level == "CRITICAL"
    # A bird-like score on the same course is not escalated by the approach rule.
    assert AlertEngine(AlertConfig(min_dwell_s=0.0)).update("b", 0.0, 0.10, time_to_asset_s=5.0).level == "BASELINE"
