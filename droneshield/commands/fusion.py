"""``droneshield fusion learn``: the Dirichlet-Bayesian weight posterior (paper Eq. 3).

    droneshield fusion learn --incidents incidents.jsonl --out weights.json [--prior-strength 20] [--seed 0]

Reads confirmed incidents (evidence {rf, acoustic, visual, context} with null
for a missing modality, outcome 0/1), computes the MAP weights with cvxpy and
the posterior mean and 95% credible intervals by MCMC, and writes the
versioned weights file (``"format": "droneshield-fusion-weights"``,
``"version": 1``) that ``droneshield assess --weights`` loads. A summary goes
to stdout as one JSON object.

Bad lines, duplicates and contradictory incidents are reported on stderr
(file:line: field: message); the clean rest is used and the exit code is 1.
"""
from __future__ import annotations

import argparse
import json
import sys

HELP = "learn the fusion weights from confirmed incidents (Dirichlet-Bayesian, Eq. 3)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="fusion_command", metavar="ACTION", required=True)
    learn = sub.add_parser("learn", help="incidents.jsonl -> weights.json", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    learn.add_argument("--incidents", required=True, help="incidents.jsonl ('-' = stdin)")
    learn.add_argument("--out", required=True, help="weights.json to write ('-' = stdout)")
    learn.add_argument("--prior-strength", type=float, default=20.0,
                       help="Dirichlet prior strength kappa: a = kappa*(0.35,0.25,0.30,0.10); each a_k >= 1 "
                            "(kappa >= 10); default 20")
    learn.add_argument("--seed", type=int, default=0, help="MCMC seed (default 0)")
    show = sub.add_parser("show", help="validate and print a weights file")
    show.add_argument("weights", help="weights.json")


def run(args: argparse.Namespace) -> int:
    from droneshield.fusion.weights import read_weights_file

    if args.fusion_command == "show":
        print(json.dumps(read_weights_file(args.weights)))
        return 0
    from droneshield.fusion.incidents import incidents_to_arrays, read_incidents
    from droneshield.fusion.weights import (
        dirichlet_prior,
        learn_weights,
        posterior_summary,
        write_weights,
    )

    dirichlet_prior(args.prior_strength)  # ValueError with the reason -> exit 1 before any work
    res = read_incidents(args.incidents)
    for issue in res.issues:
        print(str(issue), file=sys.stderr)
    if not res.records:
        print(f"droneshield fusion learn: error: no usable incidents in {args.incidents}; weights not written",
              file=sys.stderr)
        return 1
    values, avail, y = incidents_to_arrays(res.records)
    post = learn_weights(values, avail, y, prior_strength=args.prior_strength, seed=args.seed)
    write_weights(args.out, post)
    if args.out != "-":
        summary = posterior_summary(post)
        summary["out"] = args.out
        summary["issues"] = len(res.issues)
        print(json.dumps(summary))
    return 1 if res.issues else 0
