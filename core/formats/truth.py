"""``truth.jsonl``: ground truth of every object, one state per line (written by ``sim/``).

Frames and units: ``position`` ENU metres about the site origin, ``velocity``
ENU m/s, ``t`` seconds. Read only by the simulator and by evaluation code.
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator

from ..types import TruthState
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

__all__ = ["COLLECTIVE_INTENTS", "FORMATIONS", "KINDS", "iter_truth", "read_truth", "truth_from_dict", "truth_to_dict", "write_truth"]

FIELDS = ("t", "id", "position", "velocity", "kind", "intent", "swarm", "formation", "collective_intent", "target_asset")
KNOWN = frozenset(FIELDS)
KINDS = ("drone", "aircraft", "bird")
FORMATIONS = ("column", "wedge", "diamond", "encirclement", "random", "distributed")
COLLECTIVE_INTENTS = ("reconnaissance", "perimeter_enclosure", "coordinated_attack", "search_pattern", "diversion")


def _check(obj: dict, source: str, line: int):
    c = Checker(source, line)
    t = c.number(obj, "t", required=True)
    oid = c.ident(obj, "id", required=True)
    pos = c.vector(obj, "position", 3, required=True)
    vel = c.vector(obj, "velocity", 3, required=True)
    kind = c.string(obj, "kind", choices=KINDS, nullable=True)
    intent = c.string(obj, "intent", nullable=True)
    swarm = c.ident(obj, "swarm") if obj.get("swarm") is not None else None
    formation = c.string(obj, "formation", choices=FORMATIONS, nullable=True)
    collective = c.string(obj, "collective_intent", choices=COLLECTIVE_INTENTS, nullable=True)
    target = c.string(obj, "target_asset", nullable=True)
    if c.issues:
        return None, c.issues
    return TruthState(
        t=t, id=oid, position=pos, velocity=vel, kind=kind, intent=intent, swarm=swarm, formation=formation,
        collective_intent=collective, target_asset=target, extra=extra_fields(obj, KNOWN),
    ), c.issues


def iter_truth(stream, source: str = "<stream>") -> Iterator[TruthState | FormatIssue]:
    """Yield a :class:`TruthState` per valid line and a :class:`FormatIssue` per problem, in file order."""
    return iter_records(stream, source, _check)


def read_truth(path_or_file) -> ReadResult[TruthState]:
    """Read ``truth.jsonl`` (a path, ``"-"`` for stdin, or a text stream): valid states and every issue."""
    return read_records(path_or_file, iter_truth)


def truth_from_dict(d: dict, source: str = "<dict>", line: int = 1) -> TruthState:
    """Build a validated :class:`TruthState`; raises :class:`FormatError` listing every issue."""
    return record_from_dict(d, _check, source, line)


def truth_to_dict(s: TruthState) -> dict:
    """The JSON object of a truth state: documented field order, ``None`` optionals omitted, extras last."""
    d = {"t": s.t, "id": s.id, "position": list(s.position), "velocity": list(s.velocity)}
    for key in FIELDS[4:]:
        v = getattr(s, key)
        if v is not None:
            d[key] = v
    return put_extra(d, s.extra)


def write_truth(path_or_file, states: Iterable[TruthState]) -> int:
    """Write truth states as JSON Lines (``"-"`` = stdout); returns the number of lines written."""
    return write_lines(path_or_file, states, truth_to_dict, "truth")
