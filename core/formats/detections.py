"""``detections.jsonl``: one sensor report per line (see docs/formats.md).

Frames and units: ``az_deg`` compass bearing in [0, 360) and ``el_deg`` in
[-90, 90] seen from the sensor; ``range_m`` metres; ``bbox`` pixels
``[u_min, v_min, u_max, v_max]`` with the origin at the image's top-left;
``position`` ENU metres about the site origin; ``lat``/``lon`` degrees WGS84,
``alt_m`` metres; ``t`` seconds. Lines need not be in time order; the reader
returns them in file order.
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator

from ..types import Detection, Site
from .common import (
    ICAO24,
    Checker,
    FormatIssue,
    ReadResult,
    iter_records,
    put_extra,
    read_records,
    record_from_dict,
    write_lines,
)

__all__ = ["detection_from_dict", "detection_to_dict", "iter_detections", "read_detections", "write_detections"]

# Written in this order; unknown fields follow.
FIELDS = (
    "t", "sensor", "id", "confidence",
    "az_deg", "el_deg", "range_m", "bbox", "position", "lat", "lon", "alt_m", "icao24", "callsign",
    "class", "sigma_az_deg", "sigma_el_deg", "sigma_range_m", "sigma_px", "sigma_pos_m",
)
KNOWN = frozenset(FIELDS)

# Measurement fields that fit each sensor type (checked when a site is given).
_TYPE_FIELDS = {
    "rf": frozenset({"az_deg", "el_deg", "sigma_az_deg", "sigma_el_deg"}),
    "acoustic": frozenset({"az_deg", "el_deg", "sigma_az_deg", "sigma_el_deg"}),
    "radar": frozenset({"az_deg", "el_deg", "range_m", "sigma_az_deg", "sigma_el_deg", "sigma_range_m"}),
    "camera": frozenset({"bbox", "sigma_px"}),
    "adsb": frozenset({"position", "lat", "lon", "alt_m", "icao24", "callsign", "sigma_pos_m"}),
}
_MEASUREMENT = frozenset().union(*_TYPE_FIELDS.values())
_REQUIRED = {"rf": ("az_deg",), "acoustic": ("az_deg",), "radar": ("az_deg", "el_deg", "range_m"), "camera": ("bbox",)}


def _number(lo=None, hi=None, lo_open=False, hi_open=False):
    return lambda c, k, v: c.number_value(k, v, lo, hi, lo_open, hi_open)


def _string(pattern=None):
    return lambda c, k, v: c.string_value(k, v, pattern=pattern)


def _bbox(c: Checker, k: str, v):
    bbox = c.vector_value(k, v, 4)
    if bbox is None:
        return None
    if bbox[0] > bbox[2]:
        c.add(k, f"expected u_min <= u_max, got u_min={bbox[0]:g} > u_max={bbox[2]:g}", v)
        return None
    if bbox[1] > bbox[3]:
        c.add(k, f"expected v_min <= v_max, got v_min={bbox[1]:g} > v_max={bbox[3]:g}", v)
        return None
    return bbox


_POSITIVE = _number(lo=0.0, lo_open=True)
# JSON field -> (Detection attribute, check(checker, field, value) -> value or None after an issue).
# Only the fields present on a line are visited: the hot path of every reader of detections.
_SPECS = {
    "t": ("t", _number()),
    "sensor": ("sensor", _string()),
    "id": ("id", lambda c, k, v: c.ident_value(k, v)),
    "confidence": ("confidence", _number(0.0, 1.0)),
    "az_deg": ("az_deg", _number(0.0, 360.0, hi_open=True)),
    "el_deg": ("el_deg", _number(-90.0, 90.0)),
    "range_m": ("range_m", _POSITIVE),
    "bbox": ("bbox", _bbox),
    "position": ("position", lambda c, k, v: c.vector_value(k, v, 3)),
    "lat": ("lat", _number(-90.0, 90.0)),
    "lon": ("lon", _number(-180.0, 180.0)),
    "alt_m": ("alt_m", _number()),
    "icao24": ("icao24", _string(ICAO24)),
    "callsign": ("callsign", _string()),
    "class": ("cls", _string()),
    "sigma_az_deg": ("sigma_az_deg", _POSITIVE),
    "sigma_el_deg": ("sigma_el_deg", _POSITIVE),
    "sigma_range_m": ("sigma_range_m", _POSITIVE),
    "sigma_px": ("sigma_px", _POSITIVE),
    "sigma_pos_m": ("sigma_pos_m", _POSITIVE),
}
assert set(_SPECS) == KNOWN


def _check(obj: dict, source: str, line: int, default_id, sensors: dict | None, origin_known: bool):
    """Validate one parsed line; returns ``(Detection or None, issues)``."""
    c = Checker(source, line)
    kw = {}
    extra = {}
    for k, v in obj.items():
        spec = _SPECS.get(k)
        if spec is None:
            extra[k] = v
            continue
        value = spec[1](c, k, v)
        if value is not None:
            kw[spec[0]] = value
    if "t" not in obj:
        c.missing("t")
    if "sensor" not in obj:
        c.missing("sensor")
    sensor = kw.get("sensor")

    # Structure that holds without knowing the sensor's type.
    geo = [k for k in ("lat", "lon", "alt_m") if k in obj]
    if geo and len(geo) != 3:
        for k in ("lat", "lon", "alt_m"):
            if k not in obj:
                c.missing(k, "lat, lon and alt_m come together")
    for k in ("el_deg", "range_m"):
        if k in obj and "az_deg" not in obj:
            c.missing("az_deg", f"{k} is given")
            break
    if not any(k in obj for k in ("az_deg", "bbox", "position", "lat")):
        c.add("measurement", "expected a measurement: az_deg (rf, acoustic, radar), bbox (camera), or position or lat/lon/alt_m (adsb)")

    # What the site says about this sensor.
    if sensors is not None and sensor is not None:
        s = sensors.get(sensor)
        if s is None:
            known = ", ".join(sorted(sensors)[:12]) + (", ..." if len(sensors) > 12 else "")
            c.add("sensor", f"unknown sensor id {sensor!r} (the site has: {known or 'no sensors'})", sensor)
        elif s.type not in _TYPE_FIELDS:
            c.add("sensor", f"sensor {sensor!r} has type {s.type!r} in the site, not one of {', '.join(_TYPE_FIELDS)}", sensor)
        else:
            fits = _TYPE_FIELDS[s.type]
            for k, v in obj.items():
                if k in _MEASUREMENT and k not in fits:
                    c.add(k, f"does not fit sensor {sensor!r} of type {s.type!r} (expected only {', '.join(sorted(fits))})", v)
            for k in _REQUIRED.get(s.type, ()):
                if k not in obj:
                    c.missing(k, f"a {s.type} detection needs {', '.join(_REQUIRED[s.type])}")
            if s.type == "adsb":
                if "position" not in obj and not geo:
                    c.missing("position", "an adsb detection needs position or lat, lon, alt_m")
                elif geo and "position" not in obj and not origin_known:
                    c.add("lat", "an adsb lat/lon/alt_m needs the site's origin to map to ENU; the site has none")
            if "el_deg" in obj and s.type in ("rf", "acoustic") and s.sigma_el_deg is None and "sigma_el_deg" not in obj:
                c.add("el_deg", f"sensor {sensor!r} measures azimuth only (no sigma_el_deg in the site or on the detection)", obj["el_deg"])
            if "el_deg" not in obj and "az_deg" in obj and s.type in ("rf", "acoustic") and s.sigma_el_deg is not None:
                c.missing("el_deg", f"sensor {sensor!r} measures elevation, sigma_el_deg in the site; the tracker "
                          "takes its reports with el_deg only")

    if c.issues:
        return None, c.issues
    if "id" not in kw:
        kw["id"] = default_id
    return Detection(extra=extra, **kw), c.issues


def _site_parts(site: Site | None):
    if site is None:
        return None, False
    return site.sensors_by_id(), site.origin is not None


def iter_detections(stream, source: str = "<stream>", site: Site | None = None) -> Iterator[Detection | FormatIssue]:
    """Yield a :class:`Detection` per valid line and a :class:`FormatIssue` per problem, line by line.

    ``stream`` is any iterable of text lines (an open file, ``sys.stdin``). With
    ``site``, sensor ids must be known and the fields must fit the sensor type.
    A line with any issue yields its issues and no detection.
    """
    sensors, origin_known = _site_parts(site)

    def check(obj, src, line):
        return _check(obj, src, line, line - 1, sensors, origin_known)

    return iter_records(stream, source, check)


def read_detections(path_or_file, site: Site | None = None) -> ReadResult[Detection]:
    """Read ``detections.jsonl`` (a path, ``"-"`` for stdin, or a text stream): valid detections and every issue."""
    return read_records(path_or_file, lambda stream, source: iter_detections(stream, source, site))


def detection_from_dict(d: dict, default_id=0, site: Site | None = None, source: str = "<dict>", line: int = 1) -> Detection:
    """Build a validated :class:`Detection` from its JSON object; raises :class:`FormatError` listing every issue."""
    sensors, origin_known = _site_parts(site)
    return record_from_dict(d, lambda obj, src, ln: _check(obj, src, ln, default_id, sensors, origin_known), source, line)


def detection_to_dict(det: Detection) -> dict:
    """The JSON object of a detection: fields in the documented order, ``None`` fields omitted, extras last."""
    d = {"t": det.t, "sensor": det.sensor, "id": det.id, "confidence": det.confidence}
    for key, v in (
        ("az_deg", det.az_deg), ("el_deg", det.el_deg), ("range_m", det.range_m), ("bbox", det.bbox),
        ("position", det.position), ("lat", det.lat), ("lon", det.lon), ("alt_m", det.alt_m),
        ("icao24", det.icao24), ("callsign", det.callsign), ("class", det.cls),
        ("sigma_az_deg", det.sigma_az_deg), ("sigma_el_deg", det.sigma_el_deg), ("sigma_range_m", det.sigma_range_m),
        ("sigma_px", det.sigma_px), ("sigma_pos_m", det.sigma_pos_m),
    ):
        if v is not None:
            d[key] = list(v) if isinstance(v, tuple) else v
    return put_extra(d, det.extra)


def write_detections(path_or_file, detections: Iterable[Detection]) -> int:
    """Write detections as JSON Lines (``"-"`` = stdout); returns the number of lines written."""
    return write_lines(path_or_file, detections, detection_to_dict, "detection")
