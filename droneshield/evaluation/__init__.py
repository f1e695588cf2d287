"""Evaluation against ground truth (reads truth; never imported by the online layers).

:mod:`.tracking_metrics` — GOSPA, OSPA, CLEAR-MOT (MOTA, MOTP, ID switches),
RMSE and NEES of track files against truth; :mod:`.nees_diagnostics` — where a
mean NEES comes from (its chi-square tail, the truth's motion at each sample);
:mod:`.crlb` — single-scan and posterior Cramér–Rao bounds of the sensor geometry.
"""
from .crlb import crlb_rmse_m, fisher_information, posterior_crlb, single_scan_crlb
from .nees_diagnostics import MOTION_CLASSES, nees_by_truth_motion, nees_tail_breakdown, truth_motion_class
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
    "MOTION_CLASSES",
    "TrackTable",
    "TrackingScores",
    "TruthTable",
    "crlb_rmse_m",
    "evaluate_tracks",
    "fisher_information",
    "gospa",
    "nees_by_truth_motion",
    "nees_interval",
    "nees_tail_breakdown",
    "ospa",
    "posterior_crlb",
    "single_scan_crlb",
    "truth_motion_class",
]
