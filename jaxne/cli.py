"""The command line: ``jaxne run SCENARIO [--t1 T] [--out DIR] [--debug]``.

Errors of the project's own type print one line (``error: ...``) and exit with status 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

__all__ = ["main"]


def _run(args) -> int:
    from .run import run_scenario
    from .scenarios import load

    for name in args.scenario:
        sc = load(name)
        out = pathlib.Path(args.out)
        if len(args.scenario) > 1:
            out = out / sc.name
        run_scenario(sc, t1=args.t1, out=out, progress=not args.quiet)
    return 0


def main(argv=None) -> int:
    """Entry point of the ``jaxne`` command."""
    ap = argparse.ArgumentParser(prog="jaxne", description="Distributed NE seeking in coalition "
                                 "games of uncertain Euler-Lagrange agents.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="verb", required=True)
    run = sub.add_parser("run", help="simulate a scenario, certify, write figures and summary.json")
    run.add_argument("scenario", nargs="+", help="scenario name (usv-paper, usv-monotone) or .toml path")
    run.add_argument("--t1", type=float, default=None, help="horizon in seconds (default: the scenario's)")
    run.add_argument("--out", default="results", help="output folder (default: results; one "
                     "subfolder per scenario when several are given)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--debug", action="store_true", help="show tracebacks")
    args = ap.parse_args(argv)
    from .errors import JaxneError

    try:
        if args.verb == "run":
            if args.t1 is not None and not args.t1 > 0:
                raise SystemExit(_error("--t1: must be a positive number of seconds, got "
                                        f"{args.t1}. Fix: pass --t1 T with T > 0", args))
            return _run(args)
    except JaxneError as exc:
        return _error(str(exc), args, exc)
    return 0


def _error(msg, args, exc=None) -> int:
    if args.debug and exc is not None:
        raise exc
    print(f"error: {msg}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
