"""Scenario simulator: bounded kinematics for the six BICE intent classes, swarms,
confusers, simulated sensors, named YAML scenarios.

Frame and units everywhere: ENU metres about the site origin (z = altitude AGL),
m/s, seconds, compass degrees. Start with :func:`load_scenario` and
:func:`simulate`; ``droneshield simulate`` and ``droneshield report kinematics``
are the command-line doors. Heavy modules are imported on first use.
"""
from __future__ import annotations

__all__ = ["load_scenario", "named_scenarios", "simulate"]


def __getattr__(name):
    if name in __all__:
        from . import scenario

        return getattr(scenario, name)
    raise AttributeError(name)
