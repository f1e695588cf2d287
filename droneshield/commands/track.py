"""``droneshield track``: run the multi-target tracker over a detection stream.

    droneshield track --site site.json --detections detections.jsonl --out tracks.jsonl [--config tracker.yaml]

``--detections`` and ``--out`` accept ``-`` (stdin / stdout), so the command
pipes (``droneshield simulate ... | droneshield track --detections - --out -``).
Detections are read line by line and fed to the streaming tracker in small
time-ordered batches (out-of-order lines within the tracker's ``lag_s`` are
used); ``tracks.jsonl`` gets every confirmed track at every update (6-D ENU
state, 6x6 covariance, the ids of the detections used and their sensors) and
a ``deleted`` record when a confirmed track ends.

stderr: each bad input line (file:line: field: message, from the formats
reader), then one summary line with the tracker's rejections per reason and
the per-scan timing, and a note if detections were ``too_old`` to use (a file
not in time order: ``--sort`` reads it whole and tracks it in time order).
Exit code 1 if any input line was bad, else 0.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys

HELP = "run the multi-target tracker: detections -> tracks.jsonl"

# A batch is handed to the tracker when it holds this many detections or spans this long (s).
_BATCH_MAX = 2000
_BATCH_SPAN_S = 0.05


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--site", required=True, help="site.json (sensors and assets)")
    parser.add_argument("--detections", required=True, help="detections.jsonl ('-' = stdin)")
    parser.add_argument("--out", required=True, help="tracks.jsonl to write ('-' = stdout)")
    parser.add_argument("--config", default=None, help="tracker config, YAML or JSON (see docs/tracker.md)")
    parser.add_argument("--quiet", action="store_true", help="do not print the summary line on stderr")
    parser.add_argument("--sort", action="store_true",
                        help="read the whole file and track its detections in time order (a recording not "
                             "sorted by time, e.g. by sensor; holds the detections in memory)")
    parser.add_argument("--smooth", action="store_true",
                        help="write factor-graph smoothed tracks instead (see `droneshield smooth`; holds the run in memory)")
    from .smooth import add_smoothing_options

    add_smoothing_options(parser)


def _time_ordered(items):
    """The reader's issues as they come, then its detections sorted by time (stable: file order
    within one time); non-numeric times sort first, for the tracker to reject."""
    dets = []
    for item in items:
        if hasattr(item, "sensor"):
            dets.append(item)
        else:
            yield item
    yield from sorted(dets, key=lambda d: d.t if isinstance(d.t, float) else float("-inf"))


def _batches(items, stats):
    """Group the reader's stream into small batches; FormatIssues are reported and counted."""
    batch, t0 = [], None
    for item in items:
        if not hasattr(item, "sensor"):  # a FormatIssue; a line's several issues come one after another
            print(str(item), file=sys.stderr)
            stats["format_issues"] += 1
            if (item.file, item.line) != stats["last_bad"]:
                stats["last_bad"] = (item.file, item.line)
                stats["bad_lines"] += 1
            continue
        t = item.t
        if batch and (len(batch) >= _BATCH_MAX or t0 is None or abs(t - t0) > _BATCH_SPAN_S):
            yield batch
            batch, t0 = [], None
        if t0 is None:
            t0 = t
        batch.append(item)
    if batch:
        yield batch


def run(args: argparse.Namespace) -> int:
    from droneshield.core import formats
    from droneshield.core.formats.common import dump_line, open_text_file, stdin_text
    from droneshield.tracking import Tracker
    from droneshield.tracking.tracker import REJECT_REASONS

    site = formats.read_site(args.site)  # FormatError (ValueError) -> one clear line, exit 1
    tracker = Tracker(site, args.config)
    stats = {"bad_lines": 0, "format_issues": 0, "last_bad": None, "written": 0}
    source = "<stdin>" if args.detections == "-" else args.detections
    with contextlib.ExitStack() as stack:
        # Not-UTF-8 bytes are reported for their line (field "encoding"); the rest of the stream is read on.
        src = stdin_text() if args.detections == "-" else stack.enter_context(open_text_file(args.detections))
        dst = sys.stdout if args.out == "-" else stack.enter_context(open(args.out, "w", encoding="utf-8"))
        items = formats.iter_detections(src, source=source, site=site)
        if args.sort:
            items = _time_ordered(items)
        kept_rows, kept_dets = [], []
        for batch in _batches(items, stats):
            if args.smooth:
                kept_dets.extend(batch)
                kept_rows.extend(tracker.process(batch))
                continue
            for snap in tracker.process(batch):
                dst.write(dump_line(formats.track_to_dict(snap)) + "\n")
                stats["written"] += 1
        # End of stream: the scans still waiting for the stream's clock run now.
        if args.smooth:
            kept_rows.extend(tracker.drain())
        else:
            for snap in tracker.drain():
                dst.write(dump_line(formats.track_to_dict(snap)) + "\n")
                stats["written"] += 1
        tracker.flush()
        if args.smooth:
            from .smooth import smooth_rows

            rows, issues, stats["smoothing"] = smooth_rows(site, kept_dets, kept_rows, args)
            for issue in issues:
                print(f"droneshield track --smooth: {issue}", file=sys.stderr)
            for snap in rows:
                dst.write(dump_line(formats.track_to_dict(snap)) + "\n")
                stats["written"] += 1
        dst.flush()
    if not args.quiet:
        rejected = {k: v for k, v in tracker.stats.items() if k in REJECT_REASONS and v}
        summary = {
            "bad_lines": stats["bad_lines"],
            "format_issues": stats["format_issues"],
            "detections": tracker.stats["detections"],
            "rejected": rejected,
            "out_of_sequence": tracker.stats["out_of_sequence"],
            # the stream clock (Tracker._schedule): scans that waited for it, its jumps over
            # silences, and restarts from a provisional clock set by an outlier at the head
            "stream_clock": {k: tracker.stats[k] for k in ("waited_scans", "clock_jumps", "clock_restarts")},
            "tracks_confirmed": tracker.stats["tracks_confirmed"],
            "snapshots_written": stats["written"],
            **({"smoothing": stats["smoothing"]} if "smoothing" in stats else {}),
            "scan_timing": tracker.timing_summary(),
        }
        print("droneshield track: " + json.dumps(summary, sort_keys=True), file=sys.stderr)
    late = tracker.stats["too_old"]
    if late:
        hint = "" if args.sort else "; if the file is not in time order, run with --sort"
        print(f"droneshield track: note: {late} detections lay more than lag_s ({tracker.config.lag_s:g} s) behind "
              f"the stream time and were not used{hint}", file=sys.stderr)
    return 1 if stats["bad_lines"] else 0
