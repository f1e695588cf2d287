"""Track scoring, confirmation and deletion, vectorised over tracks.

Each track carries, as arrays over all tracks:

* ``llr`` — the track score, a log-likelihood ratio of "target" against
  "false alarms" (Sittler / Blackman's sequential score). A detection
  opportunity (a scan of a sensor whose coverage holds the track) adds

  .. math::  \\Delta L = \\ln P_D + \\ln \\mathcal N(y; 0, S) - \\ln \\lambda
             \\quad\\text{(hit)},\\qquad \\Delta L = \\ln(1 - P_D) \\quad\\text{(miss)}

  with :math:`\\lambda` the false-alarm density of the sensor in its
  measurement space. ``llr_max`` is its running maximum.
* ``hist`` — the hit/miss history of the last opportunities as bits of an
  unsigned integer (newest in bit 0) for M-of-N confirmation; ``n_opp`` the
  number of opportunities since birth and ``misses`` the consecutive misses.

Rules (all configurable in :class:`~droneshield.tracking.config.TrackerConfig`):

* a tentative track is **confirmed** when at least M of its last N
  opportunities were hits (or, with ``llr_confirm`` set, when ``llr`` reaches
  it); it is **dropped** when N opportunities have passed without
  confirmation, or after ``tentative_max_coast_s`` without an update;
* a confirmed track is **deleted** after ``max_misses`` consecutive misses
  by every sensor that has detected it, after ``max_coast_s`` without
  any update, when ``llr`` falls ``llr_drop`` below ``llr_max`` or below
  ``llr_floor`` (no more likely a target than clutter), or when its
  horizontal position sigma exceeds ``max_position_sigma_m`` (any track).

Opportunities: only a sensor that has detected the track before can miss it
(for the types in ``TrackerConfig.shared_visibility``, any sensor of that type
covering a passive-only track that one of them detected), so a sensor that
cannot see a target, or is silent, neither confirms nor deletes it. A track
whose gated detections all went to other tracks has been missed: the sensors
resolve targets, one report each (only the members of a range-parameterised
group, which share their sensor's bearings by design, are exempt; see
``Tracker._scan_update``).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["CONFIRMED", "DELETED", "STATUS_NAMES", "TENTATIVE", "ScoreRules", "record_opportunity", "wald_thresholds"]

TENTATIVE, CONFIRMED, DELETED = 0, 1, 2
STATUS_NAMES = ("tentative", "confirmed", "deleted")


def record_opportunity(hist: np.ndarray, n_opp: np.ndarray, misses: np.ndarray, hit: np.ndarray, n: int):
    """Shift one opportunity (``hit`` bool array) into the histories; returns new arrays."""
    mask = np.uint64((1 << n) - 1)
    hist = ((hist << np.uint64(1)) | hit.astype(np.uint64)) & mask
    return hist, n_opp + 1, np.where(hit, 0, misses + 1)


def wald_thresholds(false_track_prob: float, missed_track_prob: float) -> tuple[float, float]:
    """Wald's sequential-test thresholds on the track LLR: (confirm, reject).

    With alpha the accepted probability of confirming a false track and beta that
    of rejecting a true one, confirm at :math:`\\ln((1-\\beta)/\\alpha)` and reject at
    :math:`\\ln(\\beta/(1-\\alpha))` (Wald 1945; Blackman & Popoli 6.2).
    """
    a, b = float(false_track_prob), float(missed_track_prob)
    return float(np.log((1.0 - b) / a)), float(np.log(b / (1.0 - a)))


@dataclass(frozen=True)
class ScoreRules:
    """Confirmation and deletion rules (see module docstring); times in seconds."""

    m: int = 3
    n: int = 5
    llr_confirm: float | None = None
    rule: str = "mofn"
    llr_reject: float = -np.inf
    max_misses: int = 6
    max_coast_s: float = 6.0
    llr_drop: float = 20.0
    tentative_max_coast_s: float = 3.0
    max_position_sigma_m: float = 120.0
    llr_floor: float = 0.0

    @classmethod
    def from_config(cls, confirm: Mapping, delete: Mapping) -> ScoreRules:
        llr_confirm, llr_reject = confirm.get("llr_confirm"), -np.inf
        if llr_confirm == "wald":
            llr_confirm, llr_reject = wald_thresholds(float(confirm.get("false_track_prob", 1e-4)),
                                                      float(confirm.get("missed_track_prob", 0.1)))
        elif llr_confirm is not None:
            llr_confirm = float(llr_confirm)
        rule = confirm.get("rule") or ("mofn" if llr_confirm is None else "llr")
        return cls(
            m=int(confirm["m"]),
            n=int(confirm["n"]),
            llr_confirm=llr_confirm,
            rule=rule,
            llr_reject=llr_reject,
            max_misses=int(delete["max_misses"]),
            max_coast_s=float(delete["max_coast_s"]),
            llr_drop=float(delete["llr_drop"]),
            tentative_max_coast_s=float(delete["tentative_max_coast_s"]),
            max_position_sigma_m=float(delete["max_position_sigma_m"]),
            llr_floor=float(delete["llr_floor"]),
        )

    def birth_hits(self, n_detections: int) -> int:
        """Hits credited to a new track: one, however many detections started it.

        A triangulated start from several asynchronous bearings is still one
        noisy fix; M - 1 further hits must confirm it (this keeps the poorly
        localised first seconds of passive tracks out of the confirmed output).
        """
        return 1

    def hits_in_window(self, hist: np.ndarray) -> np.ndarray:
        """Number of hits among the last N opportunities."""
        return np.bitwise_count(hist & np.uint64((1 << self.n) - 1)).astype(np.int64)

    def confirms(self, hist: np.ndarray, llr: np.ndarray) -> np.ndarray:
        """Bool: would a tentative track with this history/score be confirmed."""
        by_llr = llr >= (np.inf if self.llr_confirm is None else self.llr_confirm)
        if self.rule == "llr":
            return by_llr
        by_mofn = self.hits_in_window(hist) >= self.m
        return by_mofn | by_llr if self.rule == "either" else by_mofn

    def drops_tentative(self, n_opp: np.ndarray, t_since_update_s: np.ndarray, llr: np.ndarray | None = None) -> np.ndarray:
        """Bool: a tentative track that failed to confirm in time.

        M-of-N (alone or with the score): N opportunities passed; score alone: the
        score fell to Wald's lower threshold (``llr_reject``) or 4 N opportunities
        passed undecided. Either way after ``tentative_max_coast_s`` without update.
        """
        coast = t_since_update_s > self.tentative_max_coast_s
        if self.rule == "llr":
            low = np.zeros(len(n_opp), bool) if llr is None else llr <= self.llr_reject
            return low | (n_opp >= 4 * self.n) | coast
        return (n_opp >= self.n) | coast

    def deletes_confirmed(self, misses: np.ndarray, t_since_update_s: np.ndarray, llr: np.ndarray, llr_max: np.ndarray) -> np.ndarray:
        """Bool: a confirmed track to delete (misses, coasting time or score drop)."""
        return (
            (misses >= self.max_misses)
            | (t_since_update_s > self.max_coast_s)
            | (llr < llr_max - self.llr_drop)
            | (llr < self.llr_floor)
        )
