"""``tracks.jsonl``: track snapshots, one per line (written by the tracker).

Frames and units: ``position`` ENU metres about the site origin, ``velocity``
ENU m/s, ``covariance`` the 6x6 state covariance in the order
(e, n, u, ve, vn, vu) with units m^2, m^2/s, m^2/s^2; ``t`` seconds.
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from ..types import TRACK_STATUSES, Site, TrackState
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

__all__ = ["PSD_RTOL", "SYMMETRY_RTOL", "iter_tracks", "read_tracks", "track_from_dict", "track_to_dict", "write_tracks"]

FIELDS = ("t", "track", "status", "position", "velocity", "covariance", "detections", "sensors")
KNOWN = frozenset(FIELDS)
# A covariance is symmetric when |P - P^T| <= SYMMETRY_RTOL * max|P| elementwise, and positive
# semi-definite when its smallest eigenvalue >= -PSD_RTOL * its largest (float round-off allowance).
SYMMETRY_RTOL = 1e-9
PSD_RTOL = 1e-9


def check_covariance(c: Checker, key: str, v):
    """A 6x6 symmetric positive semi-definite matrix of finite numbers, as a tuple of row tuples."""
    if type(v) is not list or len(v) != 6:
        c.add(key, f"expected a 6x6 array (6 rows of 6 numbers), got {f'{len(v)} rows' if type(v) is list else type(v).__name__}", v)
        return None
    rows = []
    for i, row in enumerate(v):
        r = c.vector_value(f"{key}[{i}]", row, 6)
        if r is None:
            return None
        rows.append(r)
    P = np.array(rows)
    scale = float(np.max(np.abs(P))) or 1.0
    asym = float(np.max(np.abs(P - P.T)))
    if asym > SYMMETRY_RTOL * scale:
        i, j = np.unravel_index(int(np.argmax(np.abs(P - P.T))), P.shape)
        c.add(key, f"expected a symmetric matrix, got [{i}][{j}]={P[i, j]!r} but [{j}][{i}]={P[j, i]!r}", v)
        return None
    eig = np.linalg.eigvalsh(0.5 * (P + P.T))
    if eig[0] < -PSD_RTOL * max(float(eig[-1]), 0.0):
        c.add(key, f"expected a positive semi-definite matrix, got smallest eigenvalue {eig[0]:.6g}", v)
        return None
    return tuple(rows)


def _make_check(sensor_ids):
    def _check(obj: dict, source: str, line: int):
        c = Checker(source, line)
        t = c.number(obj, "t", required=True)
        track = c.ident(obj, "track", required=True)
        status = c.string(obj, "status", required=True, choices=TRACK_STATUSES)
        pos = c.vector(obj, "position", 3, required=True)
        vel = c.vector(obj, "velocity", 3, required=True)
        cov = None
        if "covariance" not in obj:
            c.missing("covariance")
        else:
            cov = check_covariance(c, "covariance", obj["covariance"])
        dets = c.id_list(obj, "detections")
        sensors = c.id_list(obj, "sensors", strings_only=True)
        if sensor_ids is not None and sensors:
            for i, s in enumerate(sensors):
                if s not in sensor_ids:
                    c.add(f"sensors[{i}]", f"unknown sensor id {s!r} (not in the site)", s)
        if c.issues:
            return None, c.issues
        return TrackState(
            t=t, track=track, status=status, position=pos, velocity=vel, covariance=cov,
            detections=dets, sensors=sensors, extra=extra_fields(obj, KNOWN),
        ), c.issues

    return _check


def _ids(site):
    return None if site is None else frozenset(site.sensor_ids)


def iter_tracks(stream, source: str = "<stream>", site: Site | None = None) -> Iterator[TrackState | FormatIssue]:
    """Yield a :class:`TrackState` per valid line and a :class:`FormatIssue` per problem, in file order.

    With ``site``, every id in ``sensors`` must be one of its sensors.
    """
    return iter_records(stream, source, _make_check(_ids(site)))


def read_tracks(path_or_file, site: Site | None = None) -> ReadResult[TrackState]:
    """Read ``tracks.jsonl`` (a path, ``"-"`` for stdin, or a text stream): valid snapshots and every issue."""
    return read_records(path_or_file, lambda stream, source: iter_tracks(stream, source, site))


def track_from_dict(d: dict, site: Site | None = None, source: str = "<dict>", line: int = 1) -> TrackState:
    """Build a validated :class:`TrackState`; raises :class:`FormatError` listing every issue."""
    return record_from_dict(d, _make_check(_ids(site)), source, line)


def track_to_dict(s: TrackState) -> dict:
    """The JSON object of a track snapshot in the documented field order, extras last."""
    d = {
        "t": s.t,
        "track": s.track,
        "status": s.status,
        "position": list(s.position),
        "velocity": list(s.velocity),
        "covariance": [list(r) for r in s.covariance],
        "detections": list(s.detections),
        "sensors": list(s.sensors),
    }
    return put_extra(d, s.extra)


def write_tracks(path_or_file, tracks: Iterable[TrackState]) -> int:
    """Write track snapshots as JSON Lines (``"-"`` = stdout); returns the number of lines written."""
    return write_lines(path_or_file, tracks, track_to_dict, "track")
