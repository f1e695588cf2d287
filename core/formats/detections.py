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
    extra_fields,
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


def _check(obj: dict, source: str, line: int, default_id, sensors: dict | None, origin_known: bool):
    """Validate one parsed line; returns ``(Detection or None, issues)``."""
    c = Checker(source, line)
    t = c.number(obj, "t", required=True)
    sensor = c.string(obj, "sensor", required=True)
    det_id = c.ident(obj, "id", default=default_id)
    confidence = c.number(obj, "confidence", lo=0.0, hi=1.0, default=1.0)
    az = c.number(obj, "az_deg", lo=0.0, hi=360.0, hi_open=True)
    el = c.number(obj, "el_deg", lo=-90.0, hi=90.0)
    rng = c.number(obj, "range_m", lo=0.0, lo_open=True)
    bbox = c.vector(obj, "bbox", 4)
    if bbox is not None:
        if bbox[0] > bbox[2]:
            c.add("bbox", f"expected u_min <= u_max, got u_min={bbox[0]:g} > u_max={bbox[2]:g}", list(bbox))
            bbox = None
        elif bbox[1] > bbox[3]:
            c.add("bbox", f"expected v_min <= v_max, got v_min={bbox[1]:g} > v_max={bbox[3]:g}", list(bbox))
            bbox = None
    position = c.vector(obj, "position", 3)
    lat = c.number(obj, "lat", lo=-90.0, hi=90.0)
    lon = c.number(obj, "lon", lo=-180.0, hi=180.0)
    alt = c.number(obj, "alt_m")
    icao24 = c.string(obj, "icao24", pattern=ICAO24)
    callsign = c.string(obj, "callsign")
    cls = c.string(obj, "class")
    s_az = c.number(obj, "sigma_az_deg", lo=0.0, lo_open=True)
    s_el = c.number(obj, "sigma_el_deg", lo=0.0, lo_open=True)
    s_rng = c.number(obj, "sigma_range_m", lo=0.0, lo_open=True)
    s_px = c.number(obj, "sigma_px", lo=0.0, lo_open=True)
    s_pos = c.number(obj, "sigma_pos_m", lo=0.0, lo_open=True)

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

    if c.issues:
        return None, c.issues
    det = Detection(
        t=t, sensor=sensor, id=det_id, confidence=confidence, az_deg=az, el_deg=el, range_m=rng, bbox=bbox,
        position=position, lat=lat, lon=lon, alt_m=alt, icao24=icao24, callsign=callsign, cls=cls,
        sigma_az_deg=s_az, sigma_el_deg=s_el, sigma_range_m=s_rng, sigma_px=s_px, sigma_pos_m=s_pos,
        extra=extra_fields(obj, KNOWN),
    )
    return det, c.issues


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
