"""``site.json``: the sensors and protected assets of one deployment (see docs/formats.md).

Frames and units: ``position`` ENU metres about ``origin`` (WGS84 ``lat``/``lon``
degrees, ``alt`` metres); ``sigma_*_deg`` degrees, ``sigma_range_m`` /
``sigma_pos_m`` / ``max_range_m`` / ``pd_half_range_m`` / ``pd_falloff_m`` metres, ``sigma_px`` and
``min_object_px`` (camera: the smallest object width its detector reports, default 2) pixels,
``scan_period_s`` seconds, ``speed_of_sound_mps`` m/s; camera
``orientation_deg`` {yaw (compass bearing of the optical axis), pitch (up
positive), roll} degrees.

Structure, types and ranges are checked with the JSON Schema
``core/schemas/site.schema.json`` (Draft 2020-12); Python adds what a schema
cannot say: finite numbers, unique ids, no repeated keys. Every issue carries
the JSON path (``sensors[2].sigma_az_deg``) and the line of that value.
"""
from __future__ import annotations

import bisect
import json
import math
import re
from dataclasses import replace

from ..camera import Intrinsics
from ..types import Asset, Orientation, Sensor, Site
from .common import (
    FormatError,
    FormatIssue,
    ReadResult,
    _json_default,
    _json_kind,
    duplicate_key_issues,
    got,
    loads,
    open_text_in,
    open_text_out,
    put_extra,
    schema_validator,
    show,
    text_of,
)

__all__ = [
    "asset_to_dict",
    "read_site",
    "read_site_result",
    "sensor_to_dict",
    "site_from_dict",
    "site_to_dict",
    "write_site",
]

SENSOR_FIELDS = (
    "id", "type", "position", "sigma_az_deg", "sigma_el_deg", "sigma_range_m", "sigma_pos_m", "p_detect",
    "clutter_per_scan", "max_range_m", "pd_half_range_m", "pd_falloff_m", "scan_period_s", "orientation_deg", "intrinsics", "sigma_px", "min_object_px", "speed_of_sound_mps",
)
ASSET_FIELDS = ("id", "position", "radius_m")
SITE_FIELDS = ("origin", "sensors", "assets")
ORIGIN_FIELDS = ("lat", "lon", "alt")
ORIENTATION_FIELDS = ("yaw", "pitch", "roll")
INTRINSICS_FIELDS = ("fx", "fy", "cx", "cy", "width", "height", "distortion")
# Unknown keys inside a nested known object (origin, orientation_deg, intrinsics) are kept in the
# owner's ``extra`` under that object's name: a top-level unknown key can never have that name.
_NESTED = {"orientation_deg": ORIENTATION_FIELDS, "intrinsics": INTRINSICS_FIELDS}


# ------------------------------------------------------------------ line numbers


def _path_str(parts) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


_WS = re.compile(r"[ \t\n\r]*")
_NUMBER = re.compile(r"-?(?:0|[1-9]\d*)(?:\.\d+)?(?:[eE][-+]?\d+)?")
_LITERALS = ("true", "false", "null", "NaN", "Infinity", "-Infinity")


def value_lines(text: str) -> dict[str, int]:
    """Map each JSON path in ``text`` (already known to parse) to the 1-based line where its value starts."""
    newlines = [m.start() for m in re.finditer("\n", text)]
    lines: dict[str, int] = {}
    scan = json.decoder.scanstring

    def line_at(i):
        return bisect.bisect_left(newlines, i) + 1

    def value(i, path):
        i = _WS.match(text, i).end()
        lines[path] = line_at(i)
        ch = text[i]
        if ch in "{[":
            close, j, k = ("}" if ch == "{" else "]"), _WS.match(text, i + 1).end(), 0
            if text[j] == close:
                return j + 1
            while True:
                if ch == "{":
                    key, j = scan(text, _WS.match(text, j).end() + 1)
                    j = _WS.match(text, j).end() + 1  # the ':'
                    sub = f"{path}.{key}" if path else key
                else:
                    sub = f"{path}[{k}]"
                    k += 1
                j = _WS.match(text, value(j, sub)).end()
                if text[j] == close:
                    return j + 1
                j += 1  # the ','
        if ch == '"':
            return scan(text, i + 1)[1]
        m = _NUMBER.match(text, i)
        if m:
            return m.end()
        for lit in _LITERALS:
            if text.startswith(lit, i):
                return i + len(lit)
        raise ValueError(f"unexpected character at offset {i}")

    try:
        value(0, "")
    except (ValueError, IndexError, RecursionError):
        pass  # best effort: unknown paths fall back to their parent's line
    return lines


def _line_of(lines: dict[str, int], path: str) -> int:
    while path:
        if path in lines:
            return lines[path]
        cut = max(path.rfind("."), path.rfind("["))
        path = path[:cut] if cut > 0 else ""
    return lines.get("", 1)


# ------------------------------------------------------------------ validation


def _schema_issue(err, source: str, lines) -> FormatIssue | None:
    """A readable :class:`FormatIssue` from one jsonschema error."""
    path = _path_str(err.absolute_path)
    kw, expected, inst = err.validator, err.validator_value, err.instance
    if kw == "required":
        # jsonschema raises one error per missing property: "'sigma_px' is a required property".
        m = re.match(r"^'(.+)' is a required property", err.message)
        missing = [k for k in expected if isinstance(inst, dict) and k not in inst]
        key = m.group(1) if m else (missing[0] if missing else "?")
        field = f"{path}.{key}" if path else key
        why = ""
        if "then" in err.schema_path and isinstance(inst, dict):
            why = f" (required for a sensor of type {inst.get('type')})"
        return FormatIssue(source, _line_of(lines, path), field, "required field missing" + why)
    line = _line_of(lines, path)
    if kw == "type":
        kinds = expected if isinstance(expected, list) else [expected]
        want = " or ".join(("an " if k in ("object", "array", "integer") else "a ") + k for k in kinds)
        return FormatIssue(source, line, path, f"expected {want}, got {got(inst)}", inst)
    if kw in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
        op = {"minimum": ">=", "maximum": "<=", "exclusiveMinimum": ">", "exclusiveMaximum": "<"}[kw]
        return FormatIssue(source, line, path, f"expected a number {op} {expected:g}, got {show(inst)}", inst)
    if kw == "enum":
        return FormatIssue(source, line, path, f"expected one of {', '.join(map(str, expected))}, got {show(inst)}", inst)
    if kw in ("minItems", "maxItems"):
        lo, hi = err.schema.get("minItems"), err.schema.get("maxItems")
        n = lo if lo == hi else (f"at least {lo}" if kw == "minItems" else f"at most {hi}")
        return FormatIssue(source, line, path, f"expected an array of {n} items, got {len(inst)}", inst)
    if kw == "minLength":
        return FormatIssue(source, line, path, f"expected a non-empty string, got {show(inst)}", inst)
    return FormatIssue(source, line, path, err.message, inst)


def _nonfinite(obj, path="") -> list[str]:
    out = []
    if isinstance(obj, float) and not math.isfinite(obj):
        out.append(path)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            out += _nonfinite(v, f"{path}.{k}" if path else k)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += _nonfinite(v, f"{path}[{i}]")
    return out


def _get(doc, path: str):
    for part in re.findall(r"[^.\[\]]+|\[\d+\]", path):
        doc = doc[int(part[1:-1])] if part.startswith("[") else doc[part]
    return doc


def check_site_dict(doc, source: str, lines: dict[str, int] | None = None) -> list[FormatIssue]:
    """Every issue of a parsed ``site.json`` document (empty when it is valid)."""
    lines = lines or {}
    if not isinstance(doc, dict):
        return [FormatIssue(source, 1, "json", f"expected a JSON object, got {_json_kind(doc)}", doc)]
    issues = [replace(i, line=_line_of(lines, i.field)) for i in duplicate_key_issues(doc, source, 1)]
    bad_numbers = _nonfinite(doc)
    for path in bad_numbers:
        issues.append(FormatIssue(source, _line_of(lines, path), path, f"expected a finite number, got {show(_get(doc, path))}", _get(doc, path)))
    skip = set(bad_numbers)
    for err in sorted(schema_validator("site").iter_errors(doc), key=lambda e: [str(p) for p in e.absolute_path]):
        if _path_str(err.absolute_path) in skip:
            continue
        issue = _schema_issue(err, source, lines)
        if issue is not None and issue not in issues:
            issues.append(issue)
    for group in ("sensors", "assets"):
        items = doc.get(group)
        if not isinstance(items, list):
            continue
        first: dict[str, int] = {}
        for k, item in enumerate(items):
            if not isinstance(item, dict) or not isinstance(item.get("id"), str):
                continue
            sid = item["id"]
            if sid in first:
                path = f"{group}[{k}].id"
                issues.append(FormatIssue(source, _line_of(lines, path), path, f"duplicate id {sid!r} (also {group}[{first[sid]}].id)", sid))
            else:
                first[sid] = k
    issues.sort(key=lambda i: i.line)
    return issues


def _split(d: dict, known) -> tuple:
    return {k: d[k] for k in known if k in d}, {k: v for k, v in d.items() if k not in known}


def _sensor(d: dict) -> Sensor:
    kw, extra = _split(d, SENSOR_FIELDS)
    orientation = intrinsics = None
    if "orientation_deg" in kw:
        o, oextra = _split(kw.pop("orientation_deg"), ORIENTATION_FIELDS)
        orientation = Orientation(*(float(o.get(k, 0.0)) for k in ORIENTATION_FIELDS))
        if oextra:
            extra["orientation_deg"] = oextra
    if "intrinsics" in kw:
        i, iextra = _split(kw.pop("intrinsics"), INTRINSICS_FIELDS)
        intrinsics = Intrinsics(
            fx=float(i["fx"]), fy=float(i["fy"]), cx=float(i["cx"]), cy=float(i["cy"]),
            width=int(i["width"]), height=int(i["height"]),
            distortion=tuple(float(x) for x in i.get("distortion", (0.0,) * 5)),
        )
        if iextra:
            extra["intrinsics"] = iextra
    pos = tuple(float(x) for x in kw.pop("position"))
    floats = {k: float(v) for k, v in kw.items() if k not in ("id", "type")}
    return Sensor(id=kw["id"], type=kw["type"], position=pos, orientation=orientation, intrinsics=intrinsics, extra=extra, **floats)


def site_from_dict(doc: dict, source: str = "<dict>", lines: dict[str, int] | None = None) -> Site:
    """Build a validated :class:`Site` from the parsed ``site.json`` object; raises :class:`FormatError`."""
    issues = check_site_dict(doc, source, lines)
    if issues:
        raise FormatError(issues, source)
    top, extra = _split(doc, SITE_FIELDS)
    origin = None
    if "origin" in top:
        o, oextra = _split(top["origin"], ORIGIN_FIELDS)
        origin = tuple(float(o[k]) for k in ORIGIN_FIELDS)
        if oextra:
            extra["origin"] = oextra
    sensors = tuple(_sensor(s) for s in top.get("sensors", ()))
    assets = []
    for a in top.get("assets", ()):
        kw, aextra = _split(a, ASSET_FIELDS)
        assets.append(Asset(id=kw["id"], position=tuple(float(x) for x in kw["position"]), radius_m=float(kw["radius_m"]), extra=aextra))
    return Site(sensors=sensors, assets=tuple(assets), origin=origin, extra=extra)


def read_site_result(path_or_file) -> ReadResult[Site]:
    """Read ``site.json`` without raising: ``records`` is ``[site]`` when valid, else ``[]`` with every issue."""
    with open_text_in(path_or_file) as (stream, source):
        try:
            text = text_of(stream, source)
        except FormatError as exc:  # a byte that is not UTF-8
            return ReadResult([], exc.issues)
    try:
        doc = loads(text)
    except ValueError as exc:
        line = getattr(exc, "lineno", 1)
        col = getattr(exc, "colno", None)
        msg = getattr(exc, "msg", str(exc)) + (f" at column {col}" if col else "")
        return ReadResult([], [FormatIssue(source, line, "json", f"malformed JSON: {msg}")])
    lines = value_lines(text)
    try:
        return ReadResult([site_from_dict(doc, source, lines)], [])
    except FormatError as exc:
        return ReadResult([], exc.issues)


def read_site(path_or_file) -> Site:
    """Read and validate ``site.json`` (a path, ``"-"`` for stdin, or a text stream).

    Raises :class:`FormatError` listing every issue (file, line, JSON path, message).
    """
    result = read_site_result(path_or_file)
    if result.issues:
        raise FormatError(result.issues, result.issues[0].file)
    return result.records[0]


# ----------------------------------------------------------------------- writing


def _nested(obj: dict, extra, name: str) -> dict:
    more = extra.get(name) if extra else None
    return put_extra(obj, more if isinstance(more, dict) else None)


def sensor_to_dict(s: Sensor) -> dict:
    """The JSON object of a sensor: documented field order, ``None`` fields omitted, extras last."""
    d = {"id": s.id, "type": s.type, "position": list(s.position)}
    for k in ("sigma_az_deg", "sigma_el_deg", "sigma_range_m", "sigma_pos_m", "p_detect", "clutter_per_scan", "max_range_m",
              "pd_half_range_m", "pd_falloff_m", "scan_period_s"):
        v = getattr(s, k)
        if v is not None:
            d[k] = v
    if s.orientation is not None:
        o = s.orientation
        d["orientation_deg"] = _nested({"yaw": o.yaw, "pitch": o.pitch, "roll": o.roll}, s.extra, "orientation_deg")
    if s.intrinsics is not None:
        i = s.intrinsics
        d["intrinsics"] = _nested(
            {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height, "distortion": list(i.distortion)},
            s.extra, "intrinsics",
        )
    if s.sigma_px is not None:
        d["sigma_px"] = s.sigma_px
    if s.type == "camera" or s.min_object_px != 2.0:
        d["min_object_px"] = s.min_object_px
    if s.type == "acoustic" or s.speed_of_sound_mps != 343.0:
        d["speed_of_sound_mps"] = s.speed_of_sound_mps
    return put_extra(d, {k: v for k, v in s.extra.items() if k not in _NESTED})


def asset_to_dict(a: Asset) -> dict:
    """The JSON object of an asset (id, ENU position m, radius_m), extras last."""
    return put_extra({"id": a.id, "position": list(a.position), "radius_m": a.radius_m}, a.extra)


def site_to_dict(site: Site) -> dict:
    """The JSON object of a site: origin (if any), sensors, assets, then extras."""
    d = {}
    if site.origin is not None:
        d["origin"] = _nested(dict(zip(ORIGIN_FIELDS, site.origin)), site.extra, "origin")
    d["sensors"] = [sensor_to_dict(s) for s in site.sensors]
    d["assets"] = [asset_to_dict(a) for a in site.assets]
    return put_extra(d, {k: v for k, v in site.extra.items() if k != "origin"})


def _pretty(v, indent: str = "") -> str:
    """JSON with one key per line, but arrays of numbers/strings on one line (``"position": [0.0, 5.0, 2.0]``)."""
    inner = indent + "  "
    if isinstance(v, dict) and v:
        items = [f"{inner}{json.dumps(str(k), ensure_ascii=False)}: {_pretty(x, inner)}" for k, x in v.items()]
        return "{\n" + ",\n".join(items) + "\n" + indent + "}"
    if isinstance(v, (list, tuple)) and any(isinstance(x, (dict, list, tuple)) for x in v):
        return "[\n" + ",\n".join(inner + _pretty(x, inner) for x in v) + "\n" + indent + "]"
    return json.dumps(v, allow_nan=False, ensure_ascii=False, separators=(", ", ": "), default=_json_default)


def write_site(path_or_file, site: Site) -> None:
    """Write ``site.json`` (``"-"`` = stdout), indented, keys in the documented order."""
    try:
        text = _pretty(site_to_dict(site))
    except ValueError as exc:
        raise ValueError(f"cannot write site: {exc} (non-finite numbers are not valid in DroneShield files)") from None
    with open_text_out(path_or_file) as out:
        out.write(text + "\n")
        out.flush()
