"""The command line: ``jaxne run``, ``montecarlo``, ``tune``, ``plot`` and ``animate``
(``jaxne VERB --help`` shows every flag with its default and an example).

Errors of the project's own type print one line (``error: ...``) and exit with status 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys

from .runtime import use_all_cpu_cores as use_all_cpu_cores

__all__ = ["main", "use_all_cpu_cores"]


def _run(args) -> int:
    from .errors import fail
    from .files import output_folder
    from .provenance import resolved_toml
    from .run import run_scenario
    from .scenarios import load
    from .scenarios.tables import parse_overrides

    overrides = parse_overrides(args.overrides)
    if args.config_only and len(args.scenario) > 1:
        fail("--config-only", f"{len(args.scenario)} scenarios given", "pass one scenario: each "
             "prints as one TOML document")
    gains = _read_gains(args.gains) if args.gains else None
    if not args.config_only:
        output_folder(args.out, create=False)  # before any work; written at the end
    for name in args.scenario:
        sc = load(name, overrides)
        if args.config_only:
            print(resolved_toml(sc) or f"# {sc.name}: built in Python, no TOML tables")
            continue
        out = pathlib.Path(args.out) / sc.name
        run_scenario(sc, t1=args.t1, out=out, progress=not args.quiet, overrides=overrides,
                     gains=gains, argv=_command(args))
    return 0


def _command(args) -> list[str]:
    return ["jaxne", *args.argv]


def _montecarlo(args) -> int:
    import jax

    from .montecarlo import montecarlo
    from .plots import montecarlo_figures
    from .scenarios import load

    use_all_cpu_cores(args.cpu_devices)
    if args.coordinator:
        jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)
    sc = load(args.scenario, args.overrides)
    res = montecarlo(sc, args.samples, args.seed, chunk=args.chunk, t1=args.t1, out=args.out,
                     resume=args.resume, progress=not args.quiet)
    if res is None:
        print(f"process {jax.process_index()}: my chunks are written; run again with --resume "
              "once every process has finished to aggregate")
        return 0
    figs = montecarlo_figures(res, args.out, name=sc.name)
    st = res.stats
    print(f"{sc.name}: {st['samples']} samples, {st['non_finite']} non-finite; final relative error "
          f"median {st['final_relative_error']['q50']:.3g} (5-95 %: "
          f"{st['final_relative_error']['q05']:.3g} - {st['final_relative_error']['q95']:.3g}); "
          f"never below 1e-3: {st['never_below_1e-3_share']:.0%}")
    print(f"wrote {args.out}/montecarlo.npz, montecarlo_summary.json, " + ", ".join(figs))
    return 0


def _tune(args) -> int:
    from .provenance import provenance
    from .scenarios import load
    from .scenarios.tables import parse_overrides
    from .tune.report import tune_and_report

    sc = load(args.scenario, args.overrides)
    prov = provenance(sc, overrides=parse_overrides(args.overrides), argv=_command(args))
    tune_and_report(sc, args.out, steps=args.steps, batch=args.batch, t1=args.t1, lr=args.lr,
                    heldout=args.heldout, seed=args.seed, gains=args.gains,
                    peak_limit=args.peak_limit, with_sensitivity=args.sensitivity,
                    pareto_k=args.pareto, progress=not args.quiet, provenance=prov)
    return 0


def _read_gains(path):
    import json

    from .dynamics import Gains
    from .errors import fail

    try:
        doc = json.loads(pathlib.Path(path).read_text())
    except (OSError, ValueError) as exc:
        fail("--gains", f"cannot read {path} ({exc})", "pass a tuned_gains.json written by jaxne tune")
    g = doc.get("gains", doc) if isinstance(doc, dict) else None
    if isinstance(doc, dict) and "gains" in doc and doc["gains"] is None:
        fail("--gains", f"{path} holds no gains: {doc.get('evaluation', {}).get('tuned', {}).get('note')}",
             "tune again with a higher --peak-limit or more --steps")
    need, allowed = {"alpha", "beta", "gamma", "kappa"}, {"alpha", "beta", "gamma", "kappa", "sigma"}
    if not isinstance(g, dict) or not need <= set(g) or not set(g) <= allowed:
        fail("--gains", f"{path} has no gains table with alpha, beta, gamma, kappa (and optionally "
             "sigma)", "pass a tuned_gains.json written by jaxne tune")
    return Gains(**g)


class _Help(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Every flag's default in its help, and examples kept as written."""


_EXAMPLES = {
    "run": "example:\n  jaxne run usv-monotone --t1 60 --set gains.alpha=2.5 --out results",
    "montecarlo": "example:\n  jaxne montecarlo usv-monotone --samples 64 --t1 20 --out results/mc",
    "tune": "examples:\n  jaxne tune examples/custom_game.toml --steps 10 --t1 10 --out results/tune\n"
            "  jaxne tune usv-monotone --sensitivity --steps 0 --t1 10\n"
            "  jaxne tune examples/sparse-arms.toml --t1 60 --gains alpha,sigma --peak-limit 50",
    "plot": "example:\n  jaxne plot results/usv-monotone --out redrawn",
    "animate": "example:\n  jaxne animate results/usv-monotone --frames 60",
}


def _verb(sub, name: str, help: str):
    p = sub.add_parser(name, help=help, description=help, epilog=_EXAMPLES[name], formatter_class=_Help)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")
    return p


def _scenario_flags(p, nargs=None):
    p.add_argument("scenario", nargs=nargs, help="scenario name (usv-paper, usv-monotone) or .toml "
                   "path (kind usv-confrontation or python)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="override a scenario value by its dotted TOML key (repeatable), e.g. "
                   "--set gains.alpha=2.5 --set simulation.dt=5e-4; checked like the file")


def parser() -> argparse.ArgumentParser:
    """The ``jaxne`` argument parser (every verb, flag, default and example)."""
    from . import __version__

    ap = argparse.ArgumentParser(prog="jaxne", formatter_class=_Help, description="Distributed NE "
                                 "seeking in coalition games of uncertain Euler-Lagrange agents.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    ap.add_argument("--version", action="version", version=f"jaxne {__version__}")
    sub = ap.add_subparsers(dest="verb", required=True)
    run = _verb(sub, "run", "simulate a scenario, certify, write trajectory.nc, figures and summary.json")
    _scenario_flags(run, nargs="+")
    run.add_argument("--t1", type=float, default=None, help="horizon in seconds (None: the scenario's)")
    run.add_argument("--out", default="results", help="output folder: each scenario's files go to "
                     "OUT/NAME/ (NAME: the scenario's name)")
    run.add_argument("--gains", default=None, help="a tuned_gains.json (from jaxne tune) to use")
    run.add_argument("--config-only", action="store_true",
                     help="print the resolved scenario (TOML, after extends and --set) and stop")
    mc = _verb(sub, "montecarlo", "batched rollouts over random disturbances and plants")
    _scenario_flags(mc)
    mc.add_argument("--samples", type=int, required=True, default=argparse.SUPPRESS, help="number of samples")
    mc.add_argument("--chunk", type=int, default=64, help="samples per vmapped rollout (one file each)")
    mc.add_argument("--t1", type=float, default=None, help="horizon in seconds (None: the scenario's)")
    mc.add_argument("--seed", type=int, default=0, help="random seed: sample k uses fold_in(seed, k)")
    mc.add_argument("--out", default="results/montecarlo", help="output folder")
    mc.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    mc.add_argument("--coordinator", default=None,
                    help="host:port of process 0, for multi-process runs (jax.distributed)")
    mc.add_argument("--num-processes", type=int, default=1,
                    help="processes in a multi-process run (each takes samples k with k mod P = id)")
    mc.add_argument("--process-id", type=int, default=0, help="this process's id, 0 .. P-1")
    mc.add_argument("--cpu-devices", type=int, default=None,
                    help="CPU devices to shard over (None: one per core)")
    tu = _verb(sub, "tune", "tune the gains by gradient through rollouts, within a peak-control limit")
    _scenario_flags(tu)
    tu.add_argument("--steps", type=int, default=25, help="optimiser steps")
    tu.add_argument("--batch", type=int, default=4, help="fresh random samples per step")
    tu.add_argument("--t1", type=float, default=30.0, help="training and evaluation horizon (s)")
    tu.add_argument("--lr", type=float, default=0.1,
                    help="step length in log-gain space (normalised gradient steps with momentum; "
                    "halved after a step the validation samples reject)")
    tu.add_argument("--heldout", type=int, default=4, help="held-out samples each gain set is evaluated on")
    tu.add_argument("--seed", type=int, default=0, help="random seed of the training samples")
    tu.add_argument("--out", default="results/tune", help="output folder")
    tu.add_argument("--gains", default="alpha,beta,gamma,kappa,sigma",
                    help="which gains to tune, comma-separated (the others keep the scenario's)")
    tu.add_argument("--peak-limit", type=float, default=None, metavar="U",
                    help="largest peak control allowed on every held-out sample (None: the "
                    "scenario gains' own held-out peak)")
    tu.add_argument("--sensitivity", action="store_true",
                    help="first write d(loss)/d(log p) for every gain and loop parameter "
                    "(sensitivity.json, sensitivity.png)")
    tu.add_argument("--pareto", type=int, default=None, metavar="K",
                    help="also tune under K limits from 0.5x to 3x the scenario gains' peak "
                    "(pareto.json, pareto.png; K full tuning runs)")
    pl = _verb(sub, "plot", "re-draw every figure of a jaxne run from its saved files")
    pl.add_argument("result", help="a folder jaxne run wrote (summary.json, trajectory.nc)")
    pl.add_argument("--out", default=None, help="where to write the figures (None: the result folder)")
    an = _verb(sub, "animate", "write an animated GIF of a saved run (battlefield.gif or configurations.gif)")
    an.add_argument("result", help="a folder jaxne run wrote (summary.json, trajectory.nc)")
    an.add_argument("--out", default=None, help="where to write the GIF (None: the result folder)")
    an.add_argument("--frames", type=int, default=60,
                    help="number of frames, 2 to 2000, evenly spaced in time")
    an.add_argument("--fps", type=int, default=12, help="frames per second, 1 to 100")
    return ap


def main(argv=None) -> int:
    """Entry point of the ``jaxne`` command."""
    ap = parser()
    args = ap.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    import matplotlib

    from .errors import JaxneError
    from .runtime import enable_compilation_cache

    matplotlib.use("Agg")  # figures are files: no display needed, the same on every machine
    enable_compilation_cache()  # a second run of the same problem skips XLA's compilation

    try:
        if args.verb == "run":
            if args.t1 is not None and not (args.t1 > 0 and math.isfinite(args.t1)):
                raise SystemExit(_error("--t1: must be a finite positive number of seconds, got "
                                        f"{args.t1}. Fix: pass --t1 T with T > 0", args))
            return _run(args)
        if args.verb == "montecarlo":
            return _montecarlo(args)
        if args.verb == "tune":
            return _tune(args)
        if args.verb == "plot":
            from .replot import replot

            figs = replot(args.result, args.out)
            print(f"wrote {len(figs)} figures to {args.out or args.result}: " + ", ".join(figs))
            return 0
        if args.verb == "animate":
            from .replot import animate

            path = animate(args.result, args.out, frames=args.frames, fps=args.fps)
            print(f"wrote {path}")
            return 0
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
