"""Bounded kinematics, intent trajectories, swarms and the Table B-I statistics."""
import numpy as np
import pytest
from droneshield.sim.intents import INTENT_CLASSES, LIMITS, PlanContext, make_plan
from droneshield.sim.kinematics import (
    HOVER_SPEED_MPS,
    beaufort_gust_sigma_mps,
    integrate,
)
from droneshield.sim.report import kinematics_report
from droneshield.sim.stats import TABLE_B1, heading_sync_deg, trajectory_stats
from droneshield.sim.swarms import SwarmSpec, formation_offsets, make_swarm

DT = 0.1
SINGLE = [c for c in INTENT_CLASSES if c != "SWARM_COORDINATION"]


def _fly(plans, duration, beaufort, seed=0):
    k = round(duration / DT) + 1
    g = np.random.default_rng(seed).standard_normal((len(plans), k, 3))
    return integrate(plans, duration, DT, beaufort_gust_sigma_mps(beaufort), g)


@pytest.mark.parametrize("intent", SINGLE)
def test_kinematic_bounds_are_never_exceeded_even_in_strong_wind(intent):
    plans = [make_plan(intent, np.random.default_rng([1, i]), 90.0)[0] for i in range(12)]
    tr = _fly(plans, 90.0, beaufort=5)
    lim = LIMITS[intent]
    for i in range(len(plans)):
        m = tr.alive[i]
        v = tr.velocity[i, m]
        vh = np.hypot(v[:, 0], v[:, 1])
        assert vh.max() <= lim.v_max_mps * (1 + 1e-9)
        assert v[:, 2].max() <= lim.climb_max_mps * (1 + 1e-9)
        assert v[:, 2].min() >= -lim.descent_max_mps * (1 + 1e-9)
        dv = np.diff(v, axis=0) / DT
        assert np.hypot(dv[:, 0], dv[:, 1]).max() <= lim.a_max_mps2 * (1 + 1e-9)
        assert np.abs(dv[:, 2]).max() <= lim.az_max_mps2 * (1 + 1e-9)
        # course changes above hover speed: at most min(turn rate, a_max / v) per step
        hd = np.arctan2(v[:, 0], v[:, 1])
        dh = np.abs(np.angle(np.exp(1j * np.diff(hd))))
        moving = vh[:-1] >= HOVER_SPEED_MPS
        bound = np.minimum(np.radians(lim.turn_rate_max_dps), lim.a_max_mps2 / np.maximum(vh[:-1], 1e-9)) * DT
        assert np.all(dh[moving] <= bound[moving] + 1e-9)


def test_wind_perturbs_the_motion_and_calm_air_does_not():
    plan = make_plan("CIVILIAN_DELIVERY", np.random.default_rng(3), 90.0)[0]
    calm = _fly([plan], 90.0, beaufort=0)
    windy = _fly([plan], 90.0, beaufort=4)
    hold = (calm.t_s > 40) & (calm.t_s < 60)  # mid-hover
    calm_speed = np.linalg.norm(calm.velocity[0, hold], axis=1)
    windy_speed = np.linalg.norm(windy.velocity[0, hold], axis=1)
    assert calm_speed.max() < 0.01  # settled hover: only the decaying braking transient
    assert windy_speed.mean() > 0.05
    assert beaufort_gust_sigma_mps(0) == 0.0 and beaufort_gust_sigma_mps(5) > beaufort_gust_sigma_mps(2)
    with pytest.raises(ValueError):
        beaufort_gust_sigma_mps(6)


def test_attack_vector_commits_and_dives_onto_its_asset():
    ctx = PlanContext(asset_ids=("A1",), asset_positions=((100.0, -50.0, 0.0),))
    made = [make_plan("ATTACK_VECTOR", np.random.default_rng([4, i]), 80.0, ctx) for i in range(5)]
    assert all(tgt == "A1" for _, tgt in made)
    tr = _fly([plan for plan, _ in made], 100.0, beaufort=3)
    for i in range(5):
        m = tr.alive[i]
        p, v, t = tr.position[i, m], tr.velocity[i, m], tr.t_s[m]
        # impact: the trajectory ends a few metres above the asset, about when planned
        assert np.hypot(*(p[-1, :2] - (100.0, -50.0))) < 5.0
        assert 5.0 <= p[-1, 2] <= 10.0
        assert abs(t[-1] - 80.0) < 10.0
        st = trajectory_stats(t, p, v, target_xy_m=(100.0, -50.0))
        assert st.commit_heading_var_dps < 8.0
        assert st.commit_descent_m > 0 and st.commit_closing
        assert st.linearity > 0.92


def test_trajectory_statistics_of_hand_made_paths():
    t = np.arange(0, 60.01, DT)
    # straight at 5 m/s then hover: linearity 1, hover ratio = hover share, no turning
    v = np.where((t < 30)[:, None], [5.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    p = np.cumsum(v * DT, axis=0) + [0.0, 0.0, 50.0]
    st = trajectory_stats(t, p, v)
    assert st.linearity == pytest.approx(1.0)
    assert st.hover_ratio == pytest.approx(np.mean(t >= 30))
    assert st.speed_mps == pytest.approx(5.0)
    assert st.heading_var_dps == pytest.approx(0.0, abs=1e-9)
    # a full circle: net displacement 0 -> linearity ~ 0; a steady turn has no heading-rate spread
    w = 2 * np.pi / 60.0
    pc = np.stack([np.sin(w * t) * 50, np.cos(w * t) * 50, np.full_like(t, 80.0)], axis=1)
    vc = np.stack([np.cos(w * t) * 50 * w, -np.sin(w * t) * 50 * w, np.zeros_like(t)], axis=1)
    sc = trajectory_stats(t, pc, vc)
    assert sc.linearity < 0.01
    assert sc.heading_var_dps < 1e-6


def test_swarm_members_hold_their_wedge_slots_and_fly_synchronised():
    ctx = PlanContext()
    spec = SwarmSpec(id="S1", size=7, formation="wedge", collective_intent="reconnaissance", spacing_m=20.0)
    members = make_swarm(spec, np.random.default_rng(5), 90.0, ctx, first_index=0)
    assert [m.role for m in members].count("leader") == 1
    tr = _fly([m.plan for m in members], 90.0, beaufort=2)
    k = int(60 / DT)
    for j, m in enumerate(members[1:], start=1):
        want = tr.position[0, k] + m.plan.slot.offset_at(np.array([60.0]))[0]
        assert np.linalg.norm(tr.position[j, k] - want) < 3.0
    sync = heading_sync_deg(tr.velocity, tr.alive)
    assert np.all(sync < TABLE_B1["SWARM_COORDINATION"]["heading_sync_deg"][1])


@pytest.mark.parametrize("formation", ["column", "wedge", "diamond", "encirclement", "random", "distributed"])
def test_formation_slots_are_distinct_and_spaced(formation):
    off = formation_offsets(formation, 12, 20.0, np.random.default_rng(0))
    assert off.shape == (12, 2) and np.allclose(off[0], 0.0)
    d = np.hypot(*(off[:, None, :] - off[None, :, :]).transpose(2, 0, 1))
    assert d[~np.eye(12, dtype=bool)].min() > 0.5 * 20.0 * (0.7 if formation == "random" else 1.0)


def test_swarm_formation_transition_moves_slots_slowly():
    spec = SwarmSpec(id="S", size=6, formation="wedge", collective_intent="search_pattern", spacing_m=20.0,
                     transitions=((30.0, "column"),))
    members = make_swarm(spec, np.random.default_rng(6), 120.0, PlanContext(), first_index=0)
    m = members[3]
    assert m.formation_at(np.array([10.0, 31.0]))[1] == "column"
    t = np.arange(0, 120, DT)
    off = m.plan.slot.offset_at(t)
    rel_speed = np.linalg.norm(np.diff(off, axis=0), axis=1) / DT
    assert rel_speed.max() <= 1.0 + 1e-9
    assert np.linalg.norm(off[-1] - off[0]) > 10.0


def test_swarm_size_and_names_are_validated():
    with pytest.raises(ValueError, match="size"):
        SwarmSpec(id="S", size=31)
    with pytest.raises(ValueError, match="formation"):
        SwarmSpec(id="S", size=5, formation="blob")


def test_table_b1_report_on_a_small_sample_puts_every_class_median_inside_its_ranges():
    rep = kinematics_report(n=8, seed=11, beaufort=3.0)
    assert set(rep) == set(INTENT_CLASSES)
    for intent in SINGLE:
        s, rng = rep[intent]["stats"], TABLE_B1[intent]
        assert rng["speed_mps"][0] <= s["speed_mps"]["median"] <= rng["speed_mps"][1]
        assert rng["linearity"][0] <= s["linearity"]["median"] <= rng["linearity"][1]
        assert rng["hover_ratio"][0] <= s["hover_ratio"]["median"] <= rng["hover_ratio"][1]
        assert rng["heading_var_dps"][0] <= s["heading_var_dps"]["median"] <= rng["heading_var_dps"][1]
        assert rng["altitude_m"][0] <= s["alt_min_m"]["median"] and s["alt_max_m"]["median"] <= rng["altitude_m"][1]
        assert 0.0 <= rep[intent]["inside_all_pct"] <= 100.0
    assert rep["SWARM_COORDINATION"]["stats"]["heading_sync_deg"]["median"] <= 2.0
