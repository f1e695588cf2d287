"""Confirmed incidents: the training data of the weight posterior (Eq. 3).

``incidents.jsonl``, one JSON object a line::

    {"t": 812.4, "track": 17,
     "evidence": {"rf": 0.82, "acoustic": null, "visual": 0.64, "context": 0.3},
     "outcome": 1}

``t`` (s) and ``track`` are optional; ``evidence`` components are numbers in
[0, 1] or ``null`` for a modality no sensor could observe (missing, not zero);
``outcome`` is 1 (the track was a confirmed threat) or 0 (it was not).

Every bad line is reported (:class:`IncidentIssue`, ``file:line: field:
message``, 1-based lines) and the rest is read. Two data-level problems are
reported too: a *duplicate* (same track, evidence and outcome as an earlier
line: the later copy is dropped) and a *contradiction* (same track and
evidence, different outcome: every record of the group is dropped, since we
cannot tell which label is right).
"""
from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import IO, Any

import numpy as np
from droneshield.core.formats.common import (
    open_text_file,
    stdin_text,
    undecodable_issue,
)

from .score import COMPONENTS, EvidenceError, check_evidence

__all__ = ["Incident", "IncidentIssue", "IncidentReadResult", "incidents_to_arrays", "read_incidents", "write_incidents"]


@dataclass(frozen=True)
class Incident:
    """One confirmed incident: evidence (None = missing) and outcome 0/1; ``line`` is 1-based."""

    evidence: Mapping[str, float | None]
    outcome: int
    t: float | None = None
    track: Any = None
    line: int | None = None


@dataclass(frozen=True)
class IncidentIssue:
    """A problem in an incidents file: ``file:line: field: message``."""

    file: str
    line: int
    field: str
    message: str
    value: Any = None

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.field}: {self.message}"


@dataclass(frozen=True)
class IncidentReadResult:
    records: list[Incident]
    issues: list[IncidentIssue]


def _reject_constant(name: str):
    raise ValueError(f"non-finite number {name}")


def _parse_line(text: str, fname: str, lineno: int):
    issues: list[IncidentIssue] = []
    bad = undecodable_issue(text, fname, lineno)
    if bad is not None:
        return None, [IncidentIssue(fname, lineno, bad.field, bad.message, bad.value)]
    try:
        obj = json.loads(text, parse_constant=_reject_constant)
    except (json.JSONDecodeError, ValueError) as exc:
        return None, [IncidentIssue(fname, lineno, "<line>", f"not valid JSON ({exc})", text.strip()[:80])]
    if not isinstance(obj, dict):
        return None, [IncidentIssue(fname, lineno, "<line>", "expected a JSON object", obj)]
    t = obj.get("t")
    if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t)):
        issues.append(IncidentIssue(fname, lineno, "t", "expected a finite number of seconds", t))
    track = obj.get("track")
    if track is not None and not isinstance(track, (str, int)):
        issues.append(IncidentIssue(fname, lineno, "track", "expected a string or integer id", track))
    out = obj.get("outcome")
    if isinstance(out, bool) or out not in (0, 1):
        issues.append(IncidentIssue(fname, lineno, "outcome", "expected 0 or 1", out))
    ev = obj.get("evidence")
    clean = None
    if ev is None:
        issues.append(IncidentIssue(fname, lineno, "evidence", f"missing; expected an object with {list(COMPONENTS)}"))
    elif not isinstance(ev, dict):
        issues.append(IncidentIssue(fname, lineno, "evidence", f"expected an object with {list(COMPONENTS)}", ev))
    else:
        for k in COMPONENTS:
            if k not in ev:
                issues.append(IncidentIssue(fname, lineno, f"evidence.{k}", "missing (use null for a missing modality)"))
        for k in ev:
            try:
                check_evidence({k: ev[k]} if k in COMPONENTS else {k: None}, where="evidence")
            except EvidenceError as exc:
                issues.append(IncidentIssue(fname, lineno, f"evidence.{k}", str(exc).split(": ", 1)[-1], ev[k]))
        if not issues:
            clean = check_evidence(ev)
            if all(v is None for v in clean.values()):
                issues.append(IncidentIssue(fname, lineno, "evidence", "every component is null: nothing to learn from"))
    if issues:
        return None, issues
    return Incident(clean, int(out), None if t is None else float(t), track, lineno), []


def read_incidents(path_or_file: str | IO[str]) -> IncidentReadResult:
    """Read and validate an incidents JSONL file (``-`` = stdin). Never raises on bad lines."""
    if hasattr(path_or_file, "read"):
        fname = getattr(path_or_file, "name", "<stream>")
        lines = path_or_file.read().splitlines()
    elif path_or_file == "-":
        fname, lines = "<stdin>", stdin_text().read().splitlines()
    else:
        fname = str(path_or_file)
        with open_text_file(path_or_file) as f:  # a byte that is not UTF-8 is reported for its line
            lines = f.read().splitlines()
    records: list[Incident] = []
    issues: list[IncidentIssue] = []
    for i, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        rec, iss = _parse_line(text, fname, i)
        issues.extend(iss)
        if rec is not None:
            records.append(rec)

    # Duplicates and contradictions: same track and evidence.
    groups: dict = {}
    for r in records:
        key = (repr(r.track), tuple(r.evidence[k] for k in COMPONENTS))
        groups.setdefault(key, []).append(r)
    drop = set()
    for group in groups.values():
        if len(group) < 2:
            continue
        outcomes = {r.outcome for r in group}
        if len(outcomes) > 1:
            lines_s = ", ".join(str(r.line) for r in group)
            for r in group:
                issues.append(
                    IncidentIssue(fname, r.line, "outcome",
                                  f"contradictory: same track and evidence as line(s) {lines_s} with a different outcome; "
                                  "all records of the group dropped", r.outcome)
                )
                drop.add(r.line)
        else:
            first = group[0]
            for r in group[1:]:
                issues.append(IncidentIssue(fname, r.line, "<line>", f"duplicate of line {first.line}; dropped"))
                drop.add(r.line)
    kept = [r for r in records if r.line not in drop]
    issues.sort(key=lambda x: x.line)
    return IncidentReadResult(kept, issues)


def write_incidents(path_or_file: str | IO[str], incidents) -> None:
    """Write incidents as JSONL (``-`` = stdout)."""
    def rows():
        for r in incidents:
            d = {"evidence": {k: r.evidence.get(k) for k in COMPONENTS}, "outcome": int(r.outcome)}
            if r.t is not None:
                d["t"] = float(r.t)
            if r.track is not None:
                d["track"] = r.track
            yield json.dumps(d, allow_nan=False) + "\n"

    if hasattr(path_or_file, "write"):
        path_or_file.writelines(rows())
    elif path_or_file == "-":
        sys.stdout.writelines(rows())
    else:
        with open(path_or_file, "w", encoding="utf-8") as f:
            f.writelines(rows())


def incidents_to_arrays(incidents) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Incidents -> ``(values (n, 4), available (n, 4) bool, outcomes (n,))`` in Eq. 2 order."""
    n = len(incidents)
    values = np.zeros((n, 4))
    avail = np.zeros((n, 4), dtype=bool)
    y = np.zeros(n)
    for i, r in enumerate(incidents):
        for j, k in enumerate(COMPONENTS):
            v = r.evidence.get(k)
            if v is not None:
                values[i, j], avail[i, j] = float(v), True
        y[i] = r.outcome
    return values, avail, y
