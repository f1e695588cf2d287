"""Bounded point-mass dynamics for every simulated object, vectorised.

Frame and units: ENU metres about the site origin (x east, y north, z up,
site ground at z = 0 so z is the altitude AGL); velocities m/s; time s;
turn rates deg/s in the public limits, rad/s inside the step kernel.

Each object follows a *plan*: a list of :class:`Segment` (fly to a point,
hold a point, orbit a centre) or, for swarm members, a formation slot
relative to a leader. Guidance turns the plan into a desired velocity;
the step kernel then makes it physically feasible:

1. gust: ``v_tgt = v_des + g`` with ``g`` an Ornstein-Uhlenbeck residual
   gust velocity whose spread grows with the Beaufort number;
2. speed box: horizontal ``|v_tgt,h| <= v_max``, vertical
   ``-descent_max <= v_tgt,z <= climb_max``;
3. turn rate: above 0.5 m/s the horizontal direction of ``v_tgt`` is turned
   at most ``omega_max * dt`` away from the current course;
4. response and acceleration: ``dv = (v_tgt - v) dt / tau``, horizontal part
   clipped to ``a_max dt`` and vertical part to ``az_max dt``.

Because ``v`` and ``v_tgt`` both lie in the convex speed box and ``v_new`` lies
on the segment between them (per horizontal/vertical part), no speed, climb,
acceleration or turn-rate bound can be exceeded, with or without wind.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "BEAUFORT_MEAN_WIND_MPS",
    "HOVER_SPEED_MPS",
    "FormationSlot",
    "Limits",
    "Plan",
    "Segment",
    "Trajectories",
    "beaufort_gust_sigma_mps",
    "goto",
    "hold",
    "integrate",
    "orbit",
]

# Mean wind speed (m/s) at the middle of each Beaufort band 0..5.
BEAUFORT_MEAN_WIND_MPS = (0.0, 0.9, 2.4, 4.4, 6.7, 9.4)
# Speed below which an object counts as hovering (also the turn-limit floor).
HOVER_SPEED_MPS = 0.5
_MODE_GOTO, _MODE_HOLD, _MODE_ORBIT = 0, 1, 2


def beaufort_gust_sigma_mps(beaufort: float) -> float:
    """Std (m/s) of the residual horizontal gust velocity a flight controller
    leaves uncorrected at Beaufort number ``beaufort`` (0..5): 5 % of the mean
    wind, i.e. 0 in calm air, about 0.47 m/s at Beaufort 5."""
    b = float(beaufort)
    if not 0.0 <= b <= 5.0:
        raise ValueError(f"wind Beaufort number must be in 0..5, got {beaufort!r}")
    lo = int(np.floor(b))
    hi = min(lo + 1, 5)
    w = BEAUFORT_MEAN_WIND_MPS[lo] + (b - lo) * (BEAUFORT_MEAN_WIND_MPS[hi] - BEAUFORT_MEAN_WIND_MPS[lo])
    return 0.05 * w


@dataclass(frozen=True)
class Limits:
    """Physical bounds of one object: speeds m/s, accelerations m/s^2, turn deg/s.

    ``tau_s`` is the velocity response time constant of the autopilot.
    """

    v_max_mps: float
    a_max_mps2: float
    climb_max_mps: float
    descent_max_mps: float
    turn_rate_max_dps: float
    az_max_mps2: float = 3.0
    tau_s: float = 0.8


@dataclass(frozen=True)
class Segment:
    """One plan step. ``mode`` is ``goto``, ``hold`` or ``orbit``.

    goto: fly to ``point`` (ENU m) at ``speed_mps``; ``stop`` decelerates to
    arrive at rest, otherwise the point is passed within ``accept_m``.
    hold: keep ``point`` for ``duration_s`` (``here``: the position where the
    hold begins, whatever ``point`` says); with ``duty`` > 0 the hold instead
    lasts until the object has hovered that share of its time so far (a
    mission's loiter budget), at least ``duration_s``.
    orbit: circle ``point`` (centre; its z is the orbit altitude) at
    ``radius_m``, ``speed_mps``, ``direction`` +1 counter-clockwise seen from
    above / -1 clockwise, until ``span_deg`` of arc are flown.
    """

    mode: str
    point: tuple[float, float, float]
    speed_mps: float = 0.0
    duration_s: float = 0.0
    radius_m: float = 0.0
    direction: int = 1
    span_deg: float = 0.0
    stop: bool = False
    accept_m: float = 0.0
    here: bool = False
    duty: float = 0.0


def goto(point, speed_mps, stop=False, accept_m=0.0) -> Segment:
    """Fly to ``point`` (ENU m) at ``speed_mps``."""
    return Segment("goto", tuple(float(v) for v in point), speed_mps=float(speed_mps), stop=bool(stop),
                   accept_m=float(accept_m))


def hold(point, duration_s, here=False, duty=0.0) -> Segment:
    """Hover at ``point`` (ENU m), or where the hold begins when ``here``, for ``duration_s`` s
    (or, with ``duty``, until the hovered share of time reaches ``duty``)."""
    return Segment("hold", tuple(float(v) for v in point), duration_s=float(duration_s), here=bool(here),
                   duty=float(duty))


def orbit(centre, radius_m, speed_mps, span_deg, direction=1) -> Segment:
    """Circle ``centre`` (ENU m; z = orbit altitude) for ``span_deg`` of arc."""
    return Segment("orbit", tuple(float(v) for v in centre), speed_mps=float(speed_mps), radius_m=float(radius_m),
                   span_deg=float(span_deg), direction=1 if direction >= 0 else -1)


@dataclass(frozen=True)
class FormationSlot:
    """Swarm member slot: follow object ``leader`` (index in the integrated set)
    at a world-frame ENU offset (m). ``offsets_m[k]`` applies from
    ``times_s[k]``; between phases the offset moves linearly over
    ``transition_s[k]`` seconds (a formation transition)."""

    leader: int
    times_s: tuple[float, ...]
    offsets_m: tuple[tuple[float, float, float], ...]
    transition_s: tuple[float, ...]

    def offset_at(self, t_s: np.ndarray) -> np.ndarray:
        """World offset (m) of the slot at times ``t_s`` (shape (k,) -> (k, 3))."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        offs = np.asarray(self.offsets_m, dtype=float)
        out = np.repeat(offs[:1], t.size, axis=0)
        for k in range(1, len(self.times_s)):
            f = np.clip((t - self.times_s[k]) / max(self.transition_s[k], 1e-9), 0.0, 1.0)[:, None]
            out = out + f * (offs[k] - offs[k - 1])
        return out


@dataclass(frozen=True)
class Plan:
    """Initial state (ENU m, m/s), limits and guidance of one object.

    ``start_s``/``end_s`` bound the time the object exists; ``end_on_complete``
    removes it when its last segment completes (an attack drone's impact). A
    swarm member keeps its formation ``slot`` until ``slot_release_s`` and then
    flies its own ``segments`` (a striker's terminal run).
    """

    start_position: tuple[float, float, float]
    start_velocity: tuple[float, float, float]
    limits: Limits
    segments: tuple[Segment, ...] = ()
    slot: FormationSlot | None = None
    slot_release_s: float = float("inf")
    start_s: float = 0.0
    end_s: float = float("inf")
    end_on_complete: bool = False
    gust_scale: float = 1.0
    extra: dict = field(default_factory=dict, compare=False)


@dataclass
class Trajectories:
    """Integrated truth: ``t_s`` (k,), ``position`` (n, k, 3) ENU m,
    ``velocity`` (n, k, 3) m/s, ``alive`` (n, k) bool (object exists at that
    sample). Values where not alive are NaN."""

    t_s: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    alive: np.ndarray

    def state_at(self, t_s, index=None):
        """Linearly interpolated positions and velocities at arbitrary times.

        ``t_s`` scalar or array (m,). Returns ``(pos, vel, alive)`` with shapes
        (n, m, 3), (n, m, 3), (n, m) for the objects ``index`` (all by default).
        """
        idx = slice(None) if index is None else index
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        dt = self.t_s[1] - self.t_s[0] if self.t_s.size > 1 else 1.0
        f = (t - self.t_s[0]) / dt
        i0 = np.clip(np.floor(f).astype(int), 0, self.t_s.size - 1)
        i1 = np.clip(i0 + 1, 0, self.t_s.size - 1)
        w = np.clip(f - i0, 0.0, 1.0)[None, :, None]
        P, V, A = self.position[idx], self.velocity[idx], self.alive[idx]
        inside = (f >= -1e-9) & (f <= self.t_s.size - 1 + 1e-9)
        pos = P[:, i0] * (1 - w) + P[:, i1] * w
        vel = V[:, i0] * (1 - w) + V[:, i1] * w
        alive = A[:, i0] & A[:, i1] & inside[None, :]
        return pos, vel, alive


def _pack_segments(plans: Sequence[Plan]):
    n = len(plans)
    S = max(1, max(len(p.segments) for p in plans))
    mode = np.full((n, S), -1, dtype=int)
    point = np.zeros((n, S, 3))
    speed = np.zeros((n, S))
    dur = np.zeros((n, S))
    radius = np.zeros((n, S))
    direc = np.ones((n, S))
    span = np.zeros((n, S))
    stop = np.zeros((n, S), dtype=bool)
    accept = np.zeros((n, S))
    here = np.zeros((n, S), dtype=bool)
    duty = np.zeros((n, S))
    codes = {"goto": _MODE_GOTO, "hold": _MODE_HOLD, "orbit": _MODE_ORBIT}
    for i, p in enumerate(plans):
        for k, s in enumerate(p.segments):
            if s.mode not in codes:
                raise ValueError(f"unknown segment mode {s.mode!r}")
            mode[i, k] = codes[s.mode]
            point[i, k] = s.point
            speed[i, k] = s.speed_mps
            dur[i, k] = s.duration_s
            radius[i, k] = s.radius_m
            direc[i, k] = s.direction
            span[i, k] = np.radians(s.span_deg)
            stop[i, k] = s.stop
            here[i, k] = s.here
            duty[i, k] = s.duty
            accept[i, k] = s.accept_m if s.accept_m > 0 else max(2.0, 1.5 * s.speed_mps)
    nseg = np.array([len(p.segments) for p in plans])
    return mode, point, speed, dur, radius, direc, span, stop, accept, here, duty, nseg


def integrate(plans: Sequence[Plan], duration_s: float, dt_s: float, gust_sigma_mps: float,
              gust_normals: np.ndarray, gust_tau_s: float = 3.0) -> Trajectories:
    """Integrate all ``plans`` together on the grid ``t = 0, dt, ..., duration``.

    ``gust_normals`` (n, k, 3) standard normals (one stream per object, drawn by
    the caller so that each object's randomness is its own) drive the OU gust:
    ``g_{k+1} = g_k e^{-dt/tau} + sigma sqrt(1 - e^{-2 dt/tau}) xi_k``
    (vertical sigma 0.3x horizontal). Vectorised over objects; one Python
    iteration per time step.
    """
    n = len(plans)
    k_steps = round(duration_s / dt_s) + 1
    t_grid = np.arange(k_steps) * dt_s
    pos_out = np.full((n, k_steps, 3), np.nan)
    vel_out = np.full((n, k_steps, 3), np.nan)
    alive_out = np.zeros((n, k_steps), dtype=bool)
    if n == 0:
        return Trajectories(t_grid, pos_out, vel_out, alive_out)

    lim = np.array([[p.limits.v_max_mps, p.limits.a_max_mps2, p.limits.climb_max_mps, p.limits.descent_max_mps,
                     np.radians(p.limits.turn_rate_max_dps), p.limits.az_max_mps2, p.limits.tau_s] for p in plans])
    vmax, amax, climb, descent, omega, azmax, tau = lim.T
    mode, point, speed, dur, radius, direc, span, stop, accept, here, duty, nseg = _pack_segments(plans)
    hover_s = np.zeros(n)  # time spent below hover speed, for duty-cycle holds
    alive_s = np.zeros(n)
    start = np.array([p.start_s for p in plans])
    end = np.array([p.end_s for p in plans])
    end_on_complete = np.array([p.end_on_complete for p in plans])
    gscale = np.array([p.gust_scale for p in plans])[:, None] * np.array([1.0, 1.0, 0.3])

    has_slot = np.array([p.slot is not None for p in plans])
    release = np.array([p.slot_release_s for p in plans])
    leader = np.array([p.slot.leader if p.slot is not None else -1 for p in plans])
    slot_offsets = np.zeros((n, k_steps, 3))
    for i, p in enumerate(plans):
        if p.slot is not None:
            slot_offsets[i] = p.slot.offset_at(t_grid)

    p_now = np.array([p.start_position for p in plans], dtype=float)
    v_now = np.array([p.start_velocity for p in plans], dtype=float)
    seg = np.zeros(n, dtype=int)
    seg_t = np.zeros(n)  # time spent in the current segment
    orbit_acc = np.zeros(n)  # accumulated orbit angle (rad)
    orbit_prev = np.full(n, np.nan)
    finished = np.zeros(n, dtype=bool)  # plan complete: hover in place or vanish
    gone = np.zeros(n, dtype=bool)
    g = np.zeros((n, 3))
    a_ou = np.exp(-dt_s / gust_tau_s)
    b_ou = gust_sigma_mps * np.sqrt(1.0 - a_ou * a_ou)
    rows = np.arange(n)

    for k in range(k_steps):
        t = t_grid[k]
        alive = (t >= start - 1e-9) & (t <= end + 1e-9) & ~gone
        alive_out[:, k] = alive
        pos_out[alive, k] = p_now[alive]
        vel_out[alive, k] = v_now[alive]
        if k == k_steps - 1:
            break

        # ---- guidance: desired velocity per object --------------------------
        slotted = has_slot & (t < release)
        s = np.minimum(seg, np.maximum(nseg - 1, 0))
        m = np.where(finished | (nseg == 0), _MODE_HOLD, mode[rows, s])
        tgt = point[rows, s]
        tgt = np.where((finished | (nseg == 0))[:, None], p_now, tgt)
        d = tgt - p_now
        dist = np.linalg.norm(d, axis=1)
        unit = d / np.maximum(dist, 1e-9)[:, None]
        spd = speed[rows, s]
        # goto: cruise speed, or a braking profile v = min(v, sqrt(2 a d), d / tau) when stopping
        # the d / (2 tau) tail makes the lagged position loop well damped (no overshoot at the stop)
        brake = np.minimum(np.sqrt(2.0 * 0.5 * np.minimum(amax, azmax) * dist), dist / (2.0 * np.maximum(tau, 0.3)))
        v_goto_mag = np.where(stop[rows, s], np.minimum(spd, brake), spd)
        v_des = unit * v_goto_mag[:, None]
        # hold: proportional position hold, at most 2 m/s; a hold "here" first brakes to a stop
        # and keeps re-anchoring on the way, so that it holds where it came to rest.
        v_hold = np.clip(d / 2.0, -2.0, 2.0)
        braking = (m == _MODE_HOLD) & here[rows, s] & ~finished & (np.linalg.norm(v_now, axis=1) >= HOVER_SPEED_MPS)
        if np.any(braking):
            point[rows[braking], s[braking]] = p_now[braking]
            v_hold[braking] = 0.0
        v_des = np.where((m == _MODE_HOLD)[:, None], v_hold, v_des)
        # orbit: tangential speed + radial and altitude correction
        is_orb = m == _MODE_ORBIT
        orbit_acc = np.where(is_orb, orbit_acc, 0.0)
        orbit_prev = np.where(is_orb, orbit_prev, np.nan)
        if np.any(is_orb):
            rel = p_now[:, :2] - tgt[:, :2]
            r = np.linalg.norm(rel, axis=1)
            radial = rel / np.maximum(r, 1e-9)[:, None]
            tangent = np.stack([-radial[:, 1], radial[:, 0]], axis=1) * direc[rows, s][:, None]
            v_orb_h = tangent * spd[:, None] + radial * ((radius[rows, s] - r) * 0.5)[:, None]
            v_orb = np.concatenate([v_orb_h, (0.5 * d[:, 2])[:, None]], axis=1)
            v_des = np.where(is_orb[:, None], v_orb, v_des)
            ang = np.arctan2(rel[:, 1], rel[:, 0])
            step = np.angle(np.exp(1j * (ang - np.where(np.isnan(orbit_prev), ang, orbit_prev))))
            orbit_acc = np.where(is_orb, orbit_acc + np.abs(step), 0.0)
            orbit_prev = np.where(is_orb, ang, np.nan)
        if np.any(slotted):
            li = np.where(slotted, leader, 0)
            slot_pt = p_now[li] + slot_offsets[:, k]
            v_slot = v_now[li] + 0.25 * (slot_pt - p_now)
            v_des = np.where(slotted[:, None], v_slot, v_des)

        # ---- segment completion --------------------------------------------
        seg_t += dt_s
        alive_s += np.where(alive, dt_s, 0.0)
        hover_s += np.where(alive & (np.linalg.norm(v_now, axis=1) < HOVER_SPEED_MPS), dt_s, 0.0)
        done = np.zeros(n, dtype=bool)
        done |= (m == _MODE_GOTO) & ~stop[rows, s] & (dist < accept[rows, s])
        done |= (m == _MODE_GOTO) & stop[rows, s] & (dist < 0.5) & (np.linalg.norm(v_now, axis=1) < HOVER_SPEED_MPS)
        dty = duty[rows, s]
        done |= (m == _MODE_HOLD) & (dty <= 0) & (seg_t >= dur[rows, s]) & ~finished
        done |= (m == _MODE_HOLD) & (dty > 0) & (seg_t >= dur[rows, s]) & (hover_s >= dty * alive_s) & ~finished
        done |= is_orb & (orbit_acc >= span[rows, s])
        done &= ~slotted & ~finished & alive
        seg = np.where(done, seg + 1, seg)
        seg_t = np.where(done, 0.0, seg_t)
        anchor = done & (seg < nseg)
        anchor[anchor] = here[rows[anchor], seg[anchor]]
        point[rows[anchor], seg[anchor]] = p_now[anchor]
        newly_finished = done & (seg >= nseg)
        gone |= newly_finished & end_on_complete
        finished |= newly_finished

        # ---- wind gust (OU) ---------------------------------------------------
        g = a_ou * g + b_ou * gust_normals[:, k] * gscale
        v_tgt = v_des + g

        # ---- feasibility: speed box, turn rate, response, acceleration -------
        vh = v_tgt[:, :2]
        vh_n = np.linalg.norm(vh, axis=1)
        vh = vh * np.minimum(1.0, vmax / np.maximum(vh_n, 1e-12))[:, None]
        vz = np.clip(v_tgt[:, 2], -descent, climb)
        cur_h = v_now[:, :2]
        cur_n = np.linalg.norm(cur_h, axis=1)
        hd_cur = np.arctan2(cur_h[:, 0], cur_h[:, 1])
        hd_tgt = np.arctan2(vh[:, 0], vh[:, 1])
        mag_t = np.linalg.norm(vh, axis=1)
        dh = np.angle(np.exp(1j * (hd_tgt - hd_cur)))
        resp = np.minimum(1.0, dt_s / tau)
        # Above hover speed the course turns at most omega (and at most a_max / v, the lateral
        # acceleration bound); the speed responds with time constant tau, slowing for sharp turns.
        lim_dh = np.minimum(omega, amax / np.maximum(cur_n, 1e-9)) * dt_s
        turn = np.clip(dh, -lim_dh, lim_dh)
        mag_goal = np.where(np.abs(dh) > lim_dh, mag_t * np.clip(np.cos(dh), 0.15, 1.0), mag_t)
        mag_new = cur_n + (mag_goal - cur_n) * resp
        hd_new = hd_cur + turn
        vh_fast = np.stack([np.sin(hd_new) * mag_new, np.cos(hd_new) * mag_new], axis=1)
        vh_slow = cur_h + (vh - cur_h) * resp[:, None]
        vh_new = np.where((cur_n >= HOVER_SPEED_MPS)[:, None], vh_fast, vh_slow)
        dv_h = vh_new - cur_h
        dv_h_n = np.linalg.norm(dv_h, axis=1)
        # Scaling dv keeps v_new on the segment [v, vh_new]: inside the speed box, course bound kept.
        dv_h = dv_h * np.minimum(1.0, amax * dt_s / np.maximum(dv_h_n, 1e-12))[:, None]
        dv_z = np.clip((vz - v_now[:, 2]) * resp, -azmax * dt_s, azmax * dt_s)
        v_new = v_now + np.concatenate([dv_h, dv_z[:, None]], axis=1)
        moving = alive | (t < start)
        v_now = np.where(moving[:, None], v_new, v_now)
        p_now = np.where(moving[:, None], p_now + v_now * dt_s, p_now)
        # not yet started: stay at the start point at the start velocity
        waiting = t + dt_s < start - 1e-9
        p_now[waiting] = np.array([plans[i].start_position for i in np.flatnonzero(waiting)]).reshape(-1, 3)
        v_now[waiting] = np.array([plans[i].start_velocity for i in np.flatnonzero(waiting)]).reshape(-1, 3)

    return Trajectories(t_grid, pos_out, vel_out, alive_out)
