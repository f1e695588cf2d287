"""Threat fusion and the alert engine (paper layers 4 and 6).

Public API::

    from droneshield.fusion import assess_tracks, fuse, AlertEngine, EvidenceBuilder, FusionWeights

    rows = assess_tracks(site, track_snapshots, detections, weights=PAPER_WEIGHTS, alerts="default")

* :mod:`.evidence` -- per-track R, A, V, C over a sliding window; None = missing modality.
* :mod:`.score` -- Eq. 2 with the weights renormalised over the available modalities.
* :mod:`.weights` -- Dirichlet-Bayesian weight posterior (Eq. 3; cvxpy MAP, MCMC intervals),
  the versioned weights file.
* :mod:`.incidents` -- the incidents file the weights are learned from.
* :mod:`.alerts` -- Table II levels, Table D-III presets, hysteresis, dwell, approach floor,
  swarm verdict.
* :mod:`.assess` -- the pipeline from tracks to assessment rows.

Frame and units: ENU metres and m/s about the site origin, time in seconds, all
evidence and scores probabilities in [0, 1]. This layer imports only
``droneshield.core`` and ``droneshield.tracking`` and never reads ground truth.
"""
from .alerts import LEVEL_INFO, LEVELS, PRESETS, AlertConfig, AlertEngine, alert_config
from .assess import AlertEvent, alert_timeline, assess_tracks
from .evidence import EvidenceBuilder, EvidenceConfig, TrackEvidence
from .score import (
    COMPONENTS,
    PAPER_WEIGHTS,
    EvidenceError,
    FusionWeights,
    fuse,
    fuse_arrays,
)

__all__ = [
    "COMPONENTS",
    "LEVELS",
    "LEVEL_INFO",
    "PAPER_WEIGHTS",
    "PRESETS",
    "AlertConfig",
    "AlertEngine",
    "AlertEvent",
    "EvidenceBuilder",
    "EvidenceConfig",
    "EvidenceError",
    "FusionWeights",
    "TrackEvidence",
    "alert_config",
    "alert_timeline",
    "assess_tracks",
    "fuse",
    "fuse_arrays",
]
