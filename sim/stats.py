"""Per-trajectory kinematic statistics and the paper's Table B-I ranges.

Frame and units: ENU metres (z = altitude AGL, site ground at z = 0),
velocities m/s, time s, headings compass degrees, rates deg/s. Truth
velocities are used as they are (exact, no GPS noise).

Definitions (each computed on one whole trajectory of 60-120 s). Path length
and heading rate are taken on the trajectory sampled every ``sample_s`` = 1 s
(the ~1 Hz rate of the OpenSky ADS-B tracks the paper calibrates against):
both depend on the sampling resolution, and at 10 Hz the centimetre-scale gust
jitter of a hovering drone would add path length and spurious heading rates
that no 1 Hz reference trajectory has. Speeds and hover ratio use every sample.

``speed_mps``
    mean 3-D speed over *moving* samples (speed >= 0.5 m/s): the cruise
    speed of the class; hovering time is measured separately.
``alt_min_m`` / ``alt_max_m``
    lowest / highest altitude AGL; inside the range when both are.
``linearity``
    net horizontal displacement / horizontal path length, first to last
    sample (1 = a straight ground track).
``hover_ratio``
    fraction of samples with 3-D speed < 0.5 m/s.
``heading_var_dps``
    standard deviation of the heading rate (deg/s, wrap-around handled) over
    consecutive sample pairs that both have horizontal speed >= 0.5 m/s
    (heading is undefined at rest); a straight line or a steady constant-rate
    turn gives 0, turning that starts, stops and reverses gives a large value.
ATTACK_VECTOR commitment (final window ``commit_window_s`` = 5 s):
    ``commit_heading_var_dps`` as above inside the window; ``commit_descent_m``
    altitude lost over the window; ``commit_closing`` True when the
    horizontal distance to the target asset decreases at every sample of it.
SWARM_COORDINATION ``heading_sync_deg``
    median over moving samples of ``|member heading - circular-mean heading of
    its group (same swarm and group) at the same time|``: the typical
    synchronisation error (a formation transition or a striker's break-off are
    brief departures, which a median does not let dominate).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .kinematics import HOVER_SPEED_MPS

__all__ = [
    "METRICS",
    "TABLE_B1",
    "TrajectoryStats",
    "heading_sync_deg",
    "inside_ranges",
    "trajectory_stats",
]

INF = float("inf")
METRICS = ("speed_mps", "altitude_m", "linearity", "hover_ratio", "heading_var_dps")

# Table B-I (paper Appendix B) as data: metric -> (low, high). "High (>0.85)" is
# (0.85, 1]; "Low (<15)" is [0, 15). SWARM_COORDINATION: "varies by role" except the
# +-2 deg heading synchronisation.
TABLE_B1: dict[str, dict[str, tuple[float, float]]] = {
    "CIVILIAN_DELIVERY": {"speed_mps": (2, 8), "altitude_m": (20, 120), "linearity": (0.85, 1.0),
                          "hover_ratio": (0.40, 0.70), "heading_var_dps": (0, 15)},
    "AERIAL_PHOTOGRAPHY": {"speed_mps": (0, 6), "altitude_m": (30, 200), "linearity": (0.0, 0.45),
                           "hover_ratio": (0.30, 0.60), "heading_var_dps": (15, 45)},
    "PERIM_SURVEILLANCE": {"speed_mps": (4, 12), "altitude_m": (50, 150), "linearity": (0.50, 0.70),
                           "hover_ratio": (0.10, 0.30), "heading_var_dps": (0, 30)},
    "AREA_RECONNAISSANCE": {"speed_mps": (6, 18), "altitude_m": (80, 300), "linearity": (0.35, 0.60),
                            "hover_ratio": (0.05, 0.20), "heading_var_dps": (20, 60)},
    "ATTACK_VECTOR": {"speed_mps": (10, 30), "altitude_m": (5, 80), "linearity": (0.92, 1.0),
                      "hover_ratio": (0.0, 0.05), "heading_var_dps": (0, 8),
                      "commit_heading_var_dps": (0, 8)},
    "SWARM_COORDINATION": {"heading_sync_deg": (0, 2)},
}
TABLE_B1_TEXT = {
    "CIVILIAN_DELIVERY": ("2-8", "20-120", ">0.85", "0.40-0.70", "<15"),
    "AERIAL_PHOTOGRAPHY": ("0-6", "30-200", "<0.45", "0.30-0.60", "15-45"),
    "PERIM_SURVEILLANCE": ("4-12", "50-150", "0.50-0.70", "0.10-0.30", "<30"),
    "AREA_RECONNAISSANCE": ("6-18", "80-300", "0.35-0.60", "0.05-0.20", "20-60"),
    "ATTACK_VECTOR": ("10-30", "5-80 (decr.)", ">0.92", "0.00-0.05", "<8"),
    "SWARM_COORDINATION": ("by role", "by role", "formation", "varies", "sync +-2 deg"),
}


@dataclass(frozen=True)
class TrajectoryStats:
    """Statistics of one trajectory (units in the names; see the module doc)."""

    duration_s: float
    speed_mps: float
    alt_min_m: float
    alt_max_m: float
    linearity: float
    hover_ratio: float
    heading_var_dps: float
    alt_decreasing: bool
    commit_heading_var_dps: float | None = None
    commit_descent_m: float | None = None
    commit_closing: bool | None = None
    heading_sync_deg: float | None = None

    def as_dict(self) -> dict:
        return asdict(self)


def _heading_rate_dps(vel: np.ndarray, dt_s: float) -> np.ndarray:
    """Heading rates (deg/s) between consecutive samples that both move horizontally."""
    vh = np.hypot(vel[:, 0], vel[:, 1])
    hd = np.degrees(np.arctan2(vel[:, 0], vel[:, 1]))
    ok = (vh[1:] >= HOVER_SPEED_MPS) & (vh[:-1] >= HOVER_SPEED_MPS)
    d = np.mod(hd[1:] - hd[:-1] + 180.0, 360.0) - 180.0
    return d[ok] / dt_s


def trajectory_stats(t_s, position_m, velocity_mps, target_xy_m=None, commit_window_s: float = 5.0,
                     sample_s: float = 1.0) -> TrajectoryStats:
    """Statistics of one trajectory sampled at constant ``dt``.

    ``t_s`` (k,), ``position_m`` (k, 3) ENU, ``velocity_mps`` (k, 3) ENU;
    ``target_xy_m`` the (e, n) of the target asset for the commitment metrics;
    ``sample_s`` the spacing (s) at which path length and heading rate are taken.
    """
    t = np.asarray(t_s, float)
    p = np.asarray(position_m, float)
    v = np.asarray(velocity_mps, float)
    if t.size < 3:
        raise ValueError("a trajectory needs at least 3 samples")
    dt = float(np.median(np.diff(t)))
    speed = np.linalg.norm(v, axis=1)
    moving = speed >= HOVER_SPEED_MPS
    every = max(1, round(sample_s / dt))
    sub = np.r_[np.arange(0, t.size, every), t.size - 1] if (t.size - 1) % every else np.arange(0, t.size, every)
    step = np.hypot(*np.diff(p[sub, :2], axis=0).T)
    path = float(step.sum())
    net = float(np.hypot(*(p[-1, :2] - p[0, :2])))
    sub_even = np.arange(0, t.size, every)
    rates = _heading_rate_dps(v[sub_even], dt * every)
    stats = {
        "duration_s": float(t[-1] - t[0]),
        "speed_mps": float(speed[moving].mean()) if moving.any() else 0.0,
        "alt_min_m": float(p[:, 2].min()),
        "alt_max_m": float(p[:, 2].max()),
        "linearity": net / path if path > 0 else 1.0,
        "hover_ratio": float(np.mean(~moving)),
        "heading_var_dps": float(rates.std()) if rates.size > 1 else 0.0,
        "alt_decreasing": bool(p[-1, 2] < p[0, 2]),
    }
    if target_xy_m is not None:
        w = t >= t[-1] - commit_window_s - 1e-9
        r = _heading_rate_dps(v[w][::every], dt * every)
        dist = np.hypot(*(p[w, :2] - np.asarray(target_xy_m, float)[None, :]).T)
        stats.update(
            commit_heading_var_dps=float(r.std()) if r.size > 1 else 0.0,
            commit_descent_m=float(p[w, 2][0] - p[w, 2][-1]),
            commit_closing=bool(np.all(np.diff(dist) < 0)),
        )
    return TrajectoryStats(**stats)


def heading_sync_deg(velocities_mps: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
    """Per-member median absolute heading deviation (deg) from the group's circular-mean heading.

    ``velocities_mps`` (m, k, 3) ENU of the m members of one group; samples
    where a member is slower than 0.5 m/s horizontally (or not ``alive``) are
    left out of both the mean and the RMS.
    """
    v = np.asarray(velocities_mps, float)
    vh = np.hypot(v[..., 0], v[..., 1])
    ok = vh >= HOVER_SPEED_MPS
    if alive is not None:
        ok &= np.asarray(alive, bool)
    hd = np.arctan2(v[..., 0], v[..., 1])
    s = np.where(ok, np.sin(hd), 0.0).sum(axis=0)
    c = np.where(ok, np.cos(hd), 0.0).sum(axis=0)
    mean = np.arctan2(s, c)[None, :]
    dev = np.degrees(np.angle(np.exp(1j * (hd - mean))))
    out = np.full(v.shape[0], np.nan)
    for i in range(v.shape[0]):
        if ok[i].any():
            out[i] = float(np.median(np.abs(dev[i][ok[i]])))
    return out


def inside_ranges(intent: str, stats: TrajectoryStats) -> dict[str, bool]:
    """Per metric of Table B-I, whether the trajectory lies inside the class's range.

    The altitude is inside when its minimum and maximum both are; for
    ATTACK_VECTOR it must also decrease overall, and the commitment window must
    hold the heading variance under 8 deg/s, lose altitude and close on the target.
    """
    rng = TABLE_B1[intent]
    out: dict[str, bool] = {}
    for key, (lo, hi) in rng.items():
        if key == "altitude_m":
            out[key] = lo <= stats.alt_min_m and stats.alt_max_m <= hi
            if intent == "ATTACK_VECTOR":
                out[key] = out[key] and stats.alt_decreasing
        elif key == "commit_heading_var_dps":
            val = stats.commit_heading_var_dps
            out["commitment"] = (val is not None and lo <= val < hi and (stats.commit_descent_m or 0.0) > 0
                                 and bool(stats.commit_closing))
        else:
            val = getattr(stats, key)
            out[key] = val is not None and np.isfinite(val) and lo <= val <= hi
    return out
