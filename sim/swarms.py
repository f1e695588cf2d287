"""Swarms of 2-30 drones: formations, collective intents, roles, transitions (paper Section V).

Frame and units: ENU metres about the site origin (z = altitude AGL), m/s, s,
compass degrees.

A swarm is one or two *leaders* flying a collective-intent path and members
holding formation slots relative to their group's leader. Slots are world-frame
offsets fixed for a formation phase (the formation is oriented once, toward the
target, when adopted), so a group in formation moves with one velocity: this is
the "synchronised velocity" of Table III and gives the +-2 deg heading
synchronisation of Table B-I. A formation transition moves every slot linearly to
its new place at no more than 1 m/s relative speed.

Formations (paper V.B): column, wedge, diamond, encirclement (a ring about the
swarm centre), random (compact random cluster), distributed (wide spacing).
Collective intents: reconnaissance (high irregular coverage), perimeter_enclosure
(a wide orbit about the asset), coordinated_attack (approach in formation, then
strikers break off and dive on the asset), search_pattern (parallel-leg sweep),
diversion (a decoy group flies at a second asset while the main group goes for
the target). Roles: leader, scout (ahead and higher), striker, decoy, wingman.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .intents import LIMITS, PlanContext, _asset, _unit, _zigzag
from .kinematics import FormationSlot, Plan, goto, orbit

__all__ = ["COLLECTIVE_INTENTS", "FORMATIONS", "SwarmMember", "SwarmSpec", "formation_offsets", "make_swarm"]

FORMATIONS = ("column", "wedge", "diamond", "encirclement", "random", "distributed")
COLLECTIVE_INTENTS = ("reconnaissance", "perimeter_enclosure", "coordinated_attack", "search_pattern", "diversion")
_MAX_RELATIVE_SPEED_MPS = 1.0


@dataclass(frozen=True)
class SwarmSpec:
    """A swarm as written in a scenario: ``size`` 2-30 drones, initial ``formation``,
    ``collective_intent``, slot ``spacing_m``, optional ``target_asset`` and
    ``transitions`` ((t_s, formation), ...)."""

    id: str
    size: int
    formation: str = "wedge"
    collective_intent: str = "coordinated_attack"
    spacing_m: float = 20.0
    target_asset: str | None = None
    transitions: tuple[tuple[float, str], ...] = ()
    speed_mps: float | None = None
    start: tuple[float, float, float] | None = None
    start_s: float = 0.0

    def __post_init__(self):
        if not 2 <= int(self.size) <= 30:
            raise ValueError(f"swarm {self.id!r}: size must be 2..30, got {self.size!r}")
        for f in (self.formation,) + tuple(f for _, f in self.transitions):
            if f not in FORMATIONS:
                raise ValueError(f"swarm {self.id!r}: unknown formation {f!r}; expected one of {list(FORMATIONS)}")
        if self.collective_intent not in COLLECTIVE_INTENTS:
            raise ValueError(f"swarm {self.id!r}: unknown collective_intent {self.collective_intent!r}; "
                             f"expected one of {list(COLLECTIVE_INTENTS)}")
        if not self.spacing_m > 0:
            raise ValueError(f"swarm {self.id!r}: spacing_m must be > 0")


@dataclass(frozen=True)
class SwarmMember:
    """One member's plan and its truth labels (role, group, formation schedule)."""

    plan: Plan
    role: str
    group: str
    target_asset: str | None
    formation_times_s: tuple[float, ...]
    formations: tuple[str, ...]
    extra: dict = field(default_factory=dict, compare=False)

    def formation_at(self, t_s: np.ndarray) -> np.ndarray:
        """Formation name per time (the new one from the start of a transition)."""
        idx = np.searchsorted(np.asarray(self.formation_times_s), np.asarray(t_s, float), side="right") - 1
        return np.asarray(self.formations, dtype=object)[np.clip(idx, 0, len(self.formations) - 1)]


def formation_offsets(formation: str, n: int, spacing_m: float, rng: np.random.Generator) -> np.ndarray:
    """Slot offsets (n, 2) in the formation frame (x forward, y right), metres;
    row 0 is the leader's slot (0, 0)."""
    s = float(spacing_m)
    k = np.arange(n)
    if formation == "column":
        off = np.stack([-k * s, np.zeros(n)], axis=1)
    elif formation == "wedge":
        rank = (k + 1) // 2
        side = np.where(k % 2 == 1, 1.0, -1.0)
        # two arms at +-45 deg behind the leader, neighbours along an arm ``spacing_m`` apart
        off = np.stack([-rank * s / np.sqrt(2), side * rank * s / np.sqrt(2)], axis=1)
    elif formation == "diamond":
        m = int(np.ceil(np.sqrt(n)))
        i, j = np.divmod(k, m)
        off = np.stack([-(i + j) * s / np.sqrt(2), (j - i) * s / np.sqrt(2)], axis=1)
    elif formation == "encirclement":
        r = max(s, n * s / (2 * np.pi))
        ang = 2 * np.pi * k / n
        off = np.stack([r * np.cos(ang) - r, r * np.sin(ang)], axis=1)
    elif formation in ("random", "distributed"):
        radius = s * np.sqrt(n) * (1.0 if formation == "random" else 4.0)
        min_sep = 0.7 * s if formation == "random" else 2.5 * s
        pts = [np.zeros(2)]
        while len(pts) < n:
            q = rng.uniform(-radius, radius, size=2)
            if np.hypot(*q) <= radius and min(np.hypot(*(q - p)) for p in pts) >= min_sep:
                pts.append(q)
            else:
                radius *= 1.01  # relax slowly so a crowded disc still fills
        off = np.array(pts)
    else:
        raise ValueError(f"unknown formation {formation!r}")
    return off - off[0]


def _to_world(off_fr: np.ndarray, bearing: float) -> np.ndarray:
    fwd, right = _unit(bearing)[:2], _unit(bearing + np.pi / 2)[:2]
    return off_fr[:, :1] * fwd[None, :] + off_fr[:, 1:2] * right[None, :]


def _leader_path(spec, rng, duration, ctx, asset, start, v):
    """Segments of the leader's collective-intent path from ``start``."""
    ci = spec.collective_intent
    to_asset = asset[:2] - start[:2]
    bearing = np.arctan2(to_asset[0], to_asset[1])
    alt = start[2]
    if ci in ("coordinated_attack", "diversion"):
        return [goto((asset[0], asset[1], alt), v)], bearing
    if ci == "perimeter_enclosure":
        r = rng.uniform(300.0, 500.0)
        entry = asset[:2] - _unit(bearing)[:2] * r
        return [goto((entry[0], entry[1], alt), v),
                orbit((asset[0], asset[1], alt), r, v, 3600.0, int(rng.choice([-1, 1])))], bearing
    if ci == "search_pattern":
        legs = np.full(40, rng.uniform(250.0, 400.0))
        return _zigzag(rng, start, bearing, 0.15, legs, (v, v), lambda i, z: alt), bearing
    # reconnaissance: irregular coverage, gentler than a single scout
    legs = rng.uniform(150.0, 300.0, size=40)
    return _zigzag(rng, start, bearing, 0.55, legs, (v, v), lambda i, z: alt), bearing


def make_swarm(spec: SwarmSpec, rng: np.random.Generator, duration_s: float, ctx: PlanContext,
               first_index: int) -> list[SwarmMember]:
    """Plans for every member of ``spec``. ``first_index`` is the index the first
    member will have in the integrated object set (members follow leaders by index)."""
    n = int(spec.size)
    ctx_t = PlanContext(ctx.asset_ids, ctx.asset_positions, ctx.area_radius_m, None, spec.target_asset)
    asset_id, asset = _asset(ctx_t, rng)
    v = spec.speed_mps if spec.speed_mps is not None else rng.uniform(9.0, 14.0)
    alt = rng.uniform(60.0, 150.0)
    if spec.start is not None:
        start = np.asarray(spec.start, float)
    else:
        b0 = rng.uniform(0, 2 * np.pi)
        start = np.r_[asset[:2] + _unit(b0)[:2] * min(0.9 * ctx.area_radius_m, v * duration_s * 0.9), alt]
    lim = LIMITS["SWARM_COORDINATION"]
    segs, bearing = _leader_path(spec, rng, duration_s, ctx, asset, start, v)

    # groups: diversion splits off a decoy group with its own leader
    n_decoy = max(1, n // 3) if spec.collective_intent == "diversion" and n >= 3 else 0
    groups = [("main", n - n_decoy)] + ([("decoy", n_decoy)] if n_decoy else [])
    phases = ((spec.start_s, spec.formation),) + tuple(sorted((float(t), f) for t, f in spec.transitions))
    members: list[SwarmMember] = []
    index = first_index
    for gname, gsize in groups:
        leader_index = index
        g_bearing, g_segs = bearing, segs
        g_asset_id, g_asset = asset_id, asset
        if gname == "decoy":
            others = [i for i, a in enumerate(ctx.asset_ids) if a != asset_id]
            if others:
                j = others[int(rng.integers(len(others)))]
                g_asset_id, g_asset = ctx.asset_ids[j], np.asarray(ctx.asset_positions[j], float)
            else:  # a single asset: decoys fly a feint 60 deg off the main axis
                g_asset_id = None
                g_asset = np.r_[start[:2] + _unit(bearing + np.radians(60))[:2] * v * duration_s, 0.0]
            g_bearing = np.arctan2(*(g_asset[:2] - start[:2]))
            g_segs = [goto((g_asset[0], g_asset[1], alt), v)]
        g_start = start.copy()
        if gname == "decoy":
            g_start[:2] += _unit(bearing + np.pi / 2)[:2] * 4.0 * spec.spacing_m
        offs_phase = [_to_world(formation_offsets(f, gsize, spec.spacing_m, rng), g_bearing) for _, f in phases]
        times = [p[0] for p in phases]
        trans = [0.0]
        for k in range(1, len(phases)):
            jump = np.max(np.hypot(*(offs_phase[k] - offs_phase[k - 1]).T))
            trans.append(max(10.0, jump / _MAX_RELATIVE_SPEED_MPS))
        scouts = set(range(1, 1 + max(0, gsize // 6))) if gname == "main" and spec.collective_intent in (
            "reconnaissance", "coordinated_attack", "search_pattern") else set()
        for k in range(gsize):
            dz = 20.0 if k in scouts else rng.uniform(-3.0, 3.0) * (k > 0)
            offsets = tuple(tuple(np.r_[o[k], dz]) for o in offs_phase)
            p0 = g_start + np.asarray(offsets[0])
            v0 = tuple(_unit(g_bearing) * v)
            role = "leader" if k == 0 else ("scout" if k in scouts else "wingman")
            if gname == "decoy":
                role = "decoy"
            kw = {"start_s": spec.start_s, "gust_scale": 1.0}
            if k == 0:
                plan = Plan(tuple(p0), v0, lim, tuple(g_segs), **kw)
            else:
                slot = FormationSlot(leader_index, tuple(times), offsets, tuple(trans))
                release = float("inf")
                own: tuple = ()
                if spec.collective_intent == "coordinated_attack" and role != "scout":
                    role = "striker"
                    # break formation about 8 s (plus a stagger) before the leader would reach the asset
                    dist = float(np.hypot(*(g_asset[:2] - p0[:2])))
                    release = spec.start_s + max(5.0, dist / v - 8.0 - rng.uniform(0, 4.0))
                    own = (goto((g_asset[0], g_asset[1], g_asset[2] + 6.0), min(20.0, 1.3 * v), accept_m=2.0),)
                plan = Plan(tuple(p0), v0, lim, own, slot=slot, slot_release_s=release,
                            end_on_complete=bool(own), **kw)
            if k == 0 and spec.collective_intent == "coordinated_attack":
                role = "leader"
                plan = Plan(plan.start_position, plan.start_velocity, lim,
                            (goto((g_asset[0], g_asset[1], g_asset[2] + 6.0), v, accept_m=2.0),),
                            start_s=spec.start_s, end_on_complete=True)
            members.append(SwarmMember(plan, role, gname, g_asset_id, tuple(times),
                                       tuple(f for _, f in phases)))
            index += 1
    return members


def swarm_specs_from_dicts(items: Sequence[dict]) -> list[SwarmSpec]:
    """Build :class:`SwarmSpec` from scenario dicts (keys as the dataclass fields)."""
    out = []
    for d in items:
        d = dict(d)
        d["transitions"] = tuple((float(x["t_s"]), str(x["formation"])) for x in d.get("transitions", ()))
        if d.get("start") is not None:
            d["start"] = tuple(float(x) for x in d["start"])
        out.append(SwarmSpec(**d))
    return out
