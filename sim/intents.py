"""Trajectory plans for the six BICE intent classes (paper Table III, Table B-I).

Frame and units: ENU metres about the site origin (z = altitude AGL), speeds
m/s, durations s, angles deg. Each generator draws a plan from its own
``numpy.random.Generator`` and returns a :class:`~.kinematics.Plan`; the
bounded dynamics in :mod:`.kinematics` fly it.

How each class gets its Table B-I signature (the *geometry* of the plan, not
the statistic, is what is drawn):

* CIVILIAN_DELIVERY (2-8 m/s, 20-120 m, linearity > 0.85, hover 0.40-0.70,
  heading var < 15 deg/s): straight cruise to a drop point, programmatic
  descent, a long hover, ascent, and onward flight within 8 deg of the inbound
  course (predictable waypoints).
* AERIAL_PHOTOGRAPHY (0-6 m/s, 30-200 m, linearity < 0.45, hover 0.30-0.60,
  heading var 15-45 deg/s): stays on station over a subject; tight orbital arcs in
  alternating directions, lateral gimbal passes and stationary hovers.
* PERIM_SURVEILLANCE (4-12 m/s, 50-150 m, linearity 0.50-0.70, hover 0.10-0.30,
  heading var < 30 deg/s): a systematic sweep along a boundary at constant altitude;
  legs alternate +-theta about the boundary direction (linearity ~ cos theta),
  with observation pauses at some corners.
* AREA_RECONNAISSANCE (6-18 m/s, 80-300 m, linearity 0.35-0.60, hover
  0.05-0.20, heading var 20-60 deg/s): irregular high-altitude coverage: a wider
  zig-zag with kinked, uneven legs and altitude changes, and a loiter over the
  high-value target.
* ATTACK_VECTOR (10-30 m/s, 5-80 m decreasing, linearity > 0.92, hover < 0.05,
  heading var < 8 deg/s): fast, nearly straight approach with a gentle descent,
  then the commitment point 5-8 s out: course locked on the asset and terminal
  dive to 5 m above it, where the drone ends (impact).
* SWARM_COORDINATION: see :mod:`.swarms` (formation flying).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import Limits, Plan, goto, hold, orbit

__all__ = ["INTENT_CLASSES", "LIMITS", "PlanContext", "make_plan"]

INTENT_CLASSES = (
    "CIVILIAN_DELIVERY",
    "AERIAL_PHOTOGRAPHY",
    "PERIM_SURVEILLANCE",
    "AREA_RECONNAISSANCE",
    "ATTACK_VECTOR",
    "SWARM_COORDINATION",
)

# Physical limits per class: (v_max m/s, a_max m/s^2, climb, descent m/s, turn deg/s).
LIMITS = {
    "CIVILIAN_DELIVERY": Limits(8.0, 2.5, 3.0, 3.0, 30.0, az_max_mps2=2.0),
    "AERIAL_PHOTOGRAPHY": Limits(6.0, 3.0, 2.0, 2.0, 90.0, az_max_mps2=2.0, tau_s=0.6),
    "PERIM_SURVEILLANCE": Limits(12.0, 3.0, 3.0, 3.0, 35.0),
    "AREA_RECONNAISSANCE": Limits(18.0, 6.0, 4.0, 4.0, 60.0),
    "ATTACK_VECTOR": Limits(30.0, 6.0, 5.0, 12.0, 40.0, az_max_mps2=5.0, tau_s=0.6),
    "SWARM_COORDINATION": Limits(20.0, 4.0, 4.0, 6.0, 45.0),
    "bird": Limits(16.0, 5.0, 3.0, 3.0, 120.0, tau_s=0.5),
    "aircraft": Limits(85.0, 2.0, 6.0, 6.0, 3.0, az_max_mps2=1.0, tau_s=2.0),
}


@dataclass(frozen=True)
class PlanContext:
    """Where plans are laid out: asset ids and ENU positions (m), the radius (m)
    of the area objects start in, and an optional forced start point/target."""

    asset_ids: tuple[str, ...] = ("A1",)
    asset_positions: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)
    area_radius_m: float = 1500.0
    start: tuple[float, float, float] | None = None
    target_asset: str | None = None


def _unit(bearing_rad: float) -> np.ndarray:
    """Horizontal ENU unit vector for a compass bearing in radians."""
    return np.array([np.sin(bearing_rad), np.cos(bearing_rad), 0.0])


def _asset(ctx: PlanContext, rng: np.random.Generator):
    if ctx.target_asset is not None:
        if ctx.target_asset not in ctx.asset_ids:
            raise ValueError(f"target_asset {ctx.target_asset!r} is not a site asset {list(ctx.asset_ids)}")
        i = ctx.asset_ids.index(ctx.target_asset)
    else:
        i = int(rng.integers(len(ctx.asset_ids)))
    return ctx.asset_ids[i], np.asarray(ctx.asset_positions[i], dtype=float)


def _start_velocity(p0: np.ndarray, p1: np.ndarray, speed: float):
    d = p1 - p0
    d[2] = 0.0
    return tuple(d / max(np.linalg.norm(d), 1e-9) * speed)


def _delivery(rng, duration, ctx):
    lim = LIMITS["CIVILIAN_DELIVERY"]
    v = rng.uniform(4.0, 7.5)
    v_z = 2.5
    f_hover = rng.uniform(0.45, 0.58)
    hover_s = f_hover * duration
    # programmatic descent of at most what leaves a quarter of the run for the cruise legs
    dz_max = max(6.0, v_z * (duration * (0.70 - f_hover) - 6.0) / 2.0)
    drop_alt = rng.uniform(24.0, 40.0)
    alt = drop_alt + min(rng.uniform(10.0, 45.0), dz_max)
    cruise_s = duration - hover_s - 2.0 * (alt - drop_alt) / v_z - 6.0
    cruise_in = max(5.0, rng.uniform(0.35, 0.65) * cruise_s)
    bearing = rng.uniform(0, 2 * np.pi)
    centre = np.asarray(ctx.start, float) if ctx.start is not None else \
        _unit(rng.uniform(0, 2 * np.pi)) * rng.uniform(0, 0.4 * ctx.area_radius_m)
    drop = centre[:2].copy()
    p0 = np.r_[drop - _unit(bearing)[:2] * v * cruise_in, alt]
    d_out = _unit(bearing + np.radians(rng.uniform(-8, 8)))[:2]
    exit_pt = np.r_[drop + d_out * v * duration * 1.5, alt]
    segs = (
        goto((drop[0], drop[1], alt), v, stop=True),
        goto((drop[0], drop[1], drop_alt), v_z, stop=True),
        hold((drop[0], drop[1], drop_alt), hover_s),
        goto((drop[0], drop[1], alt), v_z, stop=True),
        goto(exit_pt, v),
    )
    return Plan(tuple(p0), _start_velocity(p0, np.r_[drop, alt], v), lim, segs), None


def _photography(rng, duration, ctx):
    lim = LIMITS["AERIAL_PHOTOGRAPHY"]
    alt = rng.uniform(40.0, 150.0) if ctx.start is None else float(np.clip(ctx.start[2], 35.0, 190.0))
    subject = np.asarray(ctx.start, float)[:2] if ctx.start is not None else \
        (_unit(rng.uniform(0, 2 * np.pi)) * rng.uniform(0, 0.6 * ctx.area_radius_m))[:2]
    f_hover = rng.uniform(0.40, 0.50)
    n_blocks = int(rng.integers(4, 7))
    move_s = (1.0 - f_hover) * duration / n_blocks
    hover_s = f_hover * duration / n_blocks
    direction = int(rng.choice([-1, 1]))
    p = np.r_[subject + _unit(rng.uniform(0, 2 * np.pi))[:2] * rng.uniform(6, 12), alt]
    start, segs = p.copy(), []
    for b in range(n_blocks + 2):  # two spare blocks beyond the run's end
        if rng.random() < 0.7:
            # orbital arc(s) about a nearby point, filling the block's movement time
            omega = np.radians(rng.uniform(30.0, 50.0))
            # centripetal acceleration v * omega kept at 80 % of the airframe's limit
            v = rng.uniform(2.0, min(4.5, 0.8 * lim.a_max_mps2 / omega))
            r = v / omega
            span = np.degrees(omega * move_s)
            centre = p[:2] + _unit(rng.uniform(0, 2 * np.pi))[:2] * r
            segs.append(orbit((centre[0], centre[1], p[2]), r, v, span, direction))
            ang = np.arctan2(p[1] - centre[1], p[0] - centre[0]) + direction * np.radians(span)
            p = np.r_[centre + r * np.array([np.cos(ang), np.sin(ang)]), p[2]]
            direction = -direction
        else:
            # lateral gimbal pass back toward the subject, keeping on station
            v = rng.uniform(1.5, 3.5)
            length = v * max(move_s - 3.0, 2.0)
            back = subject - p[:2]
            bearing = np.arctan2(back[0], back[1]) + np.radians(rng.uniform(-60, 60))
            q = np.r_[p[:2] + _unit(bearing)[:2] * length, np.clip(p[2] + rng.uniform(-5, 5), 35.0, 190.0)]
            segs.append(goto(tuple(q), v))
            p = q
        segs.append(hold(tuple(p), hover_s + 1.0, here=True))  # + about 1 s of braking
    return Plan(tuple(start), (0.0, 0.0, 0.0), lim, tuple(segs)), None


def _zigzag(rng, p0, bearing, cos_theta, legs, speed_rng, alt_fn, kink_deg=0.0, pause_every=0, f_pause=0.0):
    """Legs alternating +-theta about ``bearing`` (linearity ~ cos theta), with
    optional kinks; every ``pause_every``-th corner an observation hover that lasts
    until the hovered share of the time so far is ``f_pause`` (loiter budget)."""
    theta = np.arccos(cos_theta)
    segs, p, sign = [], np.asarray(p0, float), int(rng.choice([-1, 1]))
    v_cruise = rng.uniform(*speed_rng)
    for i, length in enumerate(legs):
        heading = bearing + sign * theta
        v = v_cruise * rng.uniform(0.9, 1.1)
        if kink_deg > 0:
            k = np.radians(rng.uniform(0.4, 1.0) * kink_deg) * rng.choice([-1, 1])
            mid = p[:2] + _unit(heading + k)[:2] * length / 2 / np.cos(k)
            segs.append(goto((mid[0], mid[1], alt_fn(i, p[2])), v))
            length = length / np.cos(k)
        q = np.r_[p[:2] + _unit(heading)[:2] * (length if kink_deg <= 0 else length * np.cos(k)), alt_fn(i, p[2])]
        pause = pause_every > 0 and i % pause_every == pause_every - 1
        segs.append(goto(tuple(q), v, stop=pause))
        if pause:
            segs.append(hold(tuple(q), 1.0, duty=f_pause))
        p, sign = q, -sign
    return segs


def _surveillance(rng, duration, ctx):
    lim = LIMITS["PERIM_SURVEILLANCE"]
    _, asset = _asset(ctx, rng)
    alt = rng.uniform(60.0, 140.0)
    bearing = rng.uniform(0, 2 * np.pi)
    offset = rng.uniform(150.0, 400.0)
    side = _unit(bearing + np.pi / 2)[:2]
    v_lo, v_hi = 5.5, 11.0
    legs = rng.uniform(45.0, 90.0, size=int(np.ceil(1.3 * duration * v_hi / 45.0)) + 2)
    p0 = np.r_[asset[:2] + side * offset - _unit(bearing)[:2] * 0.5 * v_hi * duration * 0.6, alt]
    segs = _zigzag(rng, p0, bearing, rng.uniform(0.56, 0.63), legs, (v_lo, v_hi), lambda i, z: alt,
                   pause_every=2, f_pause=rng.uniform(0.15, 0.25))
    first = np.asarray(segs[0].point)
    return Plan(tuple(p0), _start_velocity(p0, first, 0.5 * (v_lo + v_hi)), lim, tuple(segs)), None


def _reconnaissance(rng, duration, ctx):
    lim = LIMITS["AREA_RECONNAISSANCE"]
    _, asset = _asset(ctx, rng)
    bearing = rng.uniform(0, 2 * np.pi)
    v_rng = (10.0, 17.0)
    legs = rng.uniform(40.0, 100.0, size=int(np.ceil(1.3 * duration * v_rng[1] / 40.0)) + 2)
    base = rng.uniform(110.0, 240.0)

    def alt_fn(i, z):
        return float(np.clip(base + rng.uniform(-30.0, 30.0), 90.0, 285.0))

    # start so that the loiter over the target falls near the middle of the run
    p0 = np.r_[asset[:2] - _unit(bearing)[:2] * rng.uniform(0.15, 0.3) * 12.0 * duration, base]
    segs = _zigzag(rng, p0, bearing, rng.uniform(0.44, 0.52), legs, v_rng, alt_fn, kink_deg=45.0,
                   pause_every=3, f_pause=rng.uniform(0.09, 0.15))
    first = np.asarray(segs[0].point)
    return Plan(tuple(p0), _start_velocity(p0, first, 11.0), lim, tuple(segs)), None


def _attack(rng, duration, ctx):
    lim = LIMITS["ATTACK_VECTOR"]
    asset_id, asset = _asset(ctx, rng)
    v = rng.uniform(13.0, 25.0)
    commit_s = rng.uniform(5.0, 8.0)
    alt0 = rng.uniform(50.0, 78.0)
    alt_commit = rng.uniform(25.0, min(45.0, alt0 - 5.0))
    bearing = rng.uniform(0, 2 * np.pi)  # direction from the asset to the launch point
    dive_len = v * 1.1 * commit_s
    # length of the run so that impact comes at about ``duration``
    total = v * (duration - commit_s) + dive_len
    if ctx.start is not None:
        p0 = np.asarray(ctx.start, float)
        bearing = np.arctan2(p0[0] - asset[0], p0[1] - asset[1])
        total = float(np.hypot(*(p0[:2] - asset[:2])))
    else:
        p0 = np.r_[asset[:2] + _unit(bearing)[:2] * total, alt0]
    inbound = -_unit(bearing)[:2]
    lateral = np.array([-inbound[1], inbound[0]])
    commit = asset[:2] - inbound * dive_len
    mid = p0[:2] + (commit - p0[:2]) * rng.uniform(0.35, 0.65) + lateral * rng.uniform(-0.04, 0.04) * total
    z_mid = p0[2] + (alt_commit - p0[2]) * 0.5
    segs = (
        goto((mid[0], mid[1], z_mid), v),
        goto((commit[0], commit[1], alt_commit), v, accept_m=max(2.0, 0.3 * v)),
        goto((asset[0], asset[1], asset[2] + 6.0), min(30.0, 1.1 * v), accept_m=2.0),
    )
    plan = Plan(tuple(p0), _start_velocity(p0, np.r_[mid, 0.0], v), lim, segs, end_on_complete=True,
                extra={"commit_s": commit_s})
    return plan, asset_id


_GENERATORS = {
    "CIVILIAN_DELIVERY": _delivery,
    "AERIAL_PHOTOGRAPHY": _photography,
    "PERIM_SURVEILLANCE": _surveillance,
    "AREA_RECONNAISSANCE": _reconnaissance,
    "ATTACK_VECTOR": _attack,
}


def make_plan(intent: str, rng: np.random.Generator, duration_s: float, ctx: PlanContext = PlanContext()):
    """A plan for one drone of class ``intent`` lasting about ``duration_s``.

    Returns ``(plan, target_asset_id)`` (the id is None for non-attack classes).
    SWARM_COORDINATION drones are built by :func:`droneshield.sim.swarms.make_swarm`.
    """
    if intent not in _GENERATORS:
        raise ValueError(f"unknown single-drone intent {intent!r}; expected one of {sorted(_GENERATORS)}")
    return _GENERATORS[intent](rng, float(duration_s), ctx)
