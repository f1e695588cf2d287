"""Evaluation against ground truth (reads truth; never imported by the online layers).

:mod:`.tracking_metrics` — GOSPA, OSPA, CLEAR-MOT (MOTA, MOTP, ID switches),
RMSE and NEES of track files against truth; :mod:`.crlb` — single-scan and
posterior Cramér–Rao bounds of the sensor geometry.
"""
from .crlb import crlb_rmse_m, fisher_information, posterior_crlb, single_scan_crlb
from .tracking_metrics import TrackingScores, TruthTable, TrackTable, evaluate_tracks, gospa, nees_interval, ospa

__all__ = [
    "evaluate_tracks",
    "TrackingScores",
    "TruthTable",
    "TrackTable",
    "gospa",
    "ospa",
    "nees_interval",
    "single_scan_crlb",
    "crlb_rmse_m",
    "fisher_information",
    "posterior_crlb",
]
