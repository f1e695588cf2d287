"""The Table B-I kinematics report: simulate n trajectories per intent class and
compare their statistics (:mod:`.stats`) with the paper's ranges.

Frame and units as in :mod:`.stats`. Every trajectory lasts U(60, 120) s, is
flown by the bounded dynamics in the given wind, and draws its plan and gusts
from its own stream (seed, class, index). SWARM_COORDINATION trajectories are
the members of swarms of 5-12 drones (random formation and collective intent,
half with a formation transition at 30-60 s).
"""
from __future__ import annotations

import numpy as np

from .intents import INTENT_CLASSES, PlanContext, make_plan
from .kinematics import beaufort_gust_sigma_mps, integrate
from .stats import (
    METRICS,
    TABLE_B1,
    TABLE_B1_TEXT,
    heading_sync_deg,
    inside_ranges,
    trajectory_stats,
)
from .swarms import COLLECTIVE_INTENTS, FORMATIONS, SwarmSpec, make_swarm

__all__ = ["format_report", "kinematics_report"]

_DT = 0.1


def _gusts(seed, cls_i, n, k):
    return np.stack([np.random.default_rng([seed, 100 + cls_i, i]).standard_normal((k, 3)) for i in range(n)])


def _single_class(intent, cls_i, n, seed, beaufort, sample_s):
    ctx = PlanContext()
    plans, durations, targets = [], [], []
    for i in range(n):
        rng = np.random.default_rng([seed, cls_i, i])
        d = float(rng.uniform(60.0, 120.0))
        plan, tgt = make_plan(intent, rng, d, ctx)
        plans.append(plan)
        durations.append(d)
        targets.append(tgt)
    T = max(durations)
    k = round(T / _DT) + 1
    traj = integrate(plans, T, _DT, beaufort_gust_sigma_mps(beaufort), _gusts(seed, cls_i, n, k))
    rows = []
    for i in range(n):
        m = traj.alive[i] & (traj.t_s <= durations[i] + 1e-9)
        tgt_xy = (0.0, 0.0) if targets[i] is not None else None
        st = trajectory_stats(traj.t_s[m], traj.position[i, m], traj.velocity[i, m], target_xy_m=tgt_xy,
                              sample_s=sample_s)
        rows.append(st)
    return rows


def _swarm_class(cls_i, n, seed, beaufort, sample_s):
    ctx = PlanContext(asset_ids=("A1", "A2"), asset_positions=((0.0, 0.0, 0.0), (600.0, -400.0, 0.0)))
    plans, groups, durations = [], [], []
    s = 0
    while len(plans) < n:
        rng = np.random.default_rng([seed, cls_i, s])
        d = float(rng.uniform(60.0, 120.0))
        size = int(rng.integers(5, 13))
        form = str(rng.choice(FORMATIONS))
        trans = ((float(rng.uniform(30.0, 60.0)), str(rng.choice(FORMATIONS))),) if rng.random() < 0.5 else ()
        spec = SwarmSpec(id=f"S{s}", size=size, formation=form, collective_intent=str(rng.choice(COLLECTIVE_INTENTS)),
                         spacing_m=float(rng.uniform(15.0, 40.0)), transitions=trans)
        members = make_swarm(spec, rng, d, ctx, first_index=len(plans))
        for mem in members:
            groups.append((s, mem.group))
            durations.append(d)
            plans.append(mem.plan)
        s += 1
    T = max(durations)
    k = round(T / _DT) + 1
    traj = integrate(plans, T, _DT, beaufort_gust_sigma_mps(beaufort), _gusts(seed, cls_i, len(plans), k))
    sync = np.full(len(plans), np.nan)
    keys = np.array([f"{a}:{b}" for a, b in groups])
    for key in np.unique(keys):
        idx = np.flatnonzero(keys == key)
        alive = traj.alive[idx] & (traj.t_s[None, :] <= durations[idx[0]] + 1e-9)
        sync[idx] = heading_sync_deg(np.nan_to_num(traj.velocity[idx]), alive)
    rows = []
    for i in range(n):  # the first n members
        m = traj.alive[i] & (traj.t_s <= durations[i] + 1e-9)
        st = trajectory_stats(traj.t_s[m], traj.position[i, m], traj.velocity[i, m], sample_s=sample_s)
        rows.append(type(st)(**{**st.as_dict(), "heading_sync_deg": float(sync[i])}))
    return rows


def kinematics_report(n: int = 200, seed: int = 0, beaufort: float = 3.0, sample_s: float = 1.0) -> dict[str, dict]:
    """Per class: the median and 5-95 % band of each statistic, the Table B-I range,
    the share of trajectories inside each range and inside all of them. ``sample_s``
    is the spacing (s) at which path length and heading rate are taken (see :mod:`.stats`)."""
    if n < 1:
        raise ValueError("--n must be at least 1")
    out: dict[str, dict] = {}
    for cls_i, intent in enumerate(INTENT_CLASSES):
        rows = _swarm_class(cls_i, n, seed, beaufort, sample_s) if intent == "SWARM_COORDINATION" else \
            _single_class(intent, cls_i, n, seed, beaufort, sample_s)
        checks = [inside_ranges(intent, r) for r in rows]
        stats: dict[str, dict] = {}
        fields = ["speed_mps", "alt_min_m", "alt_max_m", "linearity", "hover_ratio", "heading_var_dps"]
        if intent == "ATTACK_VECTOR":
            fields += ["commit_heading_var_dps", "commit_descent_m"]
        if intent == "SWARM_COORDINATION":
            fields += ["heading_sync_deg"]
        for f in fields:
            x = np.array([getattr(r, f) for r in rows], float)
            stats[f] = {"median": float(np.nanmedian(x)), "p5": float(np.nanpercentile(x, 5)),
                        "p95": float(np.nanpercentile(x, 95))}
        keys = list(checks[0].keys())
        out[intent] = {
            "n": len(rows),
            "stats": stats,
            "table_b1": {k: list(v) for k, v in TABLE_B1[intent].items()},
            "table_b1_text": dict(zip(METRICS, TABLE_B1_TEXT[intent])),
            "inside_pct": {k: 100.0 * float(np.mean([c[k] for c in checks])) for k in keys},
            "inside_all_pct": 100.0 * float(np.mean([all(c.values()) for c in checks])),
        }
    return out


def format_report(rep: dict[str, dict], n: int, seed: int, beaufort: float) -> str:
    """Plain-text table of :func:`kinematics_report`."""
    lines: list[str] = [(f"Kinematics vs paper Table B-I: {n} trajectories per class, seed {seed}, "
                        f"wind Beaufort {beaufort:g}; median [5%-95%]")]
    label = {"speed_mps": "speed m/s", "altitude_m": "alt m AGL", "linearity": "linearity", "hover_ratio": "hover ratio",
             "heading_var_dps": "heading var deg/s", "commitment": "commit (final 5 s)",
             "heading_sync_deg": "heading sync deg"}
    for intent, r in rep.items():
        lines.append("")
        lines.append(f"{intent}  (inside all ranges: {r['inside_all_pct']:.1f}% of {r['n']})")
        s = r["stats"]

        def band(f, fmt="{:.2f}", s=s):
            v = s[f]
            return f"{fmt.format(v['median'])} [{fmt.format(v['p5'])}-{fmt.format(v['p95'])}]"

        rows = [("speed_mps", band("speed_mps")),
                ("altitude_m", f"min {band('alt_min_m', '{:.0f}')}  max {band('alt_max_m', '{:.0f}')}"),
                ("linearity", band("linearity")), ("hover_ratio", band("hover_ratio")),
                ("heading_var_dps", band("heading_var_dps", "{:.1f}"))]
        if intent == "ATTACK_VECTOR":
            rows.append(("commitment", (f"heading var {band('commit_heading_var_dps', '{:.1f}')}, "
                                       f"descent m {band('commit_descent_m', '{:.1f}')}")))
        if intent == "SWARM_COORDINATION":
            rows.append(("heading_sync_deg", band("heading_sync_deg")))
        text = r["table_b1_text"]
        for key, val in rows:
            paper = text.get(key, "<8 deg/s, descending" if key == "commitment" else "+-2")
            pct = r["inside_pct"].get(key)
            pct_s = f"{pct:5.1f}%" if pct is not None else "   n/a"
            lines.append(f"  {label[key]:<20} {val:<44} Table B-I {paper:<14} inside {pct_s}")
    return "\n".join(lines)
