"""Shared machinery of the file formats: issues, line reading, field checks, writing.

Every reader reports problems as :class:`FormatIssue` values (file, 1-based
line, field, message, offending value) and keeps going; nothing is silently
dropped or coerced. Integers are accepted where floats are expected (and
stored as floats); strings, booleans, ``NaN`` and infinities never are.

The JSON Lines readers check each record with the fast Python checks of
:class:`Checker` (the hot path: 1e5 lines in a few seconds); the JSON Schemas
in ``core/schemas`` state the same contract declaratively, are used as-is for
``site.json`` and are kept in agreement with the Python checks by the tests.
"""
from __future__ import annotations

import io
import json
import math
import os
import re
import sys
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import (
    Any,
    Generic,
    TypeVar,
)

import numpy as np

__all__ = [
    "Checker",
    "FormatError",
    "FormatIssue",
    "ReadResult",
    "dump_line",
    "iter_json_lines",
    "load_schema",
    "open_text_in",
    "open_text_out",
    "schema_validator",
]

T = TypeVar("T")


@dataclass(frozen=True)
class FormatIssue:
    """One problem in an input file.

    ``line`` is 1-based; ``field`` names the offending field (a JSON path such
    as ``sensors[2].sigma_az_deg`` for ``site.json``, ``json`` for a line that
    is not valid JSON); ``message`` says what was expected and what was found;
    ``value`` is the offending value itself (``None`` when there is none).
    """

    file: str
    line: int
    field: str
    message: str
    value: Any = field(default=None, compare=False)  # may be a list: kept out of eq/hash

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.field}: {self.message}"


class FormatError(ValueError):
    """Raised where a file must be entirely valid (``site.json``); lists every issue."""

    what = "format"

    def __init__(self, issues: Iterable[FormatIssue], source: str = ""):
        self.issues: list[FormatIssue] = list(issues)
        head = f"{len(self.issues)} {self.what} error(s)"
        head = f"{source}: {head}" if source else head
        super().__init__(head + "".join(f"\n  {i}" for i in self.issues))


@dataclass
class ReadResult(Generic[T]):
    """What a JSON Lines reader returns: the valid ``records`` in file order and every ``issue``."""

    records: list[T] = field(default_factory=list)
    issues: list[FormatIssue] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.issues

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self):
        return iter(self.records)


# --------------------------------------------------------------------------- I/O


def _source_name(obj) -> str:
    if isinstance(obj, (str, os.PathLike)):
        return "<stdin>" if str(obj) == "-" else str(obj)
    return str(getattr(obj, "name", "<stream>"))


_UNDECODABLE = re.compile("[\udc80-\udcff]")


def undecodable(text: str) -> tuple[int, int, int] | None:
    """``(line, column, byte)`` (1-based) of the first byte of ``text`` that was not valid UTF-8, else ``None``.

    Files and stdin are read with ``errors="surrogateescape"``: a byte that is
    not UTF-8 becomes a lone surrogate (U+DC80-U+DCFF) instead of stopping the
    whole read, so the readers can report that one line and keep going.
    """
    m = _UNDECODABLE.search(text)
    if m is None:
        return None
    start = m.start()
    line = text.count("\n", 0, start) + 1
    col = start - (text.rfind("\n", 0, start) + 1) + 1
    return line, col, ord(m.group()) - 0xDC00


def undecodable_issue(text: str, source: str, line: int = 1) -> FormatIssue | None:
    """A :class:`FormatIssue` (field ``encoding``) for the first non-UTF-8 byte of ``text`` (line ``line`` on), else ``None``."""
    bad = undecodable(text)
    if bad is None:
        return None
    ln, col, byte = bad
    shown = _UNDECODABLE.sub("\ufffd", text.split("\n")[ln - 1].rstrip("\r"))[:80]
    return FormatIssue(source, line + ln - 1, "encoding", f"not valid UTF-8: byte 0x{byte:02x} at column {col}", shown)


def stdin_text():
    """``sys.stdin`` set to keep going past bytes that are not UTF-8 (see :func:`undecodable`)."""
    stream = sys.stdin
    if getattr(stream, "errors", None) != "surrogateescape" and hasattr(stream, "reconfigure"):
        try:
            stream.reconfigure(errors="surrogateescape")
        except (ValueError, io.UnsupportedOperation):  # pragma: no cover - a replaced stdin that cannot
            pass
    return stream


class BinaryFileError(OSError):
    """A file given as text that is binary (compressed, or with NUL bytes): refused whole, not line by line."""


_BINARY_MAGIC = ((b"\x1f\x8b", "gzip-compressed"), (b"PK\x03\x04", "zip archive"), (b"\xfd7zXZ\x00", "xz-compressed"),
                 (b"\x28\xb5\x2f\xfd", "zstd-compressed"))  # neither byte is text; other formats: the NUL test


def open_text_file(path):
    """Open ``path`` for reading as UTF-8 (a leading BOM dropped) that keeps going past bytes that are not UTF-8.

    Raises :class:`BinaryFileError` for a compressed or binary file (its first
    4 KiB start with a compression format's magic number or hold a NUL byte),
    which would otherwise be reported as thousands of lines of bad bytes.
    """
    f = open(path, encoding="utf-8-sig", errors="surrogateescape")  # noqa: SIM115 (returned open); a BOM is not data
    head = f.buffer.peek(4096)[:4096]
    what = next((w for magic, w in _BINARY_MAGIC if head.startswith(magic)), "binary" if b"\x00" in head else None)
    if what is not None:
        f.close()
        raise BinaryFileError(f"{path}: {what} data, not a UTF-8 text file")
    return f


class open_text_in:
    """Context manager: ``"-"`` -> stdin, a path -> opened UTF-8 file, a text stream -> itself (not closed).

    Yields ``(stream, source_name)``. Files and stdin are decoded with
    ``errors="surrogateescape"``: the line readers report a line with bytes that
    are not UTF-8 (field ``encoding``) and read on; whole-document readers
    (:func:`text_of`) raise :class:`FormatError` naming file, line and column.
    """

    def __init__(self, path_or_file):
        self._arg = path_or_file
        self._close = False

    def __enter__(self):
        a = self._arg
        name = _source_name(a)
        if isinstance(a, (str, os.PathLike)):
            if str(a) == "-":
                return stdin_text(), name
            self._stream = open_text_file(a)
            self._close = True
            return self._stream, name
        if hasattr(a, "read") or hasattr(a, "__iter__"):
            return a, name
        raise TypeError(f"expected a path, '-' or a text stream, got {type(a).__name__}")

    def __exit__(self, *exc):
        if self._close:
            self._stream.close()
        return False


class open_text_out:
    """Context manager: ``"-"`` -> stdout, a path -> UTF-8 file opened for writing, a stream -> itself."""

    def __init__(self, path_or_file):
        self._arg = path_or_file
        self._close = False

    def __enter__(self):
        a = self._arg
        if isinstance(a, (str, os.PathLike)):
            if str(a) == "-":
                return sys.stdout
            self._stream = open(a, "w", encoding="utf-8", newline="\n")
            self._close = True
            return self._stream
        if hasattr(a, "write"):
            return a
        raise TypeError(f"expected a path, '-' or a writable text stream, got {type(a).__name__}")

    def __exit__(self, *exc):
        if self._close:
            self._stream.close()
        return False


class _DuplicateKeys(dict):
    """A JSON object that had repeated keys (json keeps the last one silently; we report it)."""

    duplicates: tuple[str, ...] = ()


_dup_seen = [False]


def _pairs_hook(pairs):
    d = dict(pairs)
    if len(d) != len(pairs):
        _dup_seen[0] = True
        seen, dup = set(), []
        for k, _ in pairs:
            if k in seen and k not in dup:
                dup.append(k)
            seen.add(k)
        d = _DuplicateKeys(d)
        d.duplicates = tuple(dup)
    return d


_decoder = json.JSONDecoder(object_pairs_hook=_pairs_hook)


def loads(text: str):
    """``json.loads`` that marks objects with repeated keys (NaN/Infinity parse and are rejected by the checks)."""
    return _decoder.decode(text)


def duplicate_key_issues(obj, source: str, line: int, prefix: str = "") -> list[FormatIssue]:
    """Issues for repeated keys anywhere inside a parsed JSON value."""
    out = []
    stack = [(prefix, obj)]
    while stack:
        path, v = stack.pop()
        if isinstance(v, dict):
            for k in getattr(v, "duplicates", ()):
                f = f"{path}.{k}" if path else k
                out.append(FormatIssue(source, line, f, "key appears more than once in the object (JSON keeps only the last)", k))
            for k, x in v.items():
                if isinstance(x, (dict, list)):
                    stack.append((f"{path}.{k}" if path else k, x))
        elif isinstance(v, list):
            for i, x in enumerate(v):
                if isinstance(x, (dict, list)):
                    stack.append((f"{path}[{i}]", x))
    return out


def iter_json_lines(stream, source: str) -> Iterator[tuple[int, Any, list[FormatIssue] | None]]:
    """Yield ``(line_number, object, issues)`` for each non-blank line (1-based).

    ``issues`` is a non-empty list (and ``object`` is ``None``) when the line is
    not JSON, not an object, or has a key twice; otherwise ``None``.
    """
    for lineno, text in enumerate(stream, start=1):
        if lineno == 1 and text.startswith("\ufeff"):  # a BOM on a stream not opened as utf-8-sig (stdin)
            text = text[1:]
        if not text.strip():
            continue
        bad = undecodable_issue(text, source, lineno)
        if bad is not None:
            yield lineno, None, [bad]
            continue
        _dup_seen[0] = False
        try:
            obj = _decoder.decode(text)
        except ValueError as exc:
            msg = getattr(exc, "msg", str(exc))
            col = getattr(exc, "colno", None)
            where = f" at column {col}" if col else ""
            yield lineno, None, [FormatIssue(source, lineno, "json", f"malformed JSON: {msg}{where}", text.rstrip("\n")[:80])]
            continue
        if not isinstance(obj, dict):
            yield lineno, None, [FormatIssue(source, lineno, "json", f"expected a JSON object, got {_json_kind(obj)}", obj)]
            continue
        if _dup_seen[0]:
            yield lineno, None, duplicate_key_issues(obj, source, lineno)
            continue
        yield lineno, obj, None


def _json_kind(v) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "an object"
    return type(v).__name__


def got(v) -> str:
    """How an offending value is described after "got": ``a string "1.5"``, ``a boolean true``, ``null``."""
    return "null" if v is None else f"{_json_kind(v)} {show(v)}"


def show(v) -> str:
    """A short JSON-ish rendering of an offending value for messages."""
    if isinstance(v, float) and not math.isfinite(v):
        return "NaN" if math.isnan(v) else ("Infinity" if v > 0 else "-Infinity")
    if isinstance(v, str):
        s = json.dumps(v)
        return s if len(s) <= 40 else s[:37] + '..."'
    try:
        s = json.dumps(v, allow_nan=True)
    except (TypeError, ValueError):
        s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


# ----------------------------------------------------------------- field checks


def _interval(lo, hi, lo_open, hi_open) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_fmt(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {_fmt(hi)}"
    return ""


def _fmt(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


_MISSING = object()


class Checker:
    """Collects issues while extracting typed fields of one record.

    Each method looks up ``key`` in ``obj``, appends a :class:`FormatIssue`
    naming ``prefix + key`` if it is missing (when required), of the wrong
    type, non-finite or out of range, and returns the (converted) value or
    ``None``. ``obj`` is never modified.
    """

    __slots__ = ("issues", "line", "prefix", "source")

    def __init__(self, source: str, line: int, issues: list[FormatIssue] | None = None, prefix: str = ""):
        self.source = source
        self.line = line
        self.issues = [] if issues is None else issues
        self.prefix = prefix

    def sub(self, prefix: str) -> Checker:
        """A checker that shares this one's issue list, naming fields under ``prefix``."""
        return Checker(self.source, self.line, self.issues, self.prefix + prefix)

    def add(self, key: str, message: str, value=None) -> None:
        self.issues.append(FormatIssue(self.source, self.line, self.prefix + key, message, value))

    def missing(self, key: str, why: str = "") -> None:
        self.add(key, "required field missing" + (f" ({why})" if why else ""))

    # -- scalars -----------------------------------------------------------
    def number(self, obj, key, required=False, lo=None, hi=None, lo_open=False, hi_open=False, default=None, nullable=False):
        """A finite JSON number (int or float, never bool or string) as ``float``, checked against a range."""
        v = obj.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.missing(key)
            return default
        if v is None and nullable:
            return None
        return self.number_value(key, v, lo, hi, lo_open, hi_open)

    def number_value(self, key, v, lo=None, hi=None, lo_open=False, hi_open=False):
        t = type(v)
        if t is not float and t is not int:
            rng = _interval(lo, hi, lo_open, hi_open)
            self.add(key, f"expected a number{' ' + rng if rng else ''}, got {got(v)}", v)
            return None
        if t is float and not math.isfinite(v):
            self.add(key, f"expected a finite number, got {show(v)}", v)
            return None
        if (lo is not None and (v <= lo if lo_open else v < lo)) or (hi is not None and (v >= hi if hi_open else v > hi)):
            self.add(key, f"expected a number {_interval(lo, hi, lo_open, hi_open)}, got {show(v)}", v)
            return None
        return float(v)

    def integer(self, obj, key, required=False, lo=None, default=None):
        """A JSON integer (``640`` or ``640.0``) as ``int``, ``>= lo``."""
        v = obj.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.missing(key)
            return default
        t = type(v)
        if t is float and math.isfinite(v) and v.is_integer():
            v = int(v)
        elif t is not int:
            self.add(key, f"expected an integer{'' if lo is None else ' >= ' + str(lo)}, got {got(v)}", v)
            return None
        if lo is not None and v < lo:
            self.add(key, f"expected an integer >= {lo}, got {show(v)}", v)
            return None
        return v

    def string(self, obj, key, required=False, choices=None, nullable=False, default=None, pattern=None):
        """A non-empty JSON string, optionally one of ``choices`` or matching ``pattern``."""
        v = obj.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.missing(key)
            return default
        if v is None and nullable:
            return None
        return self.string_value(key, v, choices, pattern, nullable)

    def string_value(self, key, v, choices=None, pattern=None, nullable=False):
        if type(v) is not str or not v:
            what = "one of " + ", ".join(choices) if choices else "a non-empty string"
            self.add(key, f"expected {what}{' or null' if nullable else ''}, got {got(v)}", v)
            return None
        if choices is not None and v not in choices:
            self.add(key, f"expected one of {', '.join(choices)}, got {show(v)}", v)
            return None
        if pattern is not None and not pattern.fullmatch(v):
            self.add(key, f"expected a string matching {pattern.pattern}, got {show(v)}", v)
            return None
        return v

    def ident(self, obj, key, required=False, default=None):
        """An identifier: a non-empty string or an integer (kept as given)."""
        v = obj.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.missing(key)
            return default
        return self.ident_value(key, v)

    def ident_value(self, key, v):
        t = type(v)
        if (t is str and v) or t is int:
            return v
        self.add(key, f"expected an id (a non-empty string or an integer), got {got(v)}", v)
        return None

    # -- arrays --------------------------------------------------------------
    def vector(self, obj, key, n, required=False, default=None, nullable=False):
        """An array of exactly ``n`` finite numbers, as a tuple of floats."""
        v = obj.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.missing(key)
            return default
        if v is None and nullable:
            return None
        return self.vector_value(key, v, n)

    def vector_value(self, key, v, n):
        if type(v) is not list or len(v) != n:
            what = f"an array of {len(v)}" if type(v) is list else got(v)
            self.add(key, f"expected an array of {n} finite numbers, got {what}", v)
            return None
        out = []
        for i, x in enumerate(v):
            t = type(x)
            if (t is not float and t is not int) or (t is float and not math.isfinite(x)):
                self.add(f"{key}[{i}]", f"expected a finite number, got {got(x)}", x)
                return None
            out.append(float(x))
        return tuple(out)

    def id_list(self, obj, key, required=False, strings_only=False):
        """An array of ids (non-empty strings, or integers unless ``strings_only``), as a tuple."""
        v = obj.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.missing(key)
            return ()
        if type(v) is not list:
            self.add(key, f"expected an array of ids, got {got(v)}", v)
            return None
        for i, x in enumerate(v):
            t = type(x)
            if not ((t is str and x) or (t is int and not strings_only)):
                kind = "a non-empty string" if strings_only else "an id (a non-empty string or an integer)"
                self.add(f"{key}[{i}]", f"expected {kind}, got {got(x)}", x)
                return None
        return tuple(v)

    def obj(self, obj, key, required=False, nullable=False):
        """A JSON object (returned as-is) or ``None``."""
        v = obj.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.missing(key)
            return None
        if v is None and nullable:
            return None
        if type(v) is not dict and not isinstance(v, dict):
            self.add(key, f"expected an object{' or null' if nullable else ''}, got {got(v)}", v)
            return None
        return v


def extra_fields(obj: dict, known: frozenset) -> dict:
    """The unknown fields of ``obj``, in file order (kept and written back, otherwise ignored)."""
    if known.issuperset(obj):
        return {}
    return {k: v for k, v in obj.items() if k not in known}


ICAO24 = re.compile(r"[0-9a-fA-F]{6}")

# ----------------------------------------------------------------------- writing


def _json_default(o):
    # NumPy values from the numeric layers: write them as plain JSON numbers/arrays.
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, (tuple, set, frozenset)):
        return list(o)
    raise TypeError(f"cannot write a {type(o).__name__} as JSON")


_encoder = json.JSONEncoder(separators=(",", ":"), allow_nan=False, ensure_ascii=False, default=_json_default)


def dump_line(d: dict) -> str:
    """One compact JSON object (no NaN/Infinity: a writer refuses what no reader accepts)."""
    return _encoder.encode(d)


def write_lines(path_or_file, records: Iterable, to_dict: Callable[[Any], dict], what: str) -> int:
    """Write ``to_dict(record)`` for each record as JSON Lines; returns the number of lines."""
    n = 0
    with open_text_out(path_or_file) as out:
        buf = []
        for n, rec in enumerate(records, start=1):
            try:
                buf.append(dump_line(to_dict(rec)))
            except ValueError as exc:  # NaN / infinity in a numeric field
                raise ValueError(f"cannot write {what} record {n}: {exc} (non-finite numbers are not valid in DroneShield files)") from None
            if len(buf) >= 4096:
                out.write("\n".join(buf) + "\n")
                buf.clear()
        if buf:
            out.write("\n".join(buf) + "\n")
        out.flush()
    return n


def put_extra(d: dict, extra) -> dict:
    """Append the record's unknown fields after the known ones (known fields win a clash)."""
    if extra:
        for k, v in extra.items():
            if k not in d:
                d[k] = v
    return d


# ----------------------------------------------------------------------- schemas


@cache
def load_schema(name: str) -> dict:
    """The JSON Schema (Draft 2020-12) of a format: ``site``, ``detection``, ``truth``, ``track`` or ``assessment``."""
    text = resources.files("droneshield.core").joinpath("schemas", f"{name}.schema.json").read_text(encoding="utf-8")
    return json.loads(text)


@cache
def schema_validator(name: str):
    """A compiled ``jsonschema.Draft202012Validator`` for :func:`load_schema` ``(name)``."""
    import jsonschema

    schema = load_schema(name)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def text_of(stream, source: str | None = None) -> str:
    """The whole text of ``stream``; :class:`FormatError` (field ``encoding``) if any byte was not UTF-8."""
    if isinstance(stream, io.TextIOBase) or hasattr(stream, "read"):
        text = stream.read()
    else:
        text = "".join(stream)
    text = text.removeprefix("\ufeff")
    src = source or _source_name(stream)
    bad = undecodable_issue(text, src)
    if bad is not None:
        raise FormatError([bad], src)
    return text


def iter_records(stream, source: str, check: Callable) -> Iterator:
    """Yield ``check(obj, source, line)``'s record for valid lines and every issue otherwise, in file order."""
    for lineno, obj, bad in iter_json_lines(stream, source):
        if bad is not None:
            yield from bad
            continue
        rec, issues = check(obj, source, lineno)
        if rec is None:
            yield from issues
        else:
            yield rec


def read_records(path_or_file, iterate: Callable) -> ReadResult:
    """Run ``iterate(stream, source)`` over a path, ``"-"`` or a stream, splitting records from issues."""
    result = ReadResult()
    with open_text_in(path_or_file) as (stream, source):
        for item in iterate(stream, source):
            (result.issues if type(item) is FormatIssue else result.records).append(item)
    return result


def record_from_dict(d, check: Callable, source: str, line: int):
    """Validate one JSON object with ``check``; raises :class:`FormatError` listing every issue."""
    if not isinstance(d, dict):
        raise FormatError([FormatIssue(source, line, "json", f"expected a JSON object, got {_json_kind(d)}", d)], source)
    rec, issues = check(d, source, line)
    if rec is None:
        raise FormatError(issues, source)
    return rec
