"""The alert engine: paper Table II levels, Table D-III presets, hysteresis and dwell.

Levels (Table II) and their lower score bounds in the default preset:

==============  =====  ======================  ==========================  ===============
Level           T >=   Operator action         Response protocol           Escalation
==============  =====  ======================  ==========================  ===============
BASELINE        0.00   Log & monitor           Passive surveillance        None
ELEVATED        0.25   Notify duty officer     Increase scan rate 2x       Duty officer
HIGH            0.45   Activate alert status   Jamming recommendation      Command centre
CRITICAL        0.65   Emergency protocol      Immediate response units    Multi-agency
SWARM_CRITICAL  0.85   Full lockdown           Coordinated counter-swarm   National level
==============  =====  ======================  ==========================  ===============

Departure from Table II, deliberately: a *single* track cannot be a swarm, so
the score alone never raises SWARM_CRITICAL (a lone track with T >= 0.85 is
CRITICAL). SWARM_CRITICAL is raised when the swarm layer's verdict marks the
track as a member of a hostile swarm *and* the track's own score reaches
``swarm_min_score`` (the ELEVATED bound by default: the track is itself
drone-like). The verdict is optional input (``None`` = no swarm layer).

Presets (Table D-III gives the HIGH trigger: conservative 0.35, default 0.45,
operational 0.60; the other bounds are shifted by the same offset as HIGH and
kept inside (0, 1)):

* conservative: 0.15 / 0.35 / 0.55 / 0.75
* default:      0.25 / 0.45 / 0.65 / 0.85
* operational:  0.40 / 0.60 / 0.80 / 0.95

Approach floor (an addition to Table II, in the spirit of the paper's 30 s
advance-warning horizon): a drone-like track (T at least ``approach_min_score``,
default the ELEVATED bound) whose straight-line course enters an asset's
protection radius within ``critical_horizon_s`` (30 s) is at least CRITICAL,
within ``high_horizon_s`` (60 s) at least HIGH. Eq. 2 scores *whether* a track
is a drone; how soon it reaches an asset decides how urgent the response is,
and with weak evidence (an FHSS link far from camera and microphones) the score
alone would never reach CRITICAL before impact.

Flap control. *Hysteresis*: a level is entered when T reaches its bound and
left downward only when T falls below bound - ``hysteresis``. *Dwell*: after a
change the level is held at least ``min_dwell_s`` seconds before any further
change (up or down), so a track changes level at most once per ``min_dwell_s``
whatever its evidence does; the first change of a new track is immediate.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

__all__ = [
    "LEVELS",
    "LEVEL_INFO",
    "PRESETS",
    "AlertConfig",
    "AlertDecision",
    "AlertEngine",
    "AlertLevelInfo",
    "AlertThresholds",
    "alert_config",
    "swarm_is_hostile",
]

LEVELS: tuple[str, ...] = ("BASELINE", "ELEVATED", "HIGH", "CRITICAL", "SWARM_CRITICAL")


@dataclass(frozen=True)
class AlertLevelInfo:
    """Table II row: what the operator does at this level."""

    level: str
    operator_action: str
    response_protocol: str
    escalation: str


LEVEL_INFO: dict[str, AlertLevelInfo] = {
    "BASELINE": AlertLevelInfo("BASELINE", "Log & monitor", "Passive surveillance", "None"),
    "ELEVATED": AlertLevelInfo("ELEVATED", "Notify duty officer", "Increase scan rate 2x", "Duty officer"),
    "HIGH": AlertLevelInfo("HIGH", "Activate alert status", "Jamming recommendation", "Command centre"),
    "CRITICAL": AlertLevelInfo("CRITICAL", "Emergency protocol", "Immediate response units", "Multi-agency"),
    "SWARM_CRITICAL": AlertLevelInfo("SWARM_CRITICAL", "Full lockdown", "Coordinated counter-swarm", "National level"),
}


@dataclass(frozen=True)
class AlertThresholds:
    """Lower score bounds of ELEVATED, HIGH, CRITICAL and the Table II SWARM band (T in [0, 1])."""

    elevated: float = 0.25
    high: float = 0.45
    critical: float = 0.65
    swarm: float = 0.85

    def __post_init__(self):
        b = (self.elevated, self.high, self.critical, self.swarm)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) and 0.0 < v < 1.0 for v in b):
            raise ValueError(f"alert thresholds must be numbers in (0, 1), got {b}")
        if not all(b[i] < b[i + 1] for i in range(3)):
            raise ValueError(f"alert thresholds must increase ELEVATED < HIGH < CRITICAL < SWARM, got {b}")

    @property
    def bounds(self) -> tuple[float, float, float]:
        """Score bounds of levels 1..3 (ELEVATED, HIGH, CRITICAL)."""
        return (self.elevated, self.high, self.critical)


PRESETS: dict[str, AlertThresholds] = {
    "conservative": AlertThresholds(0.15, 0.35, 0.55, 0.75),
    "default": AlertThresholds(0.25, 0.45, 0.65, 0.85),
    "operational": AlertThresholds(0.40, 0.60, 0.80, 0.95),
}


@dataclass(frozen=True)
class AlertConfig:
    """Thresholds plus flap control: ``hysteresis`` (score units) and ``min_dwell_s`` (s)."""

    thresholds: AlertThresholds = field(default_factory=AlertThresholds)
    hysteresis: float = 0.05
    min_dwell_s: float = 10.0
    swarm_min_score: float | None = None  # None -> thresholds.elevated
    critical_horizon_s: float | None = 30.0
    high_horizon_s: float | None = 60.0
    approach_min_score: float | None = None  # None -> thresholds.elevated

    def __post_init__(self):
        if not (math.isfinite(self.hysteresis) and 0.0 <= self.hysteresis < self.thresholds.elevated):
            raise ValueError(f"hysteresis must be in [0, ELEVATED bound), got {self.hysteresis}")
        if not (math.isfinite(self.min_dwell_s) and self.min_dwell_s >= 0.0):
            raise ValueError(f"min_dwell_s must be >= 0, got {self.min_dwell_s}")

    @property
    def swarm_floor(self) -> float:
        return self.thresholds.elevated if self.swarm_min_score is None else float(self.swarm_min_score)

    @property
    def approach_floor(self) -> float:
        return self.thresholds.elevated if self.approach_min_score is None else float(self.approach_min_score)


def alert_config(preset: str = "default", **overrides) -> AlertConfig:
    """An :class:`AlertConfig` from a Table D-III preset name, with field overrides."""
    if preset not in PRESETS:
        raise ValueError(f"unknown alert preset {preset!r}; choose one of {sorted(PRESETS)}")
    return replace(AlertConfig(thresholds=PRESETS[preset]), **overrides)


HOSTILE_COLLECTIVE_INTENTS = frozenset({"coordinated_attack", "perimeter_enclosure", "diversion"})


def swarm_is_hostile(verdict: Any) -> bool:
    """Read the swarm layer's verdict for one track.

    Accepts None/False (no verdict), True, or a mapping with ``hostile`` (bool)
    or ``collective_intent`` (coordinated_attack, perimeter_enclosure and
    diversion count as hostile).
    """
    if verdict is None or verdict is False:
        return False
    if verdict is True:
        return True
    if isinstance(verdict, Mapping):
        if "hostile" in verdict:
            return bool(verdict["hostile"])
        return str(verdict.get("collective_intent", "")).lower() in HOSTILE_COLLECTIVE_INTENTS
    raise ValueError(f"swarm verdict must be None, a bool or an object, got {type(verdict).__name__}")


@dataclass(frozen=True)
class AlertDecision:
    """The engine's answer for one track at ``t``: current ``level`` and what it means."""

    t: float
    track: Any
    level: str
    previous: str | None
    changed: bool
    target: str
    info: AlertLevelInfo

    @property
    def operator_action(self) -> str:
        return self.info.operator_action


@dataclass
class _State:
    level: int
    t_change: float
    t_last: float


class AlertEngine:
    """Per-track alert levels with hysteresis and minimum dwell.

    ``engine.update(track, t_s, threat, swarm=None) -> AlertDecision``; calls for
    one track must come in non-decreasing ``t_s``.
    """

    def __init__(self, config: AlertConfig | str = "default"):
        self.config = alert_config(config) if isinstance(config, str) else config
        self._state: dict[Any, _State] = {}

    def target_level(self, threat: float, current: int, hostile_swarm: bool, time_to_asset_s: float | None = None) -> int:
        """Level index asked for from level ``current`` (hysteresis applied, no dwell)."""
        cfg = self.config
        if hostile_swarm and threat >= cfg.swarm_floor - (cfg.hysteresis if current == 4 else 0.0):
            return 4
        bounds = cfg.thresholds.bounds
        up = sum(1 for b in bounds if threat >= b)
        cur = min(current, 3)
        if up >= cur:
            level = up
        else:
            # Below the current level: step down only past bound - hysteresis.
            level = sum(1 for k, b in enumerate(bounds, start=1)
                        if (threat >= b - cfg.hysteresis if k <= cur else threat >= b))
        return max(level, self._approach_level(threat, time_to_asset_s))

    def _approach_level(self, threat: float, tau_s: float | None) -> int:
        """Level floor of a drone-like track on course into an asset's radius within the horizons."""
        cfg = self.config
        if tau_s is None or not math.isfinite(tau_s) or threat < cfg.approach_floor:
            return 0
        if cfg.critical_horizon_s is not None and tau_s <= cfg.critical_horizon_s:
            return 3
        if cfg.high_horizon_s is not None and tau_s <= cfg.high_horizon_s:
            return 2
        return 0

    def update(self, track: Any, t_s: float, threat: float, swarm: Any = None,
               time_to_asset_s: float | None = None) -> AlertDecision:
        """Level of ``track`` at time ``t_s`` (s) given fused ``threat`` in [0, 1], an optional swarm
        verdict and the time (s) until its course enters an asset's radius (None/inf: not on course)."""
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f"track {track!r}: time must be finite, got {t_s!r}")
        if isinstance(threat, bool) or not isinstance(threat, (int, float)) or not math.isfinite(threat) or not 0 <= threat <= 1:
            raise ValueError(f"track {track!r} at t={t_s}: threat must be a number in [0, 1], got {threat!r}")
        hostile = swarm_is_hostile(swarm)
        st = self._state.get(track)
        if st is None:
            target = self.target_level(float(threat), 0, hostile, time_to_asset_s)
            self._state[track] = _State(target, t_s if target != 0 else -math.inf, t_s)
            return self._decision(t_s, track, target, None, target != 0, target)
        if t_s < st.t_last:
            raise ValueError(f"track {track!r}: time went backwards ({t_s} < {st.t_last}); feed updates in time order")
        st.t_last = t_s
        target = self.target_level(float(threat), st.level, hostile, time_to_asset_s)
        prev = st.level
        if target != st.level and t_s - st.t_change >= self.config.min_dwell_s:
            st.level, st.t_change = target, t_s
        return self._decision(t_s, track, st.level, prev, st.level != prev, target)

    def level_of(self, track: Any) -> str | None:
        st = self._state.get(track)
        return None if st is None else LEVELS[st.level]

    def forget(self, track: Any) -> None:
        """Drop a deleted track's state."""
        self._state.pop(track, None)

    @staticmethod
    def _decision(t, track, level, prev, changed, target) -> AlertDecision:
        name = LEVELS[level]
        return AlertDecision(t, track, name, None if prev is None else LEVELS[prev], changed, LEVELS[target], LEVEL_INFO[name])
