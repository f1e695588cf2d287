"""Scenario environment: wind, light, weather and ambient acoustic noise.

Wind is a Beaufort number 0..5 (it sets the residual gust that perturbs every
object's motion, see :mod:`.kinematics`); ``time_of_day`` is ``day`` or
``night``; ``weather`` ``clear``, ``rain`` or ``fog``; ``acoustic_noise``
``rural``, ``suburban`` or ``urban``.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ACOUSTIC_NOISE", "TIMES_OF_DAY", "WEATHERS", "Environment"]

TIMES_OF_DAY = ("day", "night")
WEATHERS = ("clear", "rain", "fog")
ACOUSTIC_NOISE = ("rural", "suburban", "urban")


@dataclass(frozen=True)
class Environment:
    """Conditions of one run (see the module doc for the allowed values)."""

    wind_beaufort: float = 2.0
    time_of_day: str = "day"
    weather: str = "clear"
    acoustic_noise: str = "suburban"

    def __post_init__(self):
        if not 0 <= float(self.wind_beaufort) <= 5:
            raise ValueError(f"environment.wind_beaufort: must be 0..5, got {self.wind_beaufort!r}")
        for name, allowed in (("time_of_day", TIMES_OF_DAY), ("weather", WEATHERS), ("acoustic_noise", ACOUSTIC_NOISE)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"environment.{name}: expected one of {list(allowed)}, got {getattr(self, name)!r}")
