"""``droneshield assess``: tracks + detections -> assessments.jsonl (threat, alert, evidence).

    droneshield assess --site site.json --tracks tracks.jsonl --detections detections.jsonl \\
        --out assessments.jsonl [--weights weights.json] [--preset default] [--timeline]

Every confirmed track snapshot gets a row: ``threat`` (paper Eq. 2, weights from
``--weights`` or the paper's (0.35, 0.25, 0.30, 0.10)), ``alert`` (Table II,
thresholds from the Table D-III ``--preset``), ``evidence`` {rf, acoustic,
visual, context} with null for a missing modality, ``intent``/``forecast``/
``swarm`` null (later layers); ``--swarm`` takes the swarm layer's verdicts
({track id: true | {"hostile": ...} | {"collective_intent": ...}}). ``fusion`` in each row says what the score was
renormalised over and why modalities are missing. ``--timeline`` prints the
operator's alert timeline (time, track, level, recommended action) on stderr.

Bad lines in the inputs are reported (file:line: field: message), the rest is
assessed, exit code 1. A bad weights file is an error (exit 1), never a silent
fallback to the default weights.
"""
from __future__ import annotations

import argparse
import sys

HELP = "fuse evidence per track into a threat score and alert level: tracks -> assessments.jsonl"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--site", required=True, help="site.json")
    parser.add_argument("--tracks", required=True, help="tracks.jsonl from `droneshield track` ('-' = stdin)")
    parser.add_argument("--detections", required=True, help="detections.jsonl the tracks were made from")
    parser.add_argument("--out", required=True, help="assessments.jsonl to write ('-' = stdout)")
    parser.add_argument("--weights", help="weights.json from `droneshield fusion learn` (default: the paper's weights)")
    parser.add_argument("--preset", default="default", choices=["conservative", "default", "operational"],
                        help="alert thresholds of Table D-III (default: default)")
    parser.add_argument("--window-s", type=float, default=10.0, help="evidence sliding window in seconds (default 10)")
    parser.add_argument("--rf-silent-share", default="0.2",
                        help="share of drones with no RF link the DF sensors can hear (FHSS, encrypted, autonomous): "
                             "a covered, RF-silent track gets R = P(drone | silent) from it (default 0.2); "
                             "'missing' = RF silence is a missing modality")
    parser.add_argument("--min-dwell-s", type=float, default=10.0, help="minimum time between alert changes per track (s)")
    parser.add_argument("--timeline", action="store_true", help="print the operator's alert timeline on stderr")
    parser.add_argument("--swarm", help="JSON object {track id: swarm verdict} from the swarm layer (raises SWARM_CRITICAL)")


def run(args: argparse.Namespace) -> int:
    from droneshield.core import formats
    from droneshield.fusion.alerts import alert_config
    from droneshield.fusion.assess import alert_timeline, assess_tracks
    from droneshield.fusion.evidence import EvidenceConfig
    from droneshield.fusion.score import PAPER_WEIGHTS
    from droneshield.fusion.weights import read_weights

    if sum(1 for p in (args.tracks, args.detections) if p == "-") > 1:
        print("droneshield assess: error: only one of --tracks/--detections can be '-' (stdin)", file=sys.stderr)
        return 2
    weights = read_weights(args.weights) if args.weights else PAPER_WEIGHTS  # WeightsFileError -> exit 1
    if args.window_s <= 0:
        print("droneshield assess: error: --window-s must be > 0", file=sys.stderr)
        return 2
    if args.rf_silent_share.strip().lower() == "missing":
        silent = {}
    else:
        try:
            silent = {"rf": float(args.rf_silent_share)}
            EvidenceConfig(silent_drone_share=silent)
        except ValueError:
            print(f"droneshield assess: error: --rf-silent-share must be a number in [0, 1] or 'missing', "
                  f"got {args.rf_silent_share!r}", file=sys.stderr)
            return 2
    config = alert_config(args.preset, min_dwell_s=args.min_dwell_s)
    swarm = _read_swarm(args.swarm) if args.swarm else None
    site = formats.read_site(args.site)
    dets = formats.read_detections(args.detections, site=site)
    tracks = formats.read_tracks(args.tracks, site=site)
    had_issues = False
    for issue in list(dets.issues) + list(tracks.issues):
        print(str(issue), file=sys.stderr)
        had_issues = True
    events: list = []
    rows = assess_tracks(site, tracks.records, dets.records, weights=weights, alerts=config,
                         evidence_config=EvidenceConfig(window_s=args.window_s, silent_drone_share=silent), swarm=swarm, events=events)
    formats.write_assessments(args.out, rows)
    if args.timeline:
        print("alert timeline (time, track, level, recommended action):", file=sys.stderr)
        for line in alert_timeline(events):
            print("  " + line, file=sys.stderr)
    src = "paper defaults" if not args.weights else args.weights
    print(f"droneshield assess: {len(rows)} rows for {len({r.track for r in rows})} tracks; weights: {src}; "
          f"preset: {args.preset}; {len(events)} alert changes", file=sys.stderr)
    return 1 if had_issues else 0


def _read_swarm(path: str) -> dict:
    """{track id: verdict} from a JSON object file; keys match track ids as strings or integers."""
    import json

    from droneshield.fusion.alerts import swarm_is_hostile

    with open(path, encoding="utf-8") as f:
        try:
            doc = json.load(f)
        except UnicodeDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON: byte {exc.start} is not UTF-8") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON: {exc}") from exc
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a JSON object {{track id: verdict}}")  # noqa: TRY004 (the CLI reports ValueError)
    out = {}
    for k, v in doc.items():
        swarm_is_hostile(v)  # ValueError naming the bad verdict type
        out[k] = v
        if k.lstrip("-").isdigit():
            out[int(k)] = v
    return out
