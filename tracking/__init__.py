"""Multi-sensor multi-target tracking (``droneshield.tracking``).

Public API::

    from droneshield.tracking import Tracker, TrackerConfig, track_file

    tracker = Tracker(site, config)            # dict, YAML/JSON path, TrackerConfig or None
    snaps = tracker.process(detections)        # confirmed tracks updated by this batch
    tracker.tracks("confirmed"); tracker.stats; tracker.flush()

Swappable parts, each a small protocol selected by name in the config or
passed as an object: :class:`MotionModel` (``motion``), :class:`Filter`
(``filter``), :class:`Associator` (``associator``), :class:`Initiator`
(``initiator``). See ``docs/tracker.md``.

Frame and units everywhere: ENU metres about the site origin, m/s, seconds,
degrees in the value types. This layer imports only :mod:`droneshield.core`.
"""
from .association import GNN, JPDA, Assignment, AssociationProblem, Associator
from .config import TrackerConfig, load_tracker_config, register
from .initiation import AutoInitiator, Initiator, NewTrack
from .tracker import Tracker, track_file

try:  # written by the tracking-models engineer
    from .filters import Filter
    from .motion import MotionModel
except ImportError:  # pragma: no cover - only while those modules are absent
    Filter = MotionModel = None

__all__ = [
    "GNN",
    "JPDA",
    "Assignment",
    "AssociationProblem",
    "Associator",
    "AutoInitiator",
    "Filter",
    "Initiator",
    "MotionModel",
    "NewTrack",
    "Tracker",
    "TrackerConfig",
    "load_tracker_config",
    "register",
    "track_file",
]
