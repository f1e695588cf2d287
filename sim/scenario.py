"""Scenarios: what is simulated, loaded from YAML; ``simulate`` runs one.

Frame and units: ENU metres about the site origin (z = altitude AGL), time s.

A scenario file (YAML) has::

    name: default
    duration_s: 90          # run length
    dt_s: 0.1               # truth sampling (10 Hz)
    seed: 0                 # default seed (the CLI's --seed overrides it)
    area_radius_m: 1200     # where objects without an explicit start begin
    environment: {wind_beaufort: 2, time_of_day: day, weather: clear, acoustic_noise: suburban}
    site: {...}             # exactly the site.json layout (sensors, assets, origin)
    objects:                # single objects or groups of them
      - {kind: drone, intent: ATTACK_VECTOR, target_asset: A1, rf_link: fhss}
      - {kind: drone, intent: random, count: 300, scalable: true}
      - {kind: aircraft, callsign: RWD101, icao24: 3c4b26}
      - {kind: bird, count: 2}
    swarms:
      - {id: S1, size: 10, formation: wedge, collective_intent: coordinated_attack,
         spacing_m: 20, target_asset: A1, transitions: [{t_s: 40, formation: column}]}

Object keys: ``kind`` (drone | aircraft | bird), ``count`` (default 1), ``intent``
(one of the five single-drone BICE classes or ``random``), ``target_asset``,
``rf_link`` (standard | fhss | none; drawn per intent when absent), ``start``
[e, n, u], ``start_s``, ``size_m``, ``id`` (prefix), ``callsign``/``icao24``
(aircraft), ``scalable`` (this group's count is what ``--targets`` sets).
Every problem in a file is reported with the file and the field path.
"""
from __future__ import annotations

import importlib.resources
import io
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import yaml
from droneshield.core.formats import FormatError, site_from_dict
from droneshield.core.formats.common import open_text_file, stdin_text, undecodable
from droneshield.core.types import Detection, Site, TruthState

from .confusers import aircraft_plan, bird_plan
from .environment import Environment
from .intents import INTENT_CLASSES, PlanContext, make_plan
from .kinematics import Trajectories, beaufort_gust_sigma_mps, integrate
from .sensors import ObjectInfo, acoustic_half_range_m, simulate_sensor
from .swarms import COLLECTIVE_INTENTS, FORMATIONS, SwarmSpec, make_swarm

__all__ = [
    "ObjectSpec",
    "Scenario",
    "ScenarioError",
    "SimResult",
    "load_scenario",
    "named_scenarios",
    "scenario_from_dict",
    "simulate",
]

KINDS = ("drone", "aircraft", "bird")
RF_LINKS = ("standard", "fhss", "none")
SINGLE_INTENTS = tuple(c for c in INTENT_CLASSES if c != "SWARM_COORDINATION")
# Probability of each RF link per intent (standard, fhss, none): hobby and commercial
# drones use standard links; hostile ones hop frequencies or fly autonomously on GPS.
_RF_LINK_P = {
    "CIVILIAN_DELIVERY": (0.9, 0.1, 0.0),
    "AERIAL_PHOTOGRAPHY": (0.9, 0.1, 0.0),
    "PERIM_SURVEILLANCE": (0.5, 0.5, 0.0),
    "AREA_RECONNAISSANCE": (0.3, 0.6, 0.1),
    "ATTACK_VECTOR": (0.2, 0.5, 0.3),
    "SWARM_COORDINATION": (0.1, 0.6, 0.3),
}


class ScenarioError(ValueError):
    """Every problem of a scenario file, one ``file: field: message`` per line."""

    def __init__(self, problems: Sequence[str], source: str = "<scenario>"):
        self.problems = [f"{source}: {p}" for p in problems]
        super().__init__("invalid scenario:\n  " + "\n  ".join(self.problems))


@dataclass(frozen=True)
class ObjectSpec:
    """One entry of ``objects`` (see the module doc)."""

    kind: str
    count: int = 1
    intent: str | None = None
    target_asset: str | None = None
    rf_link: str | None = None
    start: tuple[float, float, float] | None = None
    start_s: float = 0.0
    size_m: float | None = None
    id: str | None = None
    callsign: str | None = None
    icao24: str | None = None
    scalable: bool = False


@dataclass(frozen=True)
class Scenario:
    """A runnable scenario: site, objects, swarms, environment, timing."""

    name: str
    site: Site
    duration_s: float = 90.0
    dt_s: float = 0.1
    seed: int = 0
    area_radius_m: float = 1200.0
    environment: Environment = field(default_factory=Environment)
    objects: tuple[ObjectSpec, ...] = ()
    swarms: tuple[SwarmSpec, ...] = ()
    extra: dict = field(default_factory=dict, compare=False)

    def with_targets(self, n: int) -> Scenario:
        """The same scenario with the ``scalable`` object group resized to ``n`` drones."""
        if not any(o.scalable for o in self.objects):
            raise ValueError(f"scenario {self.name!r} has no scalable object group (scalable: true)")
        objs = tuple(replace(o, count=int(n)) if o.scalable else o for o in self.objects)
        return replace(self, objects=objs)

    def with_duration(self, duration_s: float) -> Scenario:
        return replace(self, duration_s=float(duration_s))


@dataclass
class SimResult:
    """Output of :func:`simulate`: the site, detections (time order, ids 0..n-1),
    truth rows (time then object order), and the raw arrays behind them."""

    site: Site
    detections: list[Detection]
    trajectories: Trajectories
    object_ids: list[str]
    object_meta: list[dict]
    _truth: list[TruthState] | None = None

    def iter_truth(self) -> Iterator[TruthState]:
        """Truth rows (time, then object order) generated on the fly."""
        return _iter_truth_rows(self.trajectories, self.object_meta)

    @property
    def truth(self) -> list[TruthState]:
        """All truth rows as a list (built on first use; large runs should stream ``iter_truth``)."""
        if self._truth is None:
            self._truth = list(self.iter_truth())
        return self._truth

    def summary(self) -> dict:
        per_sensor: dict = {}
        for d in self.detections:
            per_sensor[d.sensor] = per_sensor.get(d.sensor, 0) + 1
        kinds: dict = {}
        for m in self.object_meta:
            kinds[m["kind"]] = kinds.get(m["kind"], 0) + 1
        return {"objects": len(self.object_ids), "kinds": kinds, "sensors": len(self.site.sensors),
                "detections": len(self.detections), "per_sensor": per_sensor,
                "truth_rows": int(self.trajectories.alive.sum())}


# ----------------------------------------------------------------- loading
_TOP = {"name", "duration_s", "dt_s", "seed", "area_radius_m", "environment", "site", "objects", "swarms",
        "description"}
_OBJ = {"kind", "count", "intent", "target_asset", "rf_link", "start", "start_s", "size_m", "id", "callsign",
        "icao24", "scalable"}
_SWARM = {"id", "size", "formation", "collective_intent", "spacing_m", "target_asset", "transitions", "speed_mps",
          "start", "start_s"}
_ENV = {"wind_beaufort", "time_of_day", "weather", "acoustic_noise"}


def _num(problems, path, v, lo=None, hi=None, integer=False, positive=False):
    ok_type = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok_type or not np.isfinite(v):
        problems.append(f"{path}: expected {'an integer' if integer else 'a finite number'}, got {v!r}")
        return False
    if positive and not v > 0:
        problems.append(f"{path}: must be > 0, got {v!r}")
        return False
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        problems.append(f"{path}: must be in [{lo}, {hi}], got {v!r}")
        return False
    return True


def _choice(problems, path, v, allowed):
    if v not in allowed:
        problems.append(f"{path}: expected one of {list(allowed)}, got {v!r}")
        return False
    return True


def _vec3(problems, path, v):
    if not (isinstance(v, (list, tuple)) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                                  and np.isfinite(x) for x in v)):
        problems.append(f"{path}: expected [e, n, u] metres, got {v!r}")
        return False
    return True


def _unknown(problems, path, d, known):
    for k in d:
        if k not in known:
            problems.append(f"{path}{k}: unknown field (expected one of {sorted(known)})")


def scenario_from_dict(doc: Any, source: str = "<scenario>") -> Scenario:
    """Validate a parsed scenario document and build the :class:`Scenario`.

    Raises :class:`ScenarioError` listing every problem with its field path.
    """
    p: list[str] = []
    if not isinstance(doc, dict):
        raise ScenarioError([f"top level: expected a mapping, got {type(doc).__name__}"], source)
    _unknown(p, "", doc, _TOP)
    name = doc.get("name", os.path.splitext(os.path.basename(source))[0])
    if not isinstance(name, str):
        p.append(f"name: expected a string, got {name!r}")
    for key, kw in (("duration_s", {"positive": True}), ("dt_s", {"positive": True}),
                    ("area_radius_m", {"positive": True}), ("seed", {"integer": True, "lo": 0})):
        if key in doc:
            _num(p, key, doc[key], **kw)
    env = doc.get("environment", {}) or {}
    if not isinstance(env, dict):
        p.append("environment: expected a mapping")
        env = {}
    _unknown(p, "environment.", env, _ENV)
    if "wind_beaufort" in env:
        _num(p, "environment.wind_beaufort", env["wind_beaufort"], lo=0, hi=5)
    for key, allowed in (("time_of_day", ("day", "night")), ("weather", ("clear", "rain", "fog")),
                         ("acoustic_noise", ("rural", "suburban", "urban"))):
        if key in env:
            _choice(p, f"environment.{key}", env[key], allowed)
    site = None
    if "site" not in doc:
        p.append("site: missing (the site.json layout: sensors, assets, origin)")
    else:
        try:
            site = site_from_dict(doc["site"], source=f"{source}: site")
        except FormatError as exc:
            p.extend(f"site.{getattr(i, 'field', '')}: {getattr(i, 'message', i)}" for i in exc.issues)
    asset_ids = [a.id for a in site.assets] if site is not None else []
    objects = []
    for i, o in enumerate(doc.get("objects", []) or []):
        path = f"objects[{i}]."
        if not isinstance(o, dict):
            p.append(f"objects[{i}]: expected a mapping, got {o!r}")
            continue
        n0 = len(p)
        _unknown(p, path, o, _OBJ)
        _choice(p, path + "kind", o.get("kind"), KINDS)
        if "count" in o:
            _num(p, path + "count", o["count"], lo=0, hi=100000, integer=True)
        if o.get("kind") == "drone" or "intent" in o:
            _choice(p, path + "intent", o.get("intent", "random"), SINGLE_INTENTS + ("random",))
        if "rf_link" in o:
            _choice(p, path + "rf_link", o["rf_link"], RF_LINKS)
        if "target_asset" in o and o["target_asset"] not in asset_ids:
            p.append(f"{path}target_asset: {o['target_asset']!r} is not a site asset {asset_ids}")
        if "start" in o:
            _vec3(p, path + "start", o["start"])
        for key in ("start_s",):
            if key in o:
                _num(p, path + key, o[key], lo=0)
        if "size_m" in o:
            _num(p, path + "size_m", o["size_m"], positive=True)
        if len(p) == n0:
            kw = {k: o[k] for k in _OBJ if k in o}
            if "start" in kw:
                kw["start"] = tuple(float(x) for x in kw["start"])
            objects.append(ObjectSpec(**kw))
    swarms = []
    for i, s in enumerate(doc.get("swarms", []) or []):
        path = f"swarms[{i}]."
        if not isinstance(s, dict):
            p.append(f"swarms[{i}]: expected a mapping, got {s!r}")
            continue
        n0 = len(p)
        _unknown(p, path, s, _SWARM)
        if not isinstance(s.get("id"), str):
            p.append(f"{path}id: expected a string, got {s.get('id')!r}")
        if _num(p, path + "size", s.get("size"), integer=True) and not 2 <= s["size"] <= 30:
            p.append(f"{path}size: must be 2..30, got {s['size']!r}")
        if "formation" in s:
            _choice(p, path + "formation", s["formation"], FORMATIONS)
        if "collective_intent" in s:
            _choice(p, path + "collective_intent", s["collective_intent"], COLLECTIVE_INTENTS)
        if "spacing_m" in s:
            _num(p, path + "spacing_m", s["spacing_m"], positive=True)
        if "speed_mps" in s:
            _num(p, path + "speed_mps", s["speed_mps"], lo=1, hi=20)
        if "target_asset" in s and s["target_asset"] not in asset_ids:
            p.append(f"{path}target_asset: {s['target_asset']!r} is not a site asset {asset_ids}")
        if "start" in s:
            _vec3(p, path + "start", s["start"])
        for j, tr in enumerate(s.get("transitions", []) or []):
            if not (isinstance(tr, dict) and set(tr) == {"t_s", "formation"}):
                p.append(f"{path}transitions[{j}]: expected {{t_s, formation}}, got {tr!r}")
            else:
                _num(p, f"{path}transitions[{j}].t_s", tr["t_s"], lo=0)
                _choice(p, f"{path}transitions[{j}].formation", tr["formation"], FORMATIONS)
        if len(p) == n0:
            kw = {k: s[k] for k in _SWARM if k in s}
            kw["transitions"] = tuple((float(t["t_s"]), t["formation"]) for t in kw.get("transitions", ()) or ())
            if "start" in kw:
                kw["start"] = tuple(float(x) for x in kw["start"])
            swarms.append(SwarmSpec(**kw))
    if p:
        raise ScenarioError(p, source)
    if not site.assets:
        raise ScenarioError(["site.assets: at least one protected asset is needed"], source)
    environment = Environment(**{k: (float(v) if k == "wind_beaufort" else v) for k, v in env.items()})
    return Scenario(name=name, site=site, duration_s=float(doc.get("duration_s", 90.0)),
                    dt_s=float(doc.get("dt_s", 0.1)), seed=int(doc.get("seed", 0)),
                    area_radius_m=float(doc.get("area_radius_m", 1200.0)), environment=environment,
                    objects=tuple(objects), swarms=tuple(swarms), extra={"description": doc.get("description")})


def named_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``droneshield.sim/scenarios``."""
    root = importlib.resources.files("droneshield.sim") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def load_scenario(name_or_path: str) -> Scenario:
    """A shipped scenario by name, or a scenario YAML file by path (``-`` for stdin)."""
    if name_or_path == "-":
        text, source = stdin_text().read(), "<stdin>"
    elif os.path.exists(name_or_path):
        with open_text_file(name_or_path) as fh:
            text, source = fh.read(), name_or_path
    else:
        res = importlib.resources.files("droneshield.sim") / "scenarios" / f"{name_or_path}.yaml"
        if not res.is_file():
            raise ValueError(f"unknown scenario {name_or_path!r}: not a file, and not one of {named_scenarios()}")
        text, source = res.read_text(encoding="utf-8"), f"{name_or_path}.yaml"
    bad = undecodable(text)
    if bad is not None:
        raise ScenarioError([f"line {bad[0]}: not valid UTF-8: byte 0x{bad[2]:02x} at column {bad[1]}"], source)
    try:
        doc = yaml.safe_load(io.StringIO(text))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "?"
        raise ScenarioError([f"{where}: not valid YAML: {getattr(exc, 'problem', exc)}"], source) from None
    return scenario_from_dict(doc, source)


# ---------------------------------------------------------------- simulate
_SIZE_M = {"drone": (0.3, 0.6), "aircraft": (9.0, 16.0), "bird": (0.3, 1.0)}


def _ss(seed: int, *keys: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), *keys]))


def simulate(scenario: Scenario, seed: int | None = None) -> SimResult:
    """Run ``scenario`` (with ``seed``, default the scenario's): truth and detections.

    Randomness comes from independent streams keyed by (seed, role, index): object
    ``i`` draws its plan and gusts from (seed, 0, i), sensor ``j`` its scans from
    (seed, 1, j); so the same scenario and seed give identical output.
    """
    seed = scenario.seed if seed is None else int(seed)
    site = scenario.site
    ctx0 = PlanContext(tuple(a.id for a in site.assets), tuple(tuple(a.position) for a in site.assets),
                       scenario.area_radius_m)
    T, dt = scenario.duration_s, scenario.dt_s
    plans, meta = [], []
    numbering: dict = {}
    obj_index = 0
    for spec_i, o in enumerate(scenario.objects):
        for c in range(o.count):
            rng = _ss(seed, 0, obj_index)
            ctx = replace(ctx0, start=o.start, target_asset=o.target_asset)
            life = T - o.start_s
            m = {"kind": o.kind, "intent": None, "target_asset": None, "swarm": None, "formation": None,
                 "collective_intent": None, "extra": {}}
            prefix = o.id or {"drone": "D", "aircraft": "AC", "bird": "B"}[o.kind]
            if o.id is not None and o.count == 1:
                m["id"] = prefix
            else:
                numbering[prefix] = numbering.get(prefix, 0) + 1
                m["id"] = f"{prefix}{numbering[prefix]}"
            if o.kind == "drone":
                intent = o.intent or "random"
                if intent == "random":
                    intent = SINGLE_INTENTS[int(rng.integers(len(SINGLE_INTENTS)))]
                plan, tgt = make_plan(intent, rng, life, ctx)
                link = o.rf_link or RF_LINKS[int(rng.choice(3, p=_RF_LINK_P[intent]))]
                m.update(intent=intent, target_asset=tgt)
                m["extra"]["rf_link"] = link
            elif o.kind == "bird":
                plan = bird_plan(rng, life, ctx)
                m["extra"]["rf_link"] = "none"
            else:
                plan = aircraft_plan(rng, life, ctx)
                m["extra"].update(rf_link="none", icao24=o.icao24 or f"{int(rng.integers(0x100000, 0xFFFFFF)):06x}",
                                  callsign=o.callsign or f"CAL{int(rng.integers(100, 999))}")
            lo, hi = _SIZE_M[o.kind]
            m["extra"]["size_m"] = float(o.size_m if o.size_m is not None else rng.uniform(lo, hi))
            plans.append(replace(plan, start_s=o.start_s))
            meta.append(m)
            obj_index += 1
    for s_i, sw in enumerate(scenario.swarms):
        rng = _ss(seed, 2, s_i)
        members = make_swarm(sw, rng, T - sw.start_s, ctx0, first_index=len(plans))
        link_rng = _ss(seed, 3, s_i)
        for k, mem in enumerate(members):
            plans.append(mem.plan)
            meta.append({"kind": "drone", "intent": "SWARM_COORDINATION", "target_asset": mem.target_asset,
                         "swarm": sw.id, "formation": mem.formations[0], "schedule": mem,
                         "collective_intent": sw.collective_intent,
                         "id": f"{sw.id}-{k + 1}",
                         "extra": {"rf_link": RF_LINKS[int(link_rng.choice(3, p=_RF_LINK_P['SWARM_COORDINATION']))],
                                   "role": mem.role, "group": mem.group,
                                   "size_m": float(link_rng.uniform(*_SIZE_M["drone"]))}})
    n = len(plans)
    k_steps = round(T / dt) + 1
    gust = np.empty((n, k_steps, 3))
    for i in range(n):
        gust[i] = _ss(seed, 4, i).standard_normal((k_steps, 3))
    traj = integrate(plans, T, dt, beaufort_gust_sigma_mps(scenario.environment.wind_beaufort), gust)

    ids = np.array([m["id"] for m in meta], dtype=object)
    if len(set(ids)) != len(ids):
        raise ValueError(f"scenario {scenario.name!r}: duplicate object ids {sorted({x for x in ids if list(ids).count(x) > 1})}")

    info = ObjectInfo(ids=ids, kind=np.array([m["kind"] for m in meta], dtype=object),
                      rf_link=np.array([m["extra"]["rf_link"] for m in meta], dtype=object),
                      size_m=np.array([m["extra"]["size_m"] for m in meta], float),
                      icao24=np.array([m["extra"].get("icao24") for m in meta], dtype=object),
                      callsign=np.array([m["extra"].get("callsign") for m in meta], dtype=object))
    raw = []
    for j, sensor in enumerate(site.sensors):
        for r in simulate_sensor(sensor, traj, info, scenario.environment, T, _ss(seed, 1, j), site.origin):
            raw.append((r.t, j, r))
    raw.sort(key=lambda x: (x[0], x[1]))
    detections = []
    for i, (t, j, r) in enumerate(raw):
        f = dict(r.fields)
        detections.append(Detection(t=round(t, 6), sensor=site.sensors[j].id, id=i, extra={"truth_id": r.truth_id},
                                    **f))
    return SimResult(site=_site_with_environment(site, scenario.environment), detections=detections,
                     trajectories=traj, object_ids=list(ids), object_meta=meta)


def _site_with_environment(site: Site, env) -> Site:
    """The site as an operator knows it: ``extra["environment"]`` gets the scenario's time of day,
    weather and acoustic noise (operating conditions, not truth), unless the site already states them.

    Downstream layers read night from it (``fusion.evidence.site_is_night``); wind is left out.
    Each acoustic array that does not state its ``pd_half_range_m`` gets the one the
    ambient noise gives it (``sim.sensors.acoustic_half_range_m``: the reach an operator
    calibrates for the conditions), so the tracker's detection probability is the
    simulator's.
    """
    sensors = tuple(
        replace(s, pd_half_range_m=acoustic_half_range_m(s, env)) if s.type == "acoustic" and s.pd_half_range_m is None else s
        for s in site.sensors)
    if sensors != site.sensors:
        site = replace(site, sensors=sensors)
    extra = dict(site.extra or {})
    if "environment" in extra or "time_of_day" in extra or "time_of_day_h" in extra:
        return site
    extra["environment"] = {"time_of_day": env.time_of_day, "weather": env.weather,
                            "acoustic_noise": env.acoustic_noise}
    return replace(site, extra=extra)


def _iter_truth_rows(traj: Trajectories, meta: list[dict]) -> Iterator[TruthState]:
    t = np.round(traj.t_s, 6)
    # formation per object and time: swarm members follow their formation schedule
    forms = [m["schedule"].formation_at(t) if m.get("schedule") is not None else None for m in meta]
    for k in range(t.size):
        alive = np.flatnonzero(traj.alive[:, k])
        P, V = traj.position[alive, k], traj.velocity[alive, k]
        for a, p, v in zip(alive, P.tolist(), V.tolist()):
            m = meta[a]
            form = str(forms[a][k]) if forms[a] is not None else m["formation"]
            yield TruthState(t=float(t[k]), id=m["id"], position=tuple(p), velocity=tuple(v), kind=m["kind"],
                             intent=m["intent"], swarm=m["swarm"], formation=form,
                             collective_intent=m["collective_intent"], target_asset=m["target_asset"],
                             extra=m["extra"])
