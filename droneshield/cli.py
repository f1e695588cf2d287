"""The ``droneshield`` command line.

Each sub-command lives in its own module under :mod:`droneshield.commands`
and exposes ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. Modules are imported only when their command runs, and
heavy imports (torch, gtsam, open3d) happen inside ``run`` so that, for
example, ``droneshield track`` never loads torch.

Exit codes: 0 success; 1 the input had errors (each reported on stderr with
file, line and field) but the rest was processed; 2 usage error.
Every file argument accepts ``-`` for stdin/stdout so commands pipe.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help). Help strings live here so `--help` imports nothing.
COMMANDS = {
    "demo": ("droneshield.commands.demo", "run the end-to-end demo on the built-in default scenario"),
    "simulate": ("droneshield.commands.simulate", "simulate a scenario: writes site.json, detections.jsonl, truth.jsonl"),
    "validate": ("droneshield.commands.validate", "validate DroneShield files and report every bad line"),
    "report": ("droneshield.commands.report", "print simulator statistics reports (e.g. kinematics vs Table B-I)"),
    "track": ("droneshield.commands.track", "run the multi-target tracker: detections -> tracks.jsonl"),
    "evaluate": ("droneshield.commands.evaluate", "score tracks or assessments against truth; prints one JSON object"),
    "smooth": ("droneshield.commands.smooth", "smooth recorded tracks with a GTSAM factor graph: tracks.jsonl -> smoothed tracks.jsonl"),
    "calibrate": ("droneshield.commands.calibrate", "estimate sensor azimuth biases from recorded tracks; prints JSON, --out writes a corrected site"),
    "assess": ("droneshield.commands.assess", "fuse evidence into threat scores and alert levels: tracks -> assessments.jsonl"),
    "fusion": ("droneshield.commands.fusion", "learn the fusion weights from confirmed incidents (Dirichlet-Bayesian, Eq. 3)"),
}


def build_parser(selected: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="droneshield", description="DroneShield counter-drone toolkit.")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == selected:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


def _version() -> str:
    from droneshield import __version__

    return __version__


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    selected = next((a for a in argv if not a.startswith("-")), None)
    if selected is not None and selected not in COMMANDS:
        selected = None
    parser = build_parser(selected)
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # Downstream closed the pipe (e.g. `| head`): not an error of ours.
        return 0
    except (OSError, ValueError) as exc:
        # Expected, user-facing failures (missing file, bad config): one clear line.
        print(f"droneshield {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
