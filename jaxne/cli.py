"""The command line: ``jaxne run``, ``montecarlo``, ``tune``, ``plot`` and ``animate``
(``jaxne VERB --help`` shows every flag with its default and an example).

Errors of the project's own type print one line (``error: ...``) and exit with status 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import pathlib
import sys

from .runtime import use_all_cpu_cores as use_all_cpu_cores

__all__ = ["main", "use_all_cpu_cores"]


def _run(args) -> int:
    from ._memory import check_saved_points
    from .errors import fail
    from .io._files import check_replaceable, folder_name, output_folder
    from .io._provenance import resolved_toml
    from .run import check_before_work, run_scenario, saved_floats
    from .scenarios import load
    from .scenarios.tables import parse_overrides

    overrides = parse_overrides(args.overrides)
    if args.config_only and len(args.scenario) > 1:
        fail("--config-only", f"{len(args.scenario)} scenarios given", "pass one scenario: each "
             "prints as one TOML document")
    gains = _read_gains(args.gains) if args.gains else None
    if not args.config_only:
        output_folder(args.out, create=False)  # before any work; written at the end
    problems = [load(name, overrides) for name in args.scenario]  # every one checked first
    if args.config_only:
        print(resolved_toml(problems[0]) or f"# {problems[0].name}: built in Python, no TOML tables")
        return 0
    seen = {}
    for arg, sc in zip(args.scenario, problems):
        folder_name(sc.name, f"scenario.name of {arg}")
        if sc.name in seen:
            fail("scenario.name", f"{seen[sc.name]} and {arg} are both named {sc.name!r}, so both "
                 f"would write {pathlib.Path(args.out) / sc.name}", "give each scenario its own "
                 "[scenario] name, or run them one at a time with different --out folders")
        seen[sc.name] = arg
        output_folder(pathlib.Path(args.out) / sc.name, create=False)
        check_replaceable(pathlib.Path(args.out) / sc.name, "--out")  # never another's folder
        # a state too large for even two save points names the problem's size, not t1
        check_saved_points(args.t1 or float(sc.t1), float(sc.options.save_every), saved_floats(sc))
        check_before_work(sc, args.t1)
    done = []
    try:
        for sc in problems:
            run_scenario(sc, t1=args.t1, out=pathlib.Path(args.out) / sc.name,
                         progress=not args.quiet, overrides=overrides, gains=gains, argv=_command(args))
            done.append(sc.name)
    except KeyboardInterrupt:
        left = [sc.name for sc in problems[len(done):]]
        raise _Interrupted(f"{left[0]} was stopped before its files were written; "
                           f"{pathlib.Path(args.out) / left[0]} is as it was before this run"
                           + (f" (finished: {', '.join(done)})" if done else "")) from None
    return 0


class _Interrupted(Exception):
    """Ctrl-C, with what was kept and how to go on."""


def _command(args) -> list[str]:
    return ["jaxne", *args.argv]


def _montecarlo(args) -> int:
    import jax

    from ._distributed import connect
    from ._options import check_fixed_step
    from .batch._executors import open_executor
    from .figures._plots import montecarlo_figures
    from .io._files import output_folder
    from .montecarlo import montecarlo
    from .scenarios import load
    from .scenarios.tables import parse_overrides

    _check_montecarlo_flags(args)
    output_folder(args.out, create=False)
    use_all_cpu_cores(args.cpu_devices)
    if args.sweep is not None:
        return _sweep(args)
    if args.coordinator:
        connect(args.coordinator, args.num_processes, args.process_id, args.coordinator_timeout)
    sc = load(args.scenario, args.overrides)
    check_fixed_step(sc.options, args.t1 or sc.t1)
    share = {} if args.chunks_of is None else dict(zip(("process_index", "process_count"),
                                                        _share(args.chunks_of)))
    try:
        with contextlib.ExitStack() as stack:
            ex = None if args.executor is None else stack.enter_context(open_executor(args.executor))
            res = montecarlo(sc, args.samples, args.seed, chunk=args.chunk, t1=args.t1,
                             out=args.out, resume=args.resume, progress=not args.quiet,
                             overrides=parse_overrides(args.overrides), executor=ex, **share)
    except KeyboardInterrupt:
        raise _Interrupted(f"the finished chunks are kept in {pathlib.Path(args.out) / 'chunks'}; "
                           "run the same command with --resume to go on from there") from None
    if res is None:
        me = share.get("process_index", jax.process_index())
        print(f"process {me}: my chunks are written; run again with --resume "
              "once every process has finished to aggregate")
        return 0
    figs = montecarlo_figures(res, args.out, name=sc.name)
    st = res.stats
    q = st["final_relative_error"]
    fmt = lambda v: "n/a" if v is None else f"{v:.3g}"  # noqa: E731 - None: no finite sample
    print(f"{sc.name}: {st['samples']} samples, {st['non_finite']} non-finite; final relative error "
          f"median {fmt(q['q50'])} (5-95 %: {fmt(q['q05'])} - {fmt(q['q95'])}); "
          f"never below 1e-3: {st['never_below_1e-3_share']:.0%}")
    if st["non_finite"] == st["samples"]:
        print("warning: every sample turned non-finite: no statistics of the finite ones (see "
              "montecarlo_summary.json)")
    print(f"wrote {args.out}/montecarlo.npz, montecarlo_summary.json, " + ", ".join(figs))
    return 0


def _sweep(args) -> int:
    import tomllib

    from ._options import check_fixed_step
    from .batch._executors import open_executor
    from .errors import fail
    from .io._provenance import Phases, provenance
    from .scenarios import load
    from .scenarios.tables import parse_overrides
    from .sweeps import check_folder, sweep, write

    key, sep, text = args.sweep.partition("=")
    try:
        values = tomllib.loads(f"v = [{text}]")["v"] if sep else None
    except tomllib.TOMLDecodeError:
        values = None
    if not key or not values or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                        for v in values):
        fail("--sweep", f"bad sweep {args.sweep!r}", "write KEY=V1,V2,... with numbers, e.g. "
             "--sweep communication.dropout=0,0.3,0.6")
    if args.resume or args.coordinator or args.chunks_of:
        fail("--sweep", "a sweep keeps no chunk files and runs from this process (its chunks "
             "may run as tasks of an --executor)", "leave out --resume, --coordinator and --chunks-of")
    sc = load(args.scenario, args.overrides)
    check_folder(args.out, sc.name, key.strip(), flag="--out")  # another sweep's files: before work
    check_fixed_step(sc.options, args.t1 or sc.t1)
    phases = Phases()
    with phases.compiling("samples", "compilation"), contextlib.ExitStack() as stack:
        ex = None if args.executor is None else stack.enter_context(open_executor(args.executor))
        res = sweep(sc, key.strip(), values, args.samples, args.seed, chunk=args.chunk, t1=args.t1,
                    progress=not args.quiet, executor=ex)
    prov = provenance(sc, phases=phases, overrides=parse_overrides(args.overrides), argv=_command(args))
    out = pathlib.Path(args.out)
    write(res, out, provenance=prov)
    fmt = lambda v: "n/a" if v is None else f"{v:.3g}"  # noqa: E731
    for r in res.rows():
        print(f"{res.setting} = {r['value']}: final relative error median "
              f"{fmt(r['final_error_median'])} (10-90 %: {fmt(r['final_error_q10'])} - "
              f"{fmt(r['final_error_q90'])}), {r['non_finite']} non-finite")
    print(f"wrote {out}/sweep.json, sweep.png")
    return 0


def _share(text: str) -> tuple[int, int]:
    """``--chunks-of I/P`` as ``(I, P)``, checked."""
    from .errors import fail

    i, _, p = text.partition("/")
    if not (i.isdigit() and p.isdigit() and 0 <= int(i) < int(p)):
        fail("--chunks-of", f"expected I/P with 0 <= I < P, got {text!r}",
             "pass --chunks-of 0/4 .. 3/4 (e.g. --chunks-of $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT)")
    return int(i), int(p)


def _check_montecarlo_flags(args) -> None:
    from .errors import fail

    for flag, value, low in (("--samples", args.samples, 1), ("--chunk", args.chunk, 1),
                             ("--num-processes", args.num_processes, 1)):
        if value < low:
            fail(flag, f"must be at least {low}, got {value}", f"pass {flag} {low} or more")
    from .runtime import check_cpu_devices

    check_cpu_devices(args.cpu_devices)  # at least 1, at most a few per core
    if not 0 <= args.process_id < args.num_processes:
        fail("--process-id", f"must be between 0 and {args.num_processes - 1} (--num-processes "
             f"{args.num_processes}), got {args.process_id}", "number the processes 0 .. P-1")
    exclusive = [f for f, v in (("--executor", args.executor), ("--chunks-of", args.chunks_of),
                                ("--coordinator", args.coordinator)) if v]
    if len(exclusive) > 1:
        fail(exclusive[1], f"cannot be combined with {exclusive[0]}",
             "choose one way to spread the chunks")
    if args.chunks_of is not None:
        _share(args.chunks_of)
    if args.num_processes > 1 and not args.coordinator:
        fail("--num-processes", f"{args.num_processes} processes need --coordinator HOST:PORT "
             "(without it every process would compute every chunk)",
             "pass --coordinator with process 0's address on every process")
    if not (args.coordinator_timeout > 0 and math.isfinite(args.coordinator_timeout)):
        fail("--coordinator-timeout", f"must be a positive number of seconds, got "
             f"{args.coordinator_timeout}", "pass --coordinator-timeout 60")
    _check_t1(args.t1)
    _check_seed(args.seed)


def _tune(args) -> int:
    from ._options import check_fixed_step
    from .io._provenance import Phases, provenance
    from .scenarios import load
    from .scenarios.tables import parse_overrides
    from .tune import TuneOptions, compute, write
    from .tune._pareto import check_count
    from .tune._report import wrote_line

    if args.pareto is not None:  # before the first rollout (0 would quietly draw no front)
        check_count(args.pareto, "--pareto")
    params = args.params
    if args.gains is not None:  # the first release's name of --params
        print("--gains is deprecated for jaxne tune: use --params", file=sys.stderr)
        params = args.gains
    options = TuneOptions(steps=args.steps, batch=args.batch, t1=args.t1, learning_rate=args.lr,
                          heldout=args.heldout, params=params, peak_limit=args.peak_limit,
                          global_budget=args.global_budget)
    sc = load(args.scenario, args.overrides)
    check_fixed_step(sc.options, options.t1)
    phases = Phases()
    prov = provenance(sc, overrides=parse_overrides(args.overrides), argv=_command(args))
    study = compute(sc, options, key=args.seed, with_sensitivity=args.sensitivity,
                    pareto_k=args.pareto, progress=not args.quiet, phases=phases)
    files = write(study, args.out, provenance=prov, phases=phases)
    print(study.table())
    print(wrote_line(args.out, files))
    return 0


def _read_gains(path):
    import json

    from .dynamics import GAIN_NAMES, Gains
    from .errors import fail

    try:
        doc = json.loads(pathlib.Path(path).read_text())
    except (OSError, ValueError) as exc:
        fail("--gains", f"cannot read {path} ({exc})", "pass a tuned_gains.json written by jaxne tune")
    g = doc.get("gains", doc) if isinstance(doc, dict) else None
    if isinstance(doc, dict) and "gains" in doc and doc["gains"] is None:
        fail("--gains", f"{path} holds no gains: {doc.get('evaluation', {}).get('tuned', {}).get('note')}",
             "tune again with a higher --peak-limit or more --steps")
    if not isinstance(g, dict):
        fail("--gains", f"{path} has no gains table with alpha, beta, gamma, kappa",
             "pass a tuned_gains.json written by jaxne tune")
    unknown = sorted(set(g) - set(GAIN_NAMES))
    missing = [k for k in ("alpha", "beta", "gamma", "kappa") if k not in g]
    if unknown:
        fail(f"--gains {unknown[0]}", f"unknown gain in {path} (its gains: {sorted(g)})",
             f"remove or rename it; the gains are {list(GAIN_NAMES)}")
    if missing:
        fail(f"--gains {missing[0]}", f"missing in {path} (its gains: {sorted(g)}; needed: alpha, "
             "beta, gamma, kappa)", "pass a tuned_gains.json written by jaxne tune")
    for k, v in g.items():  # Gains would take an array, and summary.json fail on it later
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            fail(f"--gains {k}", f"expected one number in {path}, got {v!r}",
                 f'write one number per gain, e.g. "{k}": 3.0')
    return Gains(**g)


class _Help(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Every flag's default in its help, and examples kept as written."""


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line errors (``error: ... Fix: ...``, exit status 2)."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message}. Fix: see `{self.prog} --help`.\n")


_EXAMPLES = {
    "run": "example:\n  jaxne run usv-monotone --t1 60 --set gains.alpha=2.5 --out results",
    "montecarlo": "example:\n  jaxne montecarlo usv-monotone --samples 64 --t1 20 --out results/mc",
    "tune": "examples:\n  jaxne tune usv-monotone --steps 10 --t1 10 --out results/tune\n"
            "  jaxne tune usv-monotone --sensitivity --steps 0 --t1 10\n"
            "  jaxne tune usv-monotone --t1 20 --params alpha,sigma --pareto 3 --out results/pareto\n"
            "your own problem: a scenario file of kind = \"python\" whose build names a function\n"
            "that returns a jaxne.Problem (the documentation's tutorial \"Your game in the loop\")",
    "plot": "examples:\n  jaxne plot results/usv-monotone --out redrawn\n"
            "  jaxne plot results/usv-monotone --style paper --out paper   (PDF, one column)\n"
            "  jaxne plot results/usv-monotone --paper   (the paper's Figs. 2-4, PDF)",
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
    from ._version import __version__

    ap = _Parser(prog="jaxne", formatter_class=_Help, description="Distributed NE "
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
    mc.add_argument("--coordinator-timeout", type=float, default=60.0,
                    help="seconds to wait for the coordinator (process 0) and the other processes")
    mc.add_argument("--chunks-of", default=None, metavar="I/P",
                    help="compute share I of P (chunks k with k mod P = I) with no coordinator, "
                    "e.g. one Slurm array task each; a later --resume aggregates")
    mc.add_argument("--executor", default=None, metavar="SPEC",
                    help="run each chunk as a task: processes:K (a local pool), dask-local:K (a "
                    "Dask cluster on this machine) or dask://HOST:PORT (a Dask scheduler); the "
                    "workers write into --out, which they must all see")
    mc.add_argument("--cpu-devices", type=int, default=None,
                    help="CPU devices to shard over (None: one per core)")
    mc.add_argument("--sweep", default=None, metavar="KEY=V1,V2,...",
                    help="run every value of one numeric setting (gains.NAME, "
                    "communication.dropout, actuators.limit, ...) on the same samples, batched in "
                    "one call per chunk; writes sweep.json and sweep.png")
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
    tu.add_argument("--params", default="alpha,beta,gamma,kappa,sigma",
                    help="which gains to tune, comma-separated (the others keep the scenario's)")
    tu.add_argument("--gains", default=None, help=argparse.SUPPRESS)  # deprecated: --params
    tu.add_argument("--peak-limit", type=float, default=None, metavar="U",
                    help="largest peak control allowed on every held-out sample (None: the "
                    "scenario gains' own held-out peak plus 0.1 %%)")
    tu.add_argument("--global-budget", type=int, default=40, metavar="N",
                    help="at most N candidates for the coarse global phase (a log-spaced design, "
                    "then a pattern search, on the exact-sgn validation loss) before the "
                    "gradient steps; 0: none")
    tu.add_argument("--sensitivity", action="store_true",
                    help="first write d(loss)/d(log p) for every gain and loop parameter "
                    "(sensitivity.json, sensitivity.png)")
    tu.add_argument("--pareto", type=int, default=None, metavar="K",
                    help="also tune under K limits from 0.5x to 3x the scenario gains' peak "
                    "(pareto.json, pareto.png; K full tuning runs)")
    _figure_verbs(sub)
    return ap


def _figure_verbs(sub) -> None:
    """``jaxne plot`` and ``jaxne animate``: figures from a saved run."""
    pl = _verb(sub, "plot", "re-draw every figure of a jaxne run from its saved files")
    pl.add_argument("result", help="a folder jaxne run wrote (summary.json, trajectory.nc)")
    pl.add_argument("--out", default=None, help="where to write the figures (None: the result folder)")
    pl.add_argument("--style", choices=("screen", "paper"), default="screen",
                    help="screen: 8 x 4.5 in, 10-pt text, titles; paper: one IEEE column (3.5 in "
                    "wide), 8-pt text, mathtext labels, no titles, colour-blind-safe colours")
    pl.add_argument("--format", choices=("png", "pdf", "svg"), default=None,
                    help="file format (None: png for screen, pdf for paper)")
    pl.add_argument("--dpi", type=float, default=None,
                    help="resolution in dots per inch (None: 110 for screen, 300 for paper)")
    pl.add_argument("--paper", action="store_true",
                    help="draw the paper's Figs. 2-4 in its layout instead (a USV confrontation's "
                    "run; pdf unless --format says otherwise)")
    an = _verb(sub, "animate", "write an animated GIF of a saved run (battlefield.gif or configurations.gif)")
    an.add_argument("result", help="a folder jaxne run wrote (summary.json, trajectory.nc)")
    an.add_argument("--out", default=None, help="where to write the GIF (None: the result folder)")
    an.add_argument("--frames", type=int, default=60,
                    help="number of frames, 2 to 2000, evenly spaced in time")
    an.add_argument("--fps", type=int, default=12, help="frames per second, 1 to 100")
    an.add_argument("--style", choices=("screen", "paper"), default="screen",
                    help="the still figures' styles (colours, fonts, size)")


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
            _check_t1(args.t1)
            return _run(args)
        if args.verb == "montecarlo":
            return _montecarlo(args)
        if args.verb == "tune":
            from .io._files import output_folder

            _check_t1(args.t1)
            _check_seed(args.seed)
            output_folder(args.out, create=False)
            return _tune(args)
        if args.verb == "plot":
            from .figures._replot import replot

            figs = replot(args.result, args.out, style=args.style, format=args.format, dpi=args.dpi,
                          paper=args.paper)
            print(f"wrote {len(figs)} figures to {args.out or args.result}: " + ", ".join(figs))
            return 0
        if args.verb == "animate":
            from .figures._replot import animate

            path = animate(args.result, args.out, frames=args.frames, fps=args.fps, style=args.style)
            print(f"wrote {path}")
            return 0
    except JaxneError as exc:
        return _error(str(exc), args, exc)
    except OSError as exc:  # the file system said no (a full disk, a folder gone mid-run, ...)
        where = f"{exc.filename}: " if exc.filename else ""
        return _error(f"{where}{exc.strerror or exc}. Fix: check that path, its permissions and "
                      "the free space, then run again", args, exc)
    except (KeyboardInterrupt, _Interrupted) as exc:
        if args.debug:
            raise
        kept = f": {exc}" if isinstance(exc, _Interrupted) else ""
        print(f"interrupted (Ctrl-C){kept}", file=sys.stderr)
        return 130
    return 0


def _check_t1(t1) -> None:
    from .errors import fail

    if t1 is not None and not (t1 > 0 and math.isfinite(t1)):
        fail("--t1", f"must be a finite positive number of seconds, got {t1}", "pass --t1 T with T > 0")


def _check_seed(seed) -> None:
    from .errors import fail

    if not -2**63 <= seed < 2**63:
        fail("--seed", f"{seed} does not fit in 64 bits", "pass a seed between -2**63 and 2**63 - 1")


def _error(msg, args, exc=None) -> int:
    if args.debug and exc is not None:
        raise exc
    print(f"error: {msg}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
