"""``droneshield validate FILE... [--format F] [--site SITE]``: check DroneShield files.

Every problem goes to stderr as ``file:line: field: message``; one summary
line per file goes to stdout (``file: N records, K errors``). Exit status 0
when every file is clean, 1 when any has errors, 2 on a usage error (a format
that cannot be told, an unreadable file).

The format of each FILE comes from its name (``site*.json``,
``detections*.jsonl``, ``truth*.jsonl``, ``tracks*.jsonl``,
``assessments*.jsonl``); ``--format`` gives it for the files whose name does
not say (and for ``-``, stdin). Sensor ids in detections and tracks are
checked against ``--site`` or, failing that, the first site file among the
arguments.
"""
from __future__ import annotations

import fnmatch
import os
import sys

HELP = "validate DroneShield files and report every bad line"
FORMATS = ("site", "detections", "truth", "tracks", "assessments")
NAME_PATTERNS = (
    ("site", "site*.json"),
    ("detections", "detections*.jsonl"),
    ("truth", "truth*.jsonl"),
    ("tracks", "tracks*.jsonl"),
    ("assessments", "assessments*.jsonl"),
)


def add_arguments(parser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE", help="files to check; - reads stdin (needs --format)")
    parser.add_argument(
        "--format",
        choices=FORMATS,
        help="format of the FILEs whose name does not tell it (required for -)",
    )
    parser.add_argument("--site", metavar="SITE", help="site.json whose sensor ids the other files must use")


def format_from_name(path: str):
    """The format a file name announces (``site*.json`` -> ``site``, ...), or ``None``."""
    name = os.path.basename(path)
    for fmt, pattern in NAME_PATTERNS:
        if fnmatch.fnmatchcase(name, pattern):
            return fmt
    return None


def _usage(msg: str) -> int:
    print(f"droneshield validate: error: {msg}", file=sys.stderr)
    return 2


def _readable(path: str):
    """Why ``path`` cannot be read, or ``None``."""
    if path == "-":
        return None
    if not os.path.exists(path):
        return f"{path}: no such file"
    if os.path.isdir(path):
        return f"{path}: is a directory"
    if not os.access(path, os.R_OK):
        return f"{path}: permission denied"
    return None


def run(args) -> int:
    from droneshield.core import formats

    for path in list(args.files) + ([args.site] if args.site else []):
        why = _readable(path)
        if why:
            return _usage(why)
    jobs = []
    for path in args.files:
        fmt = format_from_name(path) if path != "-" else None
        fmt = fmt or args.format
        if fmt is None:
            if path == "-":
                return _usage("reading stdin (-) needs --format (one of: " + ", ".join(FORMATS) + ")")
            return _usage(
                f"cannot tell the format of {path!r} from its name (expected site*.json, detections*.jsonl, "
                "truth*.jsonl, tracks*.jsonl or assessments*.jsonl); give --format"
            )
        jobs.append((path, fmt))
    if sum(p == "-" for p, _ in jobs) > 1:
        return _usage("stdin (-) can be read only once")

    listed = [p for p, _ in jobs]
    site_jobs = [p for p, f in jobs if f == "site"]
    site_source = args.site or (site_jobs[0] if site_jobs else None)
    # Sites first, so that the other files are checked against one.
    order = [(args.site, "site")] if args.site and args.site not in listed else []
    order += [(p, "site") for p in site_jobs] + [(p, f) for p, f in jobs if f != "site"]

    status, site = 0, None
    for path, fmt in order:
        try:
            n, k, got = _check_file(formats, path, fmt, site)
        except (OSError, UnicodeDecodeError) as exc:
            print(f"droneshield validate: error: cannot read {_name(path)}: {exc}", file=sys.stderr)
            status = 2
            continue
        if path == site_source:
            site = got
            if site is None and any(f != "site" for _, f in jobs):
                print(f"droneshield validate: note: {path} has errors; sensor ids in the other files are not checked", file=sys.stderr)
        if path in listed:
            print(f"{_name(path)}: {n} records, {k} errors", flush=True)
        if k and status == 0:
            status = 1
    return status


def _name(path: str) -> str:
    return "<stdin>" if path == "-" else path


def _check_file(formats, path: str, fmt: str, site):
    """Report the issues of one file on stderr; returns ``(records, errors, site or None)``."""
    from droneshield.core.formats.common import open_text_in

    err = sys.stderr
    if fmt == "site":
        result = formats.read_site_result(path)
        for issue in result.issues:
            print(issue, file=err)
        return len(result.records), len(result.issues), (result.records[0] if result.records else None)
    iterate = {
        "detections": lambda s, src: formats.iter_detections(s, src, site=site),
        "truth": formats.iter_truth,
        "tracks": lambda s, src: formats.iter_tracks(s, src, site=site),
        "assessments": formats.iter_assessments,
    }[fmt]
    n = k = 0
    with open_text_in(path) as (stream, source):
        for item in iterate(stream, source):
            if isinstance(item, formats.FormatIssue):
                k += 1
                print(item, file=err)
            else:
                n += 1
    return n, k, None
