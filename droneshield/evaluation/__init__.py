"""Evaluation against ground truth (reads truth; never imported by the online layers).

:mod:`.tracking_metrics` — GOSPA, OSPA, CLEAR-MOT (MOTA, MOTP, ID switches),
RMSE and NEES of track files against truth; :mod:`.crlb` — single-scan and
posterior Cramér–Rao bounds of the sensor geometry.
"""
from .crlb import crlb_rmse_m, fisher_information, posterior_crlb, single_scan_crlb
from .tracking_metrics import (
    TrackingScores,
    TrackTable,
    TruthTable,
    evaluate_tracks,
    gospa,
    nees_interval,
    ospa,
)

__all__ = [
    "TrackTable",
    "TrackingScores",
    "TruthTable",
    "crlb_rmse_m",
    "evaluate_tracks",
    "fisher_information",
    "gospa",
    "nees_interval",
    "ospa",
    "posterior_crlb",
    "single_scan_crlb",
]
