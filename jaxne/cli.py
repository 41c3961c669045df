"""The command line: ``jaxne run SCENARIO [--t1 T] [--out DIR]``, ``jaxne montecarlo SCENARIO
--samples N [--chunk C] [--t1 T] [--out DIR] [--resume]``.

Errors of the project's own type print one line (``error: ...``) and exit with status 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from .runtime import use_all_cpu_cores as use_all_cpu_cores

__all__ = ["main", "use_all_cpu_cores"]


def _run(args) -> int:
    from .run import run_scenario
    from .scenarios import load

    for name in args.scenario:
        sc = load(name)
        out = pathlib.Path(args.out)
        if len(args.scenario) > 1:
            out = out / sc.name
        run_scenario(sc, t1=args.t1, out=out, progress=not args.quiet,
                     gains=_read_gains(args.gains) if args.gains else None)
    return 0


def _montecarlo(args) -> int:
    import jax

    from .montecarlo import montecarlo
    from .plots import montecarlo_figures
    from .scenarios import load

    use_all_cpu_cores(args.cpu_devices)
    if args.coordinator:
        jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)
    sc = load(args.scenario)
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
    import pathlib as pl

    from . import theory
    from .dynamics import Gains
    from .files import atomic_write_json
    from .plots import tuning_figures
    from .scenarios import load
    from .tune import tune

    sc = load(args.scenario)
    bounds = theory.gain_bounds(sc.game, sc.coalition_graphs, sc.global_graph)
    theory_gains, theory_note = None, None
    if bounds["alpha"] is not None:
        g = sc.gains.to_dict()
        vals = {k: (1.01 * bounds[k] if bounds.get(k) else g[k]) for k in ("alpha", "beta", "kappa")}
        vals["gamma"] = max(g["gamma"], 1.01 * bounds["gamma"])
        theory_gains = Gains(**vals)
        missing = [k for k in ("alpha", "beta", "kappa") if not bounds.get(k)]
        theory_note = ("1.01 x Theorem 1's sufficient bounds" + (f"; no bound for {missing}, the "
                       f"scenario's value is kept ({bounds['reasons']})" if missing else ""))
    res = tune(sc, steps=args.steps, batch=args.batch, key=args.seed, t1=args.t1,
               learning_rate=args.lr, heldout=args.heldout, progress=not args.quiet,
               theory_gains=theory_gains)
    out = pl.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if theory_gains is None:
        res.evaluation["theory"] = {"heldout_loss": None, "time_to_1e-3": None, "peak_control": None,
                                    "note": f"no sufficient gains: {bounds['reasons'].get('alpha')}"}
    else:
        res.evaluation["theory"]["note"] = theory_note
    doc = {"scenario": sc.name, "gains": res.gains.to_dict(), "evaluation": res.evaluation,
           "settings": res.settings, "history": res.history}
    atomic_write_json(out / "tuned_gains.json", doc)
    figs = tuning_figures(res.history, out, name=sc.name)
    print("| gains | held-out loss | time to 1e-3 (s) | peak control |")
    print("|---|---|---|---|")
    for k in ("paper", "theory", "tuned"):
        ev = res.evaluation[k]
        none = "diverged" if ev.get("finite") is False else "n/a"
        fmt = lambda v, none=none: none if v is None else f"{v:.4g}"
        print(f"| {k} | {fmt(ev.get('heldout_loss'))} | {fmt(ev.get('time_to_1e-3'))} | "
              f"{fmt(ev.get('peak_control'))} |")
    print(f"tuned gains: {res.gains.to_dict()}")
    print(f"wrote {out / 'tuned_gains.json'}, " + ", ".join(figs))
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
    if not isinstance(g, dict) or set(g) != {"alpha", "beta", "gamma", "kappa"}:
        fail("--gains", f"{path} has no gains table with alpha, beta, gamma, kappa",
             "pass a tuned_gains.json written by jaxne tune")
    return Gains(**g)


def main(argv=None) -> int:
    """Entry point of the ``jaxne`` command."""
    ap = argparse.ArgumentParser(prog="jaxne", description="Distributed NE seeking in coalition "
                                 "games of uncertain Euler-Lagrange agents.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    from . import __version__

    ap.add_argument("--version", action="version", version=f"jaxne {__version__}")
    sub = ap.add_subparsers(dest="verb", required=True)
    run = sub.add_parser("run", help="simulate a scenario, certify, write figures and summary.json")
    run.add_argument("scenario", nargs="+", help="scenario name (usv-paper, usv-monotone) or .toml "
                     "path (kind usv-confrontation or python)")
    run.add_argument("--t1", type=float, default=None, help="horizon in seconds (default: the scenario's)")
    run.add_argument("--out", default="results", help="output folder (default: results; one "
                     "subfolder per scenario when several are given)")
    run.add_argument("--gains", default=None, help="a tuned_gains.json (from jaxne tune) to use")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--debug", action="store_true", help="show tracebacks")
    mc = sub.add_parser("montecarlo", help="batched rollouts over random disturbances and plants")
    mc.add_argument("scenario", help="scenario name or .toml path")
    mc.add_argument("--samples", type=int, required=True, help="number of samples")
    mc.add_argument("--chunk", type=int, default=64, help="samples per vmapped rollout (default 64)")
    mc.add_argument("--t1", type=float, default=None, help="horizon in seconds")
    mc.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    mc.add_argument("--out", default="results/montecarlo", help="output folder")
    mc.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    mc.add_argument("--coordinator", default=None,
                    help="host:port of process 0, for multi-process runs (jax.distributed)")
    mc.add_argument("--num-processes", type=int, default=1)
    mc.add_argument("--process-id", type=int, default=0)
    mc.add_argument("--cpu-devices", type=int, default=None,
                    help="CPU devices to shard over (default: one per core)")
    mc.add_argument("--quiet", action="store_true", help="no progress bar")
    mc.add_argument("--debug", action="store_true", help="show tracebacks")
    tu = sub.add_parser("tune", help="tune the four gains by gradient through rollouts")
    tu.add_argument("scenario", help="scenario name or .toml path")
    tu.add_argument("--steps", type=int, default=25, help="optimiser steps (default 25)")
    tu.add_argument("--batch", type=int, default=4, help="random samples per step (default 4)")
    tu.add_argument("--t1", type=float, default=30.0, help="training and evaluation horizon (s)")
    tu.add_argument("--lr", type=float, default=0.1, help="adam learning rate on log-gains")
    tu.add_argument("--heldout", type=int, default=4,
                    help="held-out samples each gain set is evaluated on (default 4)")
    tu.add_argument("--seed", type=int, default=0)
    tu.add_argument("--out", default="results/tune", help="output folder")
    tu.add_argument("--quiet", action="store_true", help="no progress bar")
    tu.add_argument("--debug", action="store_true", help="show tracebacks")
    args = ap.parse_args(argv)
    import matplotlib

    from .errors import JaxneError
    from .runtime import enable_compilation_cache

    matplotlib.use("Agg")  # figures are files: no display needed, the same on every machine
    enable_compilation_cache()  # a second run of the same problem skips XLA's compilation

    try:
        if args.verb == "run":
            if args.t1 is not None and not args.t1 > 0:
                raise SystemExit(_error("--t1: must be a positive number of seconds, got "
                                        f"{args.t1}. Fix: pass --t1 T with T > 0", args))
            return _run(args)
        if args.verb == "montecarlo":
            return _montecarlo(args)
        if args.verb == "tune":
            return _tune(args)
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
