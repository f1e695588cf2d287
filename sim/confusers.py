"""Confusers: cooperative manned aircraft (with ADS-B) and birds.

Frame and units: ENU metres about the site origin (z = altitude AGL), m/s, s.
Both fly the same bounded dynamics as the drones (:mod:`.kinematics`) with
their own limits (``LIMITS["bird"]``, ``LIMITS["aircraft"]``): birds erratic and
slow with strong gust response, aircraft fast, straight and level. Their
sensor signatures (no RF link, no rotor harmonics for acoustic, class labels
for the camera, ADS-B reports only from aircraft) live in :mod:`.sensors`.
"""
from __future__ import annotations

import numpy as np

from .intents import LIMITS, PlanContext, _start_velocity, _unit
from .kinematics import Plan, goto

__all__ = ["aircraft_plan", "bird_plan"]


def bird_plan(rng: np.random.Generator, duration_s: float, ctx: PlanContext | None = None) -> Plan:
    """A bird: erratic flight at 8-15 m/s, 10-150 m AGL, frequent course changes."""
    ctx = ctx or PlanContext()
    lim = LIMITS["bird"]
    p = np.r_[(_unit(rng.uniform(0, 2 * np.pi)) * rng.uniform(100, 0.8 * ctx.area_radius_m))[:2],
              rng.uniform(15.0, 120.0)]
    if ctx.start is not None:
        p = np.asarray(ctx.start, float)
    start, segs, t = p.copy(), [], 0.0
    heading = rng.uniform(0, 2 * np.pi)
    while t < duration_s * 1.5:
        heading += np.radians(rng.uniform(-90, 90))
        v = rng.uniform(8.0, 15.0)
        length = rng.uniform(20.0, 120.0)
        q = np.r_[p[:2] + _unit(heading)[:2] * length, np.clip(p[2] + rng.uniform(-15, 15), 10.0, 150.0)]
        segs.append(goto(tuple(q), v))
        p, t = q, t + length / v
    return Plan(tuple(start), _start_velocity(start, np.asarray(segs[0].point), 10.0), lim, tuple(segs),
                gust_scale=3.0)


def aircraft_plan(rng: np.random.Generator, duration_s: float, ctx: PlanContext | None = None) -> Plan:
    """A cooperative manned aircraft: straight and level at 50-80 m/s, 300-1200 m,
    crossing the area so that it is overhead around mid-run."""
    ctx = ctx or PlanContext()
    lim = LIMITS["aircraft"]
    v = rng.uniform(50.0, 80.0)
    alt = rng.uniform(300.0, 1200.0)
    bearing = rng.uniform(0, 2 * np.pi)
    closest = _unit(bearing + np.pi / 2)[:2] * rng.uniform(-0.5, 0.5) * ctx.area_radius_m
    p0 = np.r_[closest - _unit(bearing)[:2] * v * duration_s * 0.5, alt]
    if ctx.start is not None:
        p0 = np.asarray(ctx.start, float)
    p1 = np.r_[p0[:2] + _unit(bearing)[:2] * v * duration_s * 3.0, alt]
    return Plan(tuple(p0), _start_velocity(p0, p1, v), lim, (goto(tuple(p1), v),), gust_scale=0.0)
