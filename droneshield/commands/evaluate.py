"""``droneshield evaluate``: score tracks (and, later, assessments) against truth; prints ONE JSON object.

    droneshield evaluate --truth truth.jsonl --tracks tracks.jsonl [--cutoff-m 50] [--site site.json]

Tracks part (keys): ``gospa_mean`` (m), ``gospa_loc`` / ``gospa_missed`` /
``gospa_false`` (the p = 2 terms, m^2, time means), ``ospa_mean`` (m),
``mota``, ``motp_m``, ``id_switches``, ``rmse_m``, ``nees_mean`` (6-D,
position + velocity) with ``nees_interval_95``, ``n_truth``, ``n_tracks``,
``duration_s``; with ``--site`` also ``crlb_rmse_m``: the single-scan
Cramér–Rao bound of the site's geometry on 3-D position, RMS over the truth
samples the geometry fixes in 3-D; with ``--nees-breakdown`` also
``nees_tail`` (the NEES samples above chi-square's 99 % quantile and the mean
of the rest, against a matched filter's 1 % and 5.87) and
``nees_by_truth_motion`` (mean NEES while the matched object hovers, cruises,
turns, accelerates or climbs). See :mod:`droneshield.evaluation.tracking_metrics`
and :mod:`droneshield.evaluation.nees_diagnostics` for the definitions.

Bad lines in the inputs are reported on stderr (file:line: field: message),
the rest is scored, and the exit code is 1.
"""
from __future__ import annotations

import argparse
import json
import sys

HELP = "score tracks or assessments against truth; prints one JSON object"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--truth", required=True, help="truth.jsonl ('-' = stdin)")
    parser.add_argument("--tracks", help="tracks.jsonl written by `droneshield track`")
    parser.add_argument("--site", help="site.json: adds the single-scan CRLB of the geometry (crlb_rmse_m)")
    parser.add_argument("--cutoff-m", type=float, default=50.0, help="GOSPA/OSPA cutoff c in metres (default 50)")
    parser.add_argument(
        "--match-threshold-m", type=float, default=None, help="CLEAR-MOT match distance in metres (default: the cutoff)"
    )
    parser.add_argument(
        "--max-age-s", type=float, default=2.0, help="a track with no snapshot for longer is not reported (default 2)"
    )
    parser.add_argument(
        "--step-s", type=float, default=None, help="evaluate every STEP seconds (default: at every truth time)"
    )
    parser.add_argument("--nees-breakdown", action="store_true",
                        help="add nees_tail and nees_by_truth_motion: where the mean NEES comes from")
    parser.add_argument("--kinds", default=None, help="comma-separated truth kinds to score (e.g. drone); default all")
    # Assessments part (fusion engineer): droneshield.evaluation.fusion_metrics.evaluate_assessments_cli.
    parser.add_argument("--assessments", help="assessments.jsonl from `droneshield assess` (needs --tracks, --detections)")
    parser.add_argument("--detections", help="detections.jsonl (its truth_id fields label each track)")
    parser.add_argument("--task", choices=["detection", "threat"], default="detection",
                        help="assessments: drone vs confusers (detection) or hostile intent (threat)")
    parser.add_argument("--roc-plot", help="assessments: write the ROC curves of the ablations to this PNG")
    parser.add_argument("--no-cv", action="store_true", help="assessments: skip the 5-fold cross-validation")


def run(args: argparse.Namespace) -> int:
    from droneshield.core import formats

    if args.cutoff_m <= 0 or args.max_age_s < 0 or (getattr(args, "step_s", None) is not None and args.step_s <= 0):
        print("droneshield evaluate: error: --cutoff-m and --step-s must be > 0, --max-age-s >= 0", file=sys.stderr)
        return 2
    if args.tracks is None and getattr(args, "assessments", None) is None:
        print("droneshield evaluate: error: give --tracks (the file to score against --truth)", file=sys.stderr)
        return 2
    if args.tracks == "-" and args.truth == "-":
        print("droneshield evaluate: error: only one of --truth/--tracks can be '-' (stdin)", file=sys.stderr)
        return 2

    had_issues = False
    truth = formats.read_truth(args.truth)
    had_issues |= _report(truth.issues)
    site = formats.read_site(args.site) if args.site else None  # FormatError (a ValueError) -> exit 1

    result: dict = {}
    if args.tracks is not None:
        tracks = formats.read_tracks(args.tracks)
        had_issues |= _report(tracks.issues)
        result.update(_score_tracks(args, truth.records, tracks.records, site))
    # The assessments part (``--assessments``) adds its keys to ``result`` here.
    if getattr(args, "assessments", None) is not None:
        from droneshield.evaluation.fusion_metrics import evaluate_assessments_cli

        part, bad = evaluate_assessments_cli(args, truth.records)
        had_issues |= bad
        result.update(part)

    print(json.dumps(result, allow_nan=False))
    return 1 if had_issues else 0


def _score_tracks(args, truth, tracks, site) -> dict:
    import numpy as np

    from droneshield.evaluation.crlb import crlb_rmse_m
    from droneshield.evaluation.tracking_metrics import TruthTable, evaluate_tracks

    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()] if args.kinds else None
    table = TruthTable.from_states(truth, kinds=kinds)
    steps = None
    if getattr(args, "step_s", None) and table.t_s.size:
        steps = np.arange(table.t_s[0], table.t_s[-1] + 1e-9, args.step_s)
    scores = evaluate_tracks(
        table,
        tracks,
        cutoff_m=args.cutoff_m,
        match_threshold_m=args.match_threshold_m,
        max_age_s=args.max_age_s,
        eval_times_s=steps,
    )
    out = scores.summary()
    if getattr(args, "nees_breakdown", False):
        from droneshield.evaluation.nees_diagnostics import nees_by_truth_motion, nees_tail_breakdown

        out["nees_tail"] = nees_tail_breakdown(scores.nees6, 6, 0.99)
        out["nees_by_truth_motion"] = nees_by_truth_motion(scores, table)
    if site is not None:
        pos = table.state[..., :3].reshape(-1, 3)
        pos = pos[~np.isnan(pos[:, 0])]
        bound = crlb_rmse_m(site, pos) if pos.size else np.zeros(0)
        finite = np.isfinite(bound)
        out["crlb_rmse_m"] = float(np.sqrt(np.mean(bound[finite] ** 2))) if np.any(finite) else None
        out["crlb_observable_fraction"] = float(np.mean(finite)) if bound.size else None
    return out


def _report(issues) -> bool:
    for issue in issues:
        print(str(issue), file=sys.stderr)
    return bool(issues)
