"""``assessments.jsonl``: per-track threat assessment rows (written by fusion/intent/swarm).

Units: ``threat`` and every ``evidence`` value a probability in [0, 1];
``forecast`` maps a horizon in seconds (a JSON key such as ``"30"``) to a
predicted ENU position in metres about the site origin; ``time_to_target_s``
seconds; ``t`` seconds.
"""
from __future__ import annotations

import re
from collections.abc import Iterable, Iterator

from ..types import Assessment
from .common import (
    Checker,
    FormatIssue,
    ReadResult,
    extra_fields,
    iter_records,
    put_extra,
    read_records,
    record_from_dict,
    write_lines,
)
from .truth import COLLECTIVE_INTENTS, FORMATIONS

__all__ = [
    "ALERT_LEVELS",
    "EVIDENCE_KEYS",
    "PROBS_SUM_TOL",
    "assessment_from_dict",
    "assessment_to_dict",
    "iter_assessments",
    "read_assessments",
    "write_assessments",
]

FIELDS = ("t", "track", "threat", "alert", "evidence", "intent", "forecast", "swarm")
KNOWN = frozenset(FIELDS)
ALERT_LEVELS = ("BASELINE", "ELEVATED", "HIGH", "CRITICAL", "SWARM_CRITICAL")
EVIDENCE_KEYS = ("rf", "acoustic", "visual", "context")
# Intent probabilities must sum to 1 within this (writers write exact floats, never rounded).
PROBS_SUM_TOL = 1e-6
_HORIZON = re.compile(r"[0-9]+(\.[0-9]+)?")


def _check_intent(c: Checker, v: dict):
    ci = c.sub("intent.")
    cls = ci.string(v, "class", required=True)
    probs = ci.obj(v, "probs", required=True)
    if probs is not None:
        cp = ci.sub("probs.")
        total, ok = 0.0, True
        for name, p in probs.items():
            x = cp.number_value(name, p, 0.0, 1.0)
            if x is None:
                ok = False
            else:
                total += x
        if ok and abs(total - 1.0) > PROBS_SUM_TOL:
            ci.add("probs", f"expected probabilities summing to 1 (within {PROBS_SUM_TOL:g}), got sum {total!r}", probs)
        if cls is not None and cls not in probs:
            ci.add("class", f"expected one of the classes in probs ({', '.join(probs)}), got {cls!r}", cls)


def _check_forecast(c: Checker, v: dict):
    out = {}
    for key, p in v.items():
        if not _HORIZON.fullmatch(key):
            c.add(f"forecast.{key}", f"expected a key that is a horizon in seconds such as \"30\" or \"7.5\", got {key!r}", key)
            continue
        vec = c.vector_value(f"forecast.{key}", p, 3)
        if vec is not None:
            out[key] = vec
    return out


def _check_swarm(c: Checker, v: dict):
    cs = c.sub("swarm.")
    cs.ident(v, "id", required=True)
    cs.id_list(v, "members", required=True)
    cs.string(v, "formation", choices=FORMATIONS, nullable=True)
    cs.string(v, "collective_intent", choices=COLLECTIVE_INTENTS, nullable=True)
    cs.string(v, "target_asset", nullable=True)
    cs.number(v, "time_to_target_s", lo=0.0, nullable=True)


def _check(obj: dict, source: str, line: int):
    c = Checker(source, line)
    t = c.number(obj, "t", required=True)
    track = c.ident(obj, "track", required=True)
    threat = c.number(obj, "threat", required=True, lo=0.0, hi=1.0)
    alert = c.string(obj, "alert", required=True, choices=ALERT_LEVELS)
    evidence = c.obj(obj, "evidence", required=True)
    if evidence is not None:
        ce = c.sub("evidence.")
        for k in EVIDENCE_KEYS:
            if k not in evidence:
                ce.missing(k, "null when the modality is missing")
            else:
                ce.number(evidence, k, lo=0.0, hi=1.0, nullable=True)
        for k in evidence:
            if k not in EVIDENCE_KEYS:
                ce.number(evidence, k, lo=0.0, hi=1.0, nullable=True)
    intent = c.obj(obj, "intent", nullable=True)
    if intent is not None:
        _check_intent(c, intent)
    forecast = c.obj(obj, "forecast", nullable=True)
    if forecast is not None:
        forecast = _check_forecast(c, forecast)
    swarm = c.obj(obj, "swarm", nullable=True)
    if swarm is not None:
        _check_swarm(c, swarm)
    if c.issues:
        return None, c.issues
    return Assessment(
        t=t, track=track, threat=threat, alert=alert, evidence=dict(evidence), intent=intent,
        forecast=forecast, swarm=swarm, extra=extra_fields(obj, KNOWN),
    ), c.issues


def iter_assessments(stream, source: str = "<stream>") -> Iterator[Assessment | FormatIssue]:
    """Yield an :class:`Assessment` per valid line and a :class:`FormatIssue` per problem, in file order."""
    return iter_records(stream, source, _check)


def read_assessments(path_or_file) -> ReadResult[Assessment]:
    """Read ``assessments.jsonl`` (a path, ``"-"`` for stdin, or a text stream): valid rows and every issue."""
    return read_records(path_or_file, iter_assessments)


def assessment_from_dict(d: dict, source: str = "<dict>", line: int = 1) -> Assessment:
    """Build a validated :class:`Assessment`; raises :class:`FormatError` listing every issue."""
    return record_from_dict(d, _check, source, line)


def assessment_to_dict(a: Assessment) -> dict:
    """The JSON object of an assessment row in the documented field order, extras last."""
    forecast = None if a.forecast is None else {str(k): list(v) for k, v in a.forecast.items()}
    d = {
        "t": a.t,
        "track": a.track,
        "threat": a.threat,
        "alert": a.alert,
        "evidence": {k: a.evidence.get(k) for k in EVIDENCE_KEYS} | {k: v for k, v in a.evidence.items() if k not in EVIDENCE_KEYS},
        "intent": None if a.intent is None else dict(a.intent),
        "forecast": forecast,
        "swarm": None if a.swarm is None else dict(a.swarm),
    }
    return put_extra(d, a.extra)


def write_assessments(path_or_file, rows: Iterable[Assessment]) -> int:
    """Write assessment rows as JSON Lines (``"-"`` = stdout); returns the number of lines written."""
    return write_lines(path_or_file, rows, assessment_to_dict, "assessment")
