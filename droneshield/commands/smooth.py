"""``droneshield smooth``: factor-graph smoothing of recorded tracks.

    droneshield smooth --site site.json --detections detections.jsonl --tracks tracks.jsonl --out smoothed.jsonl
                       [--robust huber|cauchy|none] [--q-mps2 3] [--q-vertical-mps2 0.3] [--tau-vertical-s 5] [--adapt-q] [--max-iterations 30] [--time-limit-s 30]
                       [--q-segment-s 4] [--no-reassociate] [--no-gate] [--reassociation-margin 2.944]

The process noise is estimated per 4 s segment of each track by default
(``--q-segment-s``; ``--q-segment-s 0`` or ``--adapt-q`` use one fixed CV model
per run or per track): the configuration of the acceptance figures in
``docs/smoothing.md``. The climb rate reverts to level flight with time
constant ``--tau-vertical-s`` (default 5 s; ``0``: the random-walk climb rate
of constant velocity); ``--rts`` always uses constant velocity.

Writes the same ``tracks.jsonl`` format: every input row, with each track's
state and covariance replaced by the smoothed ones (``"smoothed": true`` in
the row; rows of tracks that could not be smoothed are written unchanged).
``--rts`` writes the Rauch–Tung–Striebel baseline instead (filter rows only,
no detections used).

By default the smoother re-associates contested scans (two tracks close in
one sensor's measurement space, detections swapped by the tracker) against
the smoothed tracks and re-smooths the tracks that change; a changed row's
``detections`` lists the ids it now uses and its ``reassociated`` field the
``[filter id, smoothed id]`` pairs. ``--no-reassociate`` keeps the tracker's
associations. Then it drops every detection that falls outside the tracker's
0.999 chi-square gate of its own track smoothed without it (the row's
``gated_out`` field lists them); ``--no-gate`` keeps them all.

stderr: each bad input line (file:line: field: message), each smoothing
issue (track, detection, sensor: message), then one JSON summary line.
Exit code 1 if any input line was bad or any track could not be smoothed.
"""
from __future__ import annotations

import argparse
import json
import sys

#: process-noise scales tried per track under --adapt-q (powers of two around the default model)
ADAPT_Q_SCALES = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)

HELP = "smooth recorded tracks with a GTSAM factor graph: tracks.jsonl -> smoothed tracks.jsonl"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--site", required=True, help="site.json")
    parser.add_argument("--detections", required=True, help="detections.jsonl the tracks were made from")
    parser.add_argument("--tracks", required=True, help="tracks.jsonl from `droneshield track` ('-' = stdin)")
    parser.add_argument("--out", required=True, help="smoothed tracks.jsonl ('-' = stdout)")
    add_smoothing_options(parser)
    parser.add_argument("--rts", action="store_true", help="write the RTS baseline instead of the factor graph")
    parser.add_argument("--quiet", action="store_true", help="no summary line on stderr")


def add_smoothing_options(parser: argparse.ArgumentParser) -> None:
    """Options shared with ``droneshield track --smooth`` and ``droneshield calibrate``."""
    parser.add_argument("--robust", default="huber", choices=["huber", "cauchy", "none"],
                        help="robust kernel on each detection (default huber)")
    parser.add_argument("--q-mps2", type=float, default=3.0,
                        help="constant-velocity horizontal acceleration noise spectral density, m^2/s^3 (default 3)")
    parser.add_argument("--q-vertical-mps2", type=float, default=0.3,
                        help="vertical spectral density, m^2/s^3 (default 0.3: drones hold altitude)")
    parser.add_argument("--tau-vertical-s", type=float, default=5.0,
                        help="time constant (s) with which the climb rate reverts to level flight (Ornstein-Uhlenbeck "
                             "vertical velocity; default 5; 0 = random-walk climb rate, plain constant velocity)")
    parser.add_argument("--adapt-q", action="store_true",
                        help="one process-noise scale per track (1/8 .. 8 x) of highest evidence (7 solves) instead "
                             "of per-segment scales (ignored when --q-segment-s > 0 is given)")
    parser.add_argument("--q-segment-s", type=float, default=None,
                        help="the process noise varies along each track: horizontal/vertical scales per segment of "
                             "this many seconds, by regularised marginal likelihood (default 4; 0 = one fixed model; "
                             "without it, --adapt-q selects the fixed model with one scale per track)")
    parser.add_argument("--no-reassociate", action="store_true",
                        help="keep the tracker's associations: no smoothing-time re-association of contested scans "
                             "(default: re-associate, see docs/smoothing.md; smoothing only)")
    parser.add_argument("--no-gate", action="store_true",
                        help="keep every associated detection: no smoothing-time gating (default: drop a detection "
                             "outside the tracker's 0.999 gate of its own leave-one-out smoothed track; smoothing only)")
    parser.add_argument("--reassociation-margin", type=float, default=None,
                        help="log-evidence gain a re-associated run of scans needs (default ln 19 = 2.94)")
    parser.add_argument("--max-iterations", type=int, default=30, help="Levenberg-Marquardt iterations per track")
    parser.add_argument("--time-limit-s", type=float, default=30.0, help="wall-clock limit per track (s)")


def read_inputs(args, need_tracks: bool = True):
    """(site, detections, tracks, number of bad lines), every bad line printed to stderr."""
    from droneshield.core import formats

    site = formats.read_site(args.site)
    bad = set()  # (file, line): a line with several problems is one bad line
    dr = formats.read_detections(args.detections, site=site)
    for issue in dr.issues:
        print(str(issue), file=sys.stderr)
        bad.add((issue.file, issue.line))
    tracks = []
    if need_tracks:
        tr = formats.read_tracks(args.tracks, site=site)
        for issue in tr.issues:
            print(str(issue), file=sys.stderr)
            bad.add((issue.file, issue.line))
        tracks = tr.records
    return site, dr.records, tracks, len(bad)


def _check(args):
    if not (args.q_mps2 > 0):
        raise ValueError(f"--q-mps2 must be > 0, got {args.q_mps2}")
    if not (args.q_vertical_mps2 > 0):
        raise ValueError(f"--q-vertical-mps2 must be > 0, got {args.q_vertical_mps2}")
    tau = getattr(args, "tau_vertical_s", 0.0)
    if not (tau >= 0):
        raise ValueError(f"--tau-vertical-s must be >= 0 s (0 = constant velocity), got {tau}")
    if args.max_iterations < 1:
        raise ValueError(f"--max-iterations must be >= 1, got {args.max_iterations}")
    if not (args.time_limit_s > 0):
        raise ValueError(f"--time-limit-s must be > 0, got {args.time_limit_s}")
    seg = getattr(args, "q_segment_s", None)
    if seg is not None and not (seg >= 0):
        raise ValueError(f"--q-segment-s must be >= 0 (0 = one fixed model), got {seg}")
    margin = getattr(args, "reassociation_margin", None)
    if margin is not None and not (margin >= 0):
        raise ValueError(f"--reassociation-margin must be >= 0, got {margin}")


def motion_from_args(args, rts: bool = False):
    """The motion model the options describe: CV horizontally, OU climb rate (CV for ``--tau-vertical-s 0``
    and for the RTS baseline, which smooths the tracker's CV-mode posteriors)."""
    from droneshield.tracking.motion import ConstantVelocity
    from droneshield.tracking.smoothing.flight_models import VerticalOUVelocity

    tau = getattr(args, "tau_vertical_s", 0.0)
    if rts or not tau:
        return ConstantVelocity(args.q_mps2, q_vertical_mps2=args.q_vertical_mps2)
    return VerticalOUVelocity(args.q_mps2, q_vertical_mps2=args.q_vertical_mps2, tau_vertical_s=tau)


def smooth_rows(site, detections, tracks, args):
    """(rows, issues, summary dict) of the factor-graph smoother with the command's options."""
    from droneshield.tracking.smoothing import DEFAULT_Q_SEGMENT_S, smooth_tracks
    from droneshield.tracking.smoothing.gating import DEFAULT_GATE_PROBABILITY

    seg = getattr(args, "q_segment_s", None)
    adapt = getattr(args, "adapt_q", False)
    if seg is None:
        seg = None if adapt else DEFAULT_Q_SEGMENT_S
    elif seg == 0:
        seg = None
    scales = ADAPT_Q_SCALES if adapt and seg is None else None
    rep = smooth_tracks(site, detections, tracks, motion=motion_from_args(args), kernel=args.robust,
                        max_iterations=args.max_iterations, time_limit_s=args.time_limit_s, q_scales=scales,
                        q_segment_s=seg, reassociate=not getattr(args, "no_reassociate", False),
                        reassociation_margin=getattr(args, "reassociation_margin", None),
                        gate_probability=None if getattr(args, "no_gate", False) else DEFAULT_GATE_PROBABILITY)
    n_ok = sum(1 for r in rep.results.values() if r.smoothed)
    summary = {"tracks": len(rep.results), "smoothed": n_ok, "not_smoothed": len(rep.results) - n_ok,
               **({"q_scale": {str(k): r.q_scale for k, r in rep.results.items()}} if scales else {}),
               "q_segment_s": seg,
               "iterations": {str(k): r.solve.iterations for k, r in rep.results.items() if r.solve is not None},
               "issues": len(rep.issues)}
    if rep.gating is not None:
        summary["gating"] = {k: (round(v, 3) if isinstance(v, float) else v)
                             for k, v in rep.gating.items() if k != "rejected"}
    if rep.reassociation is not None:
        summary["reassociation"] = {k: (round(v, 3) if isinstance(v, float) else v)
                                    for k, v in rep.reassociation.items() if k != "changes"}
    return rep.tracks, rep.issues, summary


def run(args: argparse.Namespace) -> int:
    from droneshield.core import formats

    _check(args)
    site, dets, tracks, bad = read_inputs(args)
    if args.rts:
        from droneshield.tracking.smoothing import rts_smooth_tracks

        rows, issues = rts_smooth_tracks(tracks, motion_from_args(args, rts=True)), []
        summary = {"tracks": len({r.track for r in tracks}), "method": "rts"}
    else:
        rows, issues, summary = smooth_rows(site, dets, tracks, args)
    for issue in issues:
        print(f"droneshield smooth: {issue}", file=sys.stderr)
    formats.write_tracks(args.out, rows)
    if not args.quiet:
        summary["bad_lines"] = bad
        print("droneshield smooth: " + json.dumps(summary, sort_keys=True), file=sys.stderr)
    return 1 if bad or summary.get("not_smoothed") else 0
