"""Tracks + detections -> assessment rows (threat, alert, evidence): layers 4 and 6.

:func:`assess_tracks` runs, for every confirmed track snapshot in time order,
the evidence model (:mod:`.evidence`), the fused score of Eq. 2 with missing
modalities renormalised away (:mod:`.score`) and the alert engine
(:mod:`.alerts`). Each :class:`~droneshield.core.types.Assessment` row carries
``threat``, ``alert`` and ``evidence`` ({rf, acoustic, visual, context}, null =
missing); ``intent``, ``forecast`` and ``swarm`` stay null for the later layers.
``extra["fusion"]`` says what the score was renormalised over, why each
missing modality is missing, the weights used and the operator action.

Swarm verdicts (optional) come as ``{track_id: verdict}`` or a callable
``(track_id, t_s) -> verdict``; see :func:`.alerts.swarm_is_hostile`.
"""
from __future__ import annotations

import math

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from droneshield.core.types import Assessment, Detection, Site, TrackState

from .alerts import AlertConfig, AlertEngine, alert_config
from .evidence import (
    EvidenceBuilder,
    EvidenceConfig,
    asset_entry_time_s,
    association_weights,
)
from .score import PAPER_WEIGHTS, FusionWeights, fuse

__all__ = ["AlertEvent", "alert_timeline", "assess_tracks"]

SwarmInput = Mapping[Any, Any] | Callable[[Any, float], Any] | None


@dataclass(frozen=True)
class AlertEvent:
    """One change of a track's alert level (for the operator's timeline)."""

    t: float
    track: Any
    level: str
    previous: str | None
    threat: float
    operator_action: str
    response_protocol: str
    escalation: str


def assess_tracks(
    site: Site,
    tracks: Iterable[TrackState],
    detections: Iterable[Detection],
    weights: FusionWeights = PAPER_WEIGHTS,
    alerts: str | AlertConfig = "default",
    evidence_config: EvidenceConfig | None = None,
    swarm: SwarmInput = None,
    events: list[AlertEvent] | None = None,
) -> list[Assessment]:
    """Assess every confirmed snapshot of ``tracks`` (ENU m, m/s; t in s), in time order.

    ``events``, when a list, receives an :class:`AlertEvent` at every level change.
    Deleted snapshots end their track's state; tentative ones are skipped.
    """
    cfg = evidence_config or EvidenceConfig()
    detections = list(detections)
    tracks = list(tracks)
    # A deletion record ends its track after the track's last snapshot, whatever time it carries
    # (a tracker stamps it with the last update; a coasted report may come later).
    last_t: dict = {}
    for s in tracks:
        if s.status != "deleted":
            last_t[s.track] = max(last_t.get(s.track, -math.inf), float(s.t))
    tracks = sorted(tracks, key=lambda s: (max(float(s.t), last_t.get(s.track, -math.inf)), 1)
                    if s.status == "deleted" else (float(s.t), 0))
    # Posterior association probabilities (JPDA marginals) over all tracks: a bearing shared by two
    # tracks counts half for each (evidence.association_weights).
    beta = association_weights(site, tracks, detections, cfg) if cfg.soft_association else None
    builder = EvidenceBuilder(site, detections, cfg, association=beta)
    engine = AlertEngine(alert_config(alerts) if isinstance(alerts, str) else alerts)
    w = weights.as_dict()
    rows: list[Assessment] = []
    for snap in tracks:
        if snap.status == "deleted":
            builder.forget(snap.track)
            engine.forget(snap.track)
            continue
        if snap.status != "confirmed":
            continue
        ev = builder.update(snap)
        score = fuse(ev.as_dict(), weights)
        verdict = _verdict(swarm, snap.track, float(snap.t))
        tau_s, asset_id = asset_entry_time_s(snap.position, snap.velocity, site)
        dec = engine.update(snap.track, float(snap.t), score.threat, verdict, tau_s)
        if events is not None and dec.changed:
            events.append(
                AlertEvent(dec.t, dec.track, dec.level, dec.previous, score.threat, dec.info.operator_action,
                           dec.info.response_protocol, dec.info.escalation)
            )
        fusion_info = {
            "renormalised_over": list(score.available),
            "missing": dict(ev.missing),
            "weights": w,
            "cooperative_aircraft": ev.cooperative,
            "operator_action": dec.info.operator_action,
            "time_to_asset_s": tau_s if tau_s != float("inf") else None,
            "asset": asset_id,
            "counts": {m: {"received": n, "expected": round(e, 3)} for m, (n, e) in ev.counts.items()},
        }
        rows.append(
            Assessment(t=float(snap.t), track=snap.track, threat=score.threat, alert=dec.level, evidence=ev.as_dict(),
                       intent=None, forecast=None, swarm=None, extra={"fusion": fusion_info})
        )
    return rows


def _verdict(swarm: SwarmInput, track: Any, t_s: float):
    if swarm is None:
        return None
    if callable(swarm):
        return swarm(track, t_s)
    return swarm.get(track)


def alert_timeline(events: Sequence[AlertEvent]) -> list[str]:
    """Human-readable lines ``t  track  level  action`` for the operator."""
    return [
        f"t={e.t:8.1f}s  track {e.track!s:>6}  {e.previous or '-':>14} -> {e.level:<14}  T={e.threat:.2f}  {e.operator_action}"
        f" ({e.response_protocol}; escalate: {e.escalation})"
        for e in events
    ]
