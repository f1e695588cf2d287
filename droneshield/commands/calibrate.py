"""``droneshield calibrate``: estimate per-sensor azimuth bias (and position error) from recorded tracks.

    droneshield calibrate --site site.json --detections detections.jsonl --tracks tracks.jsonl [--out corrected_site.json]
                          [--position] [--reference rf1 ...] [--prior-bias-deg 5]

Prints one JSON object on stdout: ``{sensor_id: {"az_bias_deg": ..., "sigma_deg": ...,
"n_detections": ...}, ...}`` (with ``offset_m`` / ``offset_sigma_m`` under
``--position``). The bias is what the sensor adds to the true azimuth
(compass degrees). ``--out`` writes the site with each sensor's
``az_bias_deg`` recorded and its position corrected. stderr: bad input lines
and issues (e.g. a sensor with no detections). Exit 1 if there were any.
"""
from __future__ import annotations

import argparse
import json
import sys

HELP = "estimate sensor azimuth biases from recorded tracks; prints JSON, --out writes a corrected site"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .smooth import add_smoothing_options

    parser.add_argument("--site", required=True, help="site.json")
    parser.add_argument("--detections", required=True, help="detections.jsonl")
    parser.add_argument("--tracks", required=True, help="tracks.jsonl ('-' = stdin)")
    parser.add_argument("--out", default=None, help="write the corrected site.json here ('-' = stdout)")
    parser.add_argument("--position", action="store_true", help="also estimate each sensor's position offset")
    parser.add_argument("--reference", nargs="*", default=[], help="sensor ids held fixed (bias zero)")
    parser.add_argument("--prior-bias-deg", type=float, default=5.0, help="1-sigma prior on each bias (deg)")
    parser.add_argument("--prior-offset-m", type=float, default=10.0, help="1-sigma prior on each offset (m)")
    add_smoothing_options(parser)


def run(args: argparse.Namespace) -> int:
    from droneshield.core import formats
    from droneshield.tracking.smoothing import calibrate_sensors, corrected_site

    from .smooth import _check, motion_from_args, read_inputs

    _check(args)
    if not (args.prior_bias_deg > 0 and args.prior_offset_m > 0):
        raise ValueError("--prior-bias-deg and --prior-offset-m must be > 0")
    site, dets, tracks, bad = read_inputs(args)
    unknown = [r for r in args.reference if r not in site.sensor_ids]
    if unknown:
        raise ValueError(f"--reference: unknown sensor id(s) {unknown}; site has {list(site.sensor_ids)}")
    res = calibrate_sensors(site, dets, tracks, motion=motion_from_args(args), kernel=args.robust,
                            estimate_position=args.position, prior_bias_deg=args.prior_bias_deg,
                            prior_offset_m=args.prior_offset_m, reference=args.reference,
                            max_iterations=max(args.max_iterations, 40), time_limit_s=args.time_limit_s * 2)
    for issue in res.issues:
        print(f"droneshield calibrate: {issue}", file=sys.stderr)
    if args.out is not None:
        formats.write_site(args.out, corrected_site(site, res))
    if args.out != "-":
        print(json.dumps(res.to_dict(), sort_keys=True))
    else:
        print(json.dumps(res.to_dict(), sort_keys=True), file=sys.stderr)
    return 1 if bad or res.issues else 0
