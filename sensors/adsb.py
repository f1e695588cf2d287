"""ADS-B receiver adapters: SBS-1 (BaseStation) messages and dump1090 ``aircraft.json``.

Output: ``adsb`` :class:`Detection` records with ``lat``/``lon`` (deg, WGS84),
``alt_m`` (m), ``icao24`` (6 lower-case hex digits) and ``callsign``; time
``t`` in seconds on the run's time base, ``t = utc_epoch_s - t0_epoch_s``.

Altitude: receivers report barometric (pressure) altitude in feet, or
geometric altitude where the aircraft sends it (``alt_geom``, preferred).
Barometric altitude is taken as height above the ellipsoid plus
``alt_offset_m`` (default 0): the difference between pressure altitude, mean
sea level and the ellipsoid (geoid undulation, QNH) is tens of metres and site
dependent, so an integrator who knows it sets the offset. The ADS-B position
noise (``sigma_pos_m``) is the site sensor's, not per message.

Malformed messages are never silently dropped: every decoder returns the
detections it could read and an :class:`AdsbDecodeError` per bad message,
naming the source, line and field.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Iterable, List, Optional, Tuple

from droneshield.core.types import Detection

__all__ = ["AdsbDecodeError", "sbs_to_detections", "aircraft_json_to_detections"]

FT_TO_M = 0.3048


@dataclass(frozen=True)
class AdsbDecodeError:
    """One message that could not be turned into a detection."""

    source: str
    line: int
    field: str
    message: str

    def __str__(self) -> str:
        return f"{self.source}:{self.line}: {self.field}: {self.message}"


def _icao(hex_ident: str) -> Optional[str]:
    h = hex_ident.strip().lower()
    return h if len(h) == 6 and all(c in "0123456789abcdef" for c in h) else None


def _finite(text: str) -> Optional[float]:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def sbs_to_detections(
    lines: Iterable[str],
    sensor_id: str,
    t0_epoch_s: Optional[float] = None,
    alt_offset_m: float = 0.0,
    source: str = "<sbs>",
    first_id: int = 0,
) -> Tuple[List[Detection], List[AdsbDecodeError]]:
    """Decode SBS-1 BaseStation CSV lines (``MSG,...``) into ADS-B detections.

    Only airborne-position messages (``MSG,3``) carry a position and become
    detections; identification messages (``MSG,1``) set the callsign used for
    later positions of that aircraft; other message types are ignored (they
    carry no position). Time is the "generated" date and time, UTC.
    ``t0_epoch_s``: the run's time base (default: the first decoded message).
    """
    dets: List[Detection] = []
    errors: List[AdsbDecodeError] = []
    callsigns: dict = {}
    t0 = t0_epoch_s
    next_id = first_id
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        f = line.split(",")
        if f[0] != "MSG":
            if f[0] in ("SEL", "ID", "AIR", "STA", "CLK"):
                continue  # BaseStation session messages: no position
            errors.append(AdsbDecodeError(source, lineno, "message_type", f"expected MSG, SEL, ID, AIR, STA or CLK, got {f[0][:20]!r}"))
            continue
        if len(f) < 16:
            errors.append(AdsbDecodeError(source, lineno, "fields", f"expected at least 16 comma-separated fields, got {len(f)}"))
            continue
        icao = _icao(f[4])
        if icao is None:
            errors.append(AdsbDecodeError(source, lineno, "hex_ident", f"expected 6 hex digits, got {f[4]!r}"))
            continue
        kind = f[1].strip()
        if kind == "1":
            if f[10].strip():
                callsigns[icao] = f[10].strip()
            continue
        if kind != "3":
            continue
        try:
            stamp = datetime.strptime(f"{f[6].strip()} {f[7].strip()}", "%Y/%m/%d %H:%M:%S.%f").replace(tzinfo=timezone.utc)
        except ValueError:
            errors.append(AdsbDecodeError(source, lineno, "time_generated", f"expected YYYY/MM/DD and HH:MM:SS.fff, got {f[6]!r} {f[7]!r}"))
            continue
        lat, lon, alt_ft = _finite(f[14]), _finite(f[15]), _finite(f[11])
        bad = [name for name, v, lo, hi in (("lat", lat, -90, 90), ("lon", lon, -180, 180), ("altitude", alt_ft, -2000, 100000))
               if v is None or not lo <= v <= hi]
        if bad:
            errors.append(AdsbDecodeError(source, lineno, bad[0], f"expected a finite number in range, got {f[{'lat': 14, 'lon': 15, 'altitude': 11}[bad[0]]]!r}"))
            continue
        epoch = stamp.timestamp()
        if t0 is None:
            t0 = epoch
        dets.append(Detection(t=epoch - t0, sensor=sensor_id, id=next_id, lat=lat, lon=lon,
                              alt_m=alt_ft * FT_TO_M + alt_offset_m, icao24=icao,
                              callsign=callsigns.get(icao) or (f[10].strip() or None)))
        next_id += 1
    return dets, errors


def aircraft_json_to_detections(
    text: str,
    sensor_id: str,
    t0_epoch_s: float,
    alt_offset_m: float = 0.0,
    max_age_s: float = 5.0,
    source: str = "aircraft.json",
    first_id: int = 0,
) -> Tuple[List[Detection], List[AdsbDecodeError]]:
    """Decode one dump1090/readsb ``aircraft.json`` snapshot into ADS-B detections.

    Each aircraft with a position seen at most ``max_age_s`` ago gives one
    detection at time ``now - seen_pos - t0_epoch_s``. Geometric altitude
    (``alt_geom``) is preferred to barometric (``alt_baro``); aircraft on the
    ground (``alt_baro == "ground"``) or without a position are skipped (no
    position, not an error); stale positions are skipped by design.
    """
    errors: List[AdsbDecodeError] = []
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        return [], [AdsbDecodeError(source, exc.lineno, "json", f"malformed JSON: {exc.msg}")]
    now = doc.get("now") if isinstance(doc, dict) else None
    if not isinstance(now, (int, float)) or not math.isfinite(now):
        return [], [AdsbDecodeError(source, 1, "now", "expected the snapshot time 'now' (UTC epoch seconds)")]
    aircraft = doc.get("aircraft")
    if not isinstance(aircraft, list):
        return [], [AdsbDecodeError(source, 1, "aircraft", "expected a list of aircraft")]
    dets: List[Detection] = []
    next_id = first_id
    for i, ac in enumerate(aircraft):
        where = f"aircraft[{i}]"
        if not isinstance(ac, dict):
            errors.append(AdsbDecodeError(source, 1, where, "expected an object"))
            continue
        if "lat" not in ac or "lon" not in ac or ac.get("alt_baro") == "ground":
            continue
        icao = _icao(str(ac.get("hex", "")).lstrip("~"))
        if icao is None:
            errors.append(AdsbDecodeError(source, 1, f"{where}.hex", f"expected 6 hex digits, got {ac.get('hex')!r}"))
            continue
        alt_ft = ac.get("alt_geom", ac.get("alt_baro"))
        seen = ac.get("seen_pos", 0.0)
        vals = {"lat": ac.get("lat"), "lon": ac.get("lon"), "alt": alt_ft, "seen_pos": seen}
        bad = [k for k, v in vals.items() if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v)]
        if bad:
            errors.append(AdsbDecodeError(source, 1, f"{where}.{bad[0]}", f"expected a finite number, got {vals[bad[0]]!r}"))
            continue
        if not (-90 <= vals["lat"] <= 90 and -180 <= vals["lon"] <= 180):
            errors.append(AdsbDecodeError(source, 1, f"{where}.lat", "latitude/longitude out of range"))
            continue
        if seen > max_age_s:
            continue
        callsign = str(ac.get("flight", "")).strip() or None
        dets.append(Detection(t=float(now) - float(seen) - t0_epoch_s, sensor=sensor_id, id=next_id,
                              lat=float(vals["lat"]), lon=float(vals["lon"]),
                              alt_m=float(alt_ft) * FT_TO_M + alt_offset_m, icao24=icao, callsign=callsign))
        next_id += 1
    return dets, errors
