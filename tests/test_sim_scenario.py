"""Scenarios: YAML loading and its errors, every shipped scenario, determinism, the CLI."""
import json
import subprocess
import sys

import numpy as np
import pytest
from droneshield.core import formats
from droneshield.sim.intents import LIMITS
from droneshield.sim.scenario import (
    ScenarioError,
    load_scenario,
    named_scenarios,
    simulate,
)

REQUIRED = {"default", "attack", "swarm-wedge-10", "passive-only", "saturation-300"}

SITE_YAML = """
site:
  assets: [{id: A1, position: [0, 0, 0], radius_m: 100}]
  sensors:
    - {id: rad1, type: radar, position: [0, 0, 5], sigma_az_deg: 1.0, sigma_el_deg: 1.0, sigma_range_m: 5.0,
       p_detect: 0.9, clutter_per_scan: 1.0, max_range_m: 3000, scan_period_s: 1.0}
"""


def test_the_required_scenarios_are_shipped():
    assert REQUIRED <= set(named_scenarios())


@pytest.mark.parametrize("name", sorted(REQUIRED | {"radar", "crossing-wedge"}))
def test_each_named_scenario_builds_and_simulates(name):
    sc = load_scenario(name).with_duration(6.0)
    res = simulate(sc, seed=1)
    truth = res.truth
    assert truth and res.detections
    assert {t.id for t in truth} == set(res.object_ids)
    assert [d.id for d in res.detections] == list(range(len(res.detections)))
    times = [d.t for d in res.detections]
    assert times == sorted(times) and max(times) <= 6.0
    sensor_ids = set(res.site.sensor_ids)
    assert {d.sensor for d in res.detections} <= sensor_ids
    # clutter only in detections: every truth_id names a real object or is None
    assert {d.extra["truth_id"] for d in res.detections} <= set(res.object_ids) | {None}


def test_passive_only_has_no_range_or_image_sensors_and_wide_baselines():
    site = load_scenario("passive-only").site
    types = sorted(s.type for s in site.sensors)
    assert types == ["acoustic", "acoustic", "rf", "rf", "rf"]
    assert all(not s.measures_elevation for s in site.sensors if s.type == "rf")
    rf = np.array([s.position for s in site.sensors if s.type == "rf"])
    base = np.linalg.norm(rf[:, None] - rf[None], axis=-1)
    assert base[~np.eye(3, dtype=bool)].min() >= 400.0


def test_saturation_scenario_is_fast_and_scales_to_a_thousand_targets():
    import time

    sc = load_scenario("saturation-300").with_duration(20.0)
    t0 = time.perf_counter()
    res = simulate(sc, seed=0)
    elapsed = time.perf_counter() - t0
    assert sum(m["kind"] == "drone" for m in res.object_meta) == 300
    assert elapsed < 20.0  # seconds for 300 drones x 20 s at 10 Hz plus all sensors (2 shared cores)
    big = load_scenario("saturation-300").with_targets(1000).with_duration(3.0)
    assert sum(m["kind"] == "drone" for m in simulate(big).object_meta) == 1000


def test_same_seed_gives_identical_output_and_another_seed_does_not():
    sc = load_scenario("default").with_duration(10.0)
    a, b, c = simulate(sc, seed=7), simulate(sc, seed=7), simulate(sc, seed=8)
    da = [formats.detection_to_dict(d) for d in a.detections]
    assert da == [formats.detection_to_dict(d) for d in b.detections]
    assert [formats.truth_to_dict(t) for t in a.truth] == [formats.truth_to_dict(t) for t in b.truth]
    assert da != [formats.detection_to_dict(d) for d in c.detections]


def test_swarm_truth_carries_swarm_labels_and_respects_the_swarm_limits():
    res = simulate(load_scenario("swarm-wedge-10").with_duration(60.0), seed=2)
    rows = [t for t in res.truth if t.swarm == "S1"]
    assert {t.intent for t in rows} == {"SWARM_COORDINATION"}
    assert {t.collective_intent for t in rows} == {"coordinated_attack"}
    assert {t.formation for t in rows if t.t < 49.9} == {"wedge"}
    assert {t.formation for t in rows if t.t > 50.1} == {"diamond"}
    assert {t.extra["role"] for t in rows} >= {"leader", "striker"}
    v = np.array([t.velocity for t in rows])
    assert np.hypot(v[:, 0], v[:, 1]).max() <= LIMITS["SWARM_COORDINATION"].v_max_mps + 1e-9


def _write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_yaml_scenario_file_loads(tmp_path):
    path = _write(tmp_path, "name: mine\nduration_s: 5\n" + SITE_YAML +
                  "objects:\n  - {kind: drone, intent: ATTACK_VECTOR, target_asset: A1}\n  - {kind: bird}\n")
    sc = load_scenario(path)
    assert sc.name == "mine" and sc.duration_s == 5.0 and len(sc.objects) == 2
    res = simulate(sc, seed=0)
    assert {m["kind"] for m in res.object_meta} == {"drone", "bird"}


def test_bad_yaml_fields_are_all_reported_with_file_and_field(tmp_path):
    path = _write(tmp_path, "duration_s: -3\nwindspeed: 4\n" + SITE_YAML +
                  "objects:\n  - {kind: drone, intent: FLYING_FAST}\n  - {kind: drone, target_asset: B9}\n"
                  "swarms:\n  - {id: S1, size: 40, formation: blob}\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    for needle in ("duration_s: must be > 0", "windspeed: unknown field", "objects[0].intent",
                   "FLYING_FAST", "objects[1].target_asset", "swarms[0].size", "swarms[0].formation"):
        assert needle in msg
    assert all(p.startswith(path) for p in err.value.problems)


def test_malformed_yaml_names_the_line(tmp_path):
    path = _write(tmp_path, "name: x\nobjects: [\n  {kind: drone\n")
    with pytest.raises(ScenarioError, match=r"line \d+: not valid YAML"):
        load_scenario(path)


def test_unknown_scenario_name_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        load_scenario("nope")


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "droneshield", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300, check=False)


def test_simulate_command_writes_valid_files_byte_identical_for_a_seed(tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"o{k}"
        r = _cli("simulate", "--scenario", "attack", "--seed", "4", "--duration", "8", "--out", str(out))
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith("simulated attack seed 4") and r.stdout.count("\n") == 1
        outs.append(out)
    for name in ("site.json", "detections.jsonl", "truth.jsonl"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes()
    site = formats.read_site(str(outs[0] / "site.json"))
    dets = formats.read_detections(str(outs[0] / "detections.jsonl"), site=site)
    truth = formats.read_truth(str(outs[0] / "truth.jsonl"))
    assert dets.issues == [] and truth.issues == [] and dets.records and truth.records


def test_simulate_command_reports_a_bad_scenario_without_a_traceback(tmp_path):
    path = _write(tmp_path, "duration_s: nope\n" + SITE_YAML)
    r = _cli("simulate", "--scenario", path, "--out", str(tmp_path / "o"))
    assert r.returncode == 1
    assert "duration_s: expected a finite number" in r.stderr and "Traceback" not in r.stderr


def test_report_kinematics_command_prints_json():
    r = _cli("report", "kinematics", "--n", "3", "--seed", "1", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["n"] == 3 and set(doc["classes"]) >= {"ATTACK_VECTOR", "SWARM_COORDINATION"}
    assert "inside_all_pct" in doc["classes"]["CIVILIAN_DELIVERY"]


def test_site_errors_inside_a_scenario_name_the_sensor_field(tmp_path):
    path = _write(tmp_path, "site:\n  assets: [{id: A1, position: [0, 0, 0], radius_m: 100}]\n  sensors:\n"
                  "    - {id: rf1, type: rf, position: [0, 0, 5], p_detect: 1.5}\n"
                  "    - {id: rf1, type: radar, position: [0, 0]}\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert "site.sensors[0].sigma_az_deg" in msg and "site.sensors[0].p_detect" in msg
    assert "site.sensors[1].position" in msg and "duplicate id 'rf1'" in msg


def test_simulated_site_states_its_operating_conditions_so_fusion_knows_night():
    from dataclasses import replace

    from droneshield.fusion.evidence import site_is_night

    sc = load_scenario("passive-only").with_duration(2.0)
    res = simulate(sc, seed=1)
    env = res.site.extra["environment"]
    assert env == {"time_of_day": sc.environment.time_of_day, "weather": sc.environment.weather,
                   "acoustic_noise": sc.environment.acoustic_noise}
    assert site_is_night(res.site, 0.0) is (sc.environment.time_of_day == "night")
    # It survives site.json, and a site that already states its conditions keeps them.
    assert formats.site_from_dict(formats.site_to_dict(res.site)).extra["environment"] == env
    told = replace(sc, site=replace(sc.site, extra={"time_of_day_h": 14.0}))
    assert simulate(told, seed=1).site.extra == {"time_of_day_h": 14.0}
