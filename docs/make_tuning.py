"""The README's tuning numbers: `jaxne tune` on sparse-arms (three generator seeds) and the
usv-monotone gradient-against-grid comparison, written as tables between markers.

Run from the repository root:
  python docs/make_tuning.py run SEED [--t1 60]   # jaxne tune's defaults on sparse-arms, seed SEED
                                                 # -> docs/tuning/sparse-arms-SEED/ (about 20 min)
  python -m benchmarks.tune_vs_grid              # usv-monotone: tune and the 3^4 grid (results.json)
  python docs/make_tuning.py --readme            # the tables, from those files, into README.md

The problem whose gains are far too small (docs/tuning/coupled-arms.md):
  python docs/make_tuning.py coupled [--global-budget N] [--name coupled-arms]
                                   # jaxne tune examples/coupled-arms.toml --t1 60 --peak-limit
                                   # 1.4x the paper's held-out peak -> docs/tuning/NAME/
  python -m benchmarks.tune_vs_grid --problem coupled-arms   # tune and a 4^4 grid (results.json)
  python docs/make_tuning.py --coupled-doc       # the tables into docs/tuning/coupled-arms.md
  python docs/make_tuning.py recheck SEED [--default-draws]
                                   # sparse-arms with today's tuner -> docs/tuning/recheck/ (or,
                                   # without its own sampling=, docs/tuning/default-draws/)
"""

import argparse
import json
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
HERE = ROOT / "docs" / "tuning"


def run(seed: int, t1: float = 60.0, *, out: pathlib.Path | None = None,
        default_draws: bool = False, argv=None) -> pathlib.Path:
    """`jaxne tune examples/sparse-arms.toml --t1 T` (otherwise its defaults) for generator seed
    ``seed``, into ``out`` (default docs/tuning/sparse-arms-SEED/); ``default_draws``: without
    the example's own ``sampling=`` (the draws jaxne sizes to the arm, issue 32). Writes the
    wall time, process CPU time and load average beside it (``machine.json``)."""
    import time

    sys.path.insert(0, str(ROOT / "examples"))
    from sparse_arms import build_problem

    from jaxne.io import provenance
    from jaxne.tune import TuneOptions, compute, write

    sc = build_problem(seed)
    if default_draws:
        sc = sc.replace(sampling=None)
    out = HERE / f"sparse-arms-{seed}" if out is None else out
    argv = argv or ["docs/make_tuning.py", "run", str(seed), "--t1", str(t1)]
    options = TuneOptions(steps=25, batch=4, t1=t1, learning_rate=0.1, heldout=4,
                          params="alpha,beta,gamma,kappa,sigma", peak_limit=None)
    load0, start, cpu0 = os.getloadavg(), time.perf_counter(), time.process_time()
    study = compute(sc, options, key=0, progress=True)
    wall, load1, cpu = time.perf_counter() - start, os.getloadavg(), time.process_time() - cpu0
    files = write(study, out, provenance=provenance(sc, argv=argv))
    (out / "machine.json").write_text(json.dumps(
        {"wall_s": wall, "cpu_s": cpu, "load_average_before": load0, "load_average_after": load1,
         "cpu_count": os.cpu_count(), "default_draws": default_draws}, indent=1))
    print(study.table())
    print(f"wrote {out / files[0]}, " + ", ".join(files[1:]))
    return out


def recheck(seed: int, t1: float = 60.0, default_draws: bool = False) -> pathlib.Path:
    """:func:`run` with today's tuner into docs/tuning/recheck/sparse-arms-SEED/ (beside the
    earlier run of docs/tuning/sparse-arms-SEED/), or, with ``default_draws``, into
    docs/tuning/default-draws/sparse-arms-SEED/."""
    where = (HERE / "default-draws") if default_draws else RECHECK
    argv = ["docs/make_tuning.py", "recheck", str(seed), "--t1", str(t1)] + (
        ["--default-draws"] if default_draws else [])
    return run(seed, t1, out=where / f"sparse-arms-{seed}", default_draws=default_draws, argv=argv)


#: The coupled-arms runs use this multiple of the paper's gains' held-out peak as the limit.
COUPLED_PEAK_FACTOR = 1.4


def run_coupled(t1: float = 60.0, global_budget: int | None = None, name: str = "coupled-arms",
                steps: int = 25) -> pathlib.Path:
    """`jaxne tune examples/coupled-arms.toml --t1 T --peak-limit U` with U = 1.4x the paper's
    gains' held-out peak (otherwise tune's defaults; ``global_budget`` None: its default)."""
    import time

    from jaxne.io import provenance
    from jaxne.scenarios import load
    from jaxne.tune import TuneOptions, compute, evaluate_gains, write

    sc = load(ROOT / "examples" / "coupled-arms.toml")
    paper, _ = evaluate_gains(sc, sc.gains, t1=t1, samples=4, key=0)
    limit = COUPLED_PEAK_FACTOR * paper["peak_control"]
    fields = {} if global_budget is None else {"global_budget": global_budget}
    options = TuneOptions(steps=steps, t1=t1, peak_limit=limit, **fields)
    argv = ["docs/make_tuning.py", "coupled", "--t1", str(t1), "--name", name] + (
        [] if global_budget is None else ["--global-budget", str(global_budget)])
    load0, start, cpu0 = os.getloadavg(), time.perf_counter(), time.process_time()
    study = compute(sc, options, key=0, progress=True)
    wall, load1, cpu = time.perf_counter() - start, os.getloadavg(), time.process_time() - cpu0
    out = HERE / name
    files = write(study, out, provenance=provenance(sc, argv=argv))
    (out / "machine.json").write_text(json.dumps(
        {"wall_s": wall, "cpu_s": cpu, "load_average_before": load0, "load_average_after": load1,
         "cpu_count": os.cpu_count(), "peak_limit": limit}, indent=1))
    print(study.table())
    print(f"wrote {out / files[0]}, " + ", ".join(files[1:]))
    return out


def _g(v, f=".3g"):
    return "n/a" if v is None else format(v, f)


def arms_table() -> str:
    rows = ["| generator seed | paper: held-out loss | tuned: held-out loss | ratio | peak control, "
            "tuned / paper | final relative error (median), paper / tuned | "
            "tuned gains (alpha, beta, gamma, kappa, sigma) |",
            "|---|---|---|---|---|---|---|"]
    seed_of = lambda p: int(p.parent.name.split("-")[-1])
    for path in sorted(HERE.glob("sparse-arms-*/tuned_gains.json"), key=seed_of):
        d = json.loads(path.read_text())
        p, t = d["evaluation"]["paper"], d["evaluation"]["tuned"]
        g = d["gains"] or {}
        ratio = p["heldout_loss"] / t["heldout_loss"] if t["heldout_loss"] else None
        peak = t["peak_control"] / p["peak_control"] if t["peak_control"] else None
        rows.append(f"| {seed_of(path)} | {_g(p['heldout_loss'])} | {_g(t['heldout_loss'])} | "
                    f"{_g(ratio, '.2f')}x | {_g(peak, '.3f')} | {_g(p['final_relative_error'], '.2g')} / "
                    f"{_g(t['final_relative_error'], '.2g')} | "
                    + ", ".join(_g(g.get(k)) for k in ("alpha", "beta", "gamma", "kappa", "sigma")) + " |")
    return "\n".join(rows)


def grid_table() -> str:
    from jaxne.tune import TuneOptions

    r = json.loads((ROOT / "benchmarks" / "results.json").read_text()).get("tune_vs_grid")
    slack = TuneOptions().peak_slack  # the default limit's slack over the paper's peak
    if not r:
        return "(no tune_vs_grid entry in benchmarks/results.json yet: run python -m benchmarks.tune_vs_grid)"
    tg, gg = r["tuned_gains"] or {}, r["grid_best_gains"] or {}
    return "\n".join([
        f"On `{r['scenario']}` over {r['t1']:g} s, {r['heldout_samples']} held-out samples, peak limit "
        f"{r['peak_limit']:.4g} (the paper's gains' held-out peak + 0.1 %):", "",
        "| | held-out loss | peak control | sample-rollouts | wall time (s) "
        "| gains (alpha, beta, gamma, kappa, sigma) |",
        "|---|---|---|---|---|---|",
        f"| paper | {_g(r['paper_loss'])} | {_g(r['peak_limit'] / (1 + slack), '.4g')} | - | - "
        "| 3, 13, 3, 19, 1 |",
        f"| best of the 3^4 grid (selected on the held-out samples; {r['grid_feasible_points']} of 81 "
        f"within the limit, {r['grid_non_finite_points']} non-finite) | {_g(r['grid_best_loss'])} | "
        f"{_g(r['grid_best_peak_control'], '.4g')} | {r['grid_rollouts']} | {r['grid_wall_s']:.0f} | "
        + ", ".join(_g(gg.get(k)) for k in ("alpha", "beta", "gamma", "kappa")) + ", 1 |",
        f"| `jaxne tune` (defaults) | {_g(r['tuned_loss'])} | {_g(r['tuned_peak_control'], '.4g')} | "
        f"{r['tuned_rollouts']} | {r['tuned_wall_s']:.0f} | "
        + ", ".join(_g(tg.get(k)) for k in ("alpha", "beta", "gamma", "kappa", "sigma")) + " |", "",
        f"Tuned / grid best: {_g(r['ratio_tuned_to_grid'], '.3f')}x the loss."])


def sigma_table(t1: float = 60.0, sigmas=(1.0, 5.0, 20.0)) -> str:
    """Relative error at t1 on sparse-arms (seed 3, the ideal loop: no disturbance, nominal
    plants) for each sigma, the paper's other gains: what the consensus gain does."""
    sys.path.insert(0, str(ROOT / "examples"))
    import numpy as np
    from sparse_arms import build_problem

    import jaxne

    sc = build_problem(3)
    x_star = jaxne.solve_ne(sc.game).x
    rows = [f"| sigma | relative error at t = {t1:g} s | time to 1e-2 (s) | peak control |",
            "|---|---|---|---|"]
    for sg in sigmas:
        tr = sc.simulate(t1=t1, gains=jaxne.Gains(sigma=sg), x_star=x_star, progress=False)
        ts, e = np.asarray(tr.ts), np.asarray(tr.error_to(x_star))
        peak = float(np.linalg.norm(np.asarray(tr.controls()[0]), axis=-1).max())
        t2 = jaxne.metrics.time_to(ts, e, 1e-2)
        t2 = None if np.isnan(t2) else float(t2)
        rows.append(f"| {sg:g} | {e[-1]:.2g} | {_g(t2, '.0f')} | {peak:.4g} |")
    return "\n".join(rows)


def sensitivity_block() -> str:
    path = HERE / "sparse-arms-3" / "sensitivity.json"
    if not path.exists():
        return "(no docs/tuning/sparse-arms-3/sensitivity.json yet)"
    from jaxne.tune import TuneStudy

    s = json.loads(path.read_text())
    return (f"`jaxne tune examples/sparse-arms.toml --t1 {s['settings']['t1']:g} --sensitivity` "
            f"({s['settings']['samples']} held-out samples; d / d log p at the paper's gains):\n\n"
            + TuneStudy(sensitivity=s).table())


def alpha_table(t1: float = 30.0) -> str:
    sys.path.insert(0, str(ROOT))
    from benchmarks.alpha_limit import run as alpha_run

    rows = [f"| alpha, beta, gamma, kappa | at dt = 1e-3 over {t1:g} s | tracking part of the loss "
            "| peak control |",
            "|---|---|---|---|"]
    for r in alpha_run(t1):
        status = ("ok" if r["status"] == "ok" else
                  f"{r['status']} at t = {r['t_fault']:.2g} s (agents {r['agents']})")
        rows.append(f"| {', '.join(map(str, r['gains']))} | {status} | {_g(r['loss'], '.3g')} | "
                    f"{_g(r['peak_control'], '.3g')} |")
    return "\n".join(rows)


BLOCKS = {"tuning-sigma": sigma_table, "tuning-sensitivity": sensitivity_block,
          "tuning-arms": arms_table, "tuning-grid": grid_table, "tuning-alpha": alpha_table}


def write_readme(readme: pathlib.Path = README, only=None, blocks=None) -> None:
    """Each block between its ``<!-- NAME -->`` and ``<!-- /NAME -->`` markers."""
    text = readme.read_text()
    for name, make in (BLOCKS if blocks is None else blocks).items():
        if only and name not in only:
            continue
        start, end = f"<!-- {name} -->", f"<!-- /{name} -->"
        if start not in text:
            continue
        head, rest = text.split(start, 1)
        text = head + start + "\n\n" + make() + "\n\n" + rest[rest.index(end):]
    readme.write_text(text)


# ------------------------------------------------------------------ coupled-arms (issue 31)
COUPLED_DOC = HERE / "coupled-arms.md"
COUPLED_RUNS = (("coupled-arms-before", "before issue 31 (no global phase, steps up to lr)"),
                ("coupled-arms-gradient-only", "`--global-budget 0` (the gradient phase alone, "
                 "trust region on)"),
                ("coupled-arms", "`jaxne tune` defaults (global phase, trust region)"))


def _doc(name):
    path = HERE / name / "tuned_gains.json"
    if not path.exists():
        return None, None
    machine = HERE / name / "machine.json"
    return json.loads(path.read_text()), (json.loads(machine.read_text()) if machine.exists() else {})


def _verdicts(d) -> dict:
    """``{phase: {verdict: count}}`` of a run (from ``steps``; before issue 31, from ``history``)."""
    out = {}
    steps = d.get("steps")
    if steps is None:  # the tuner before issue 31 kept only history
        steps = [{"phase": "gradient", "verdict": ("accepted" if not h.get("rejected") else
                  "peak_over_limit" if "peak" in h["rejected"].split(";")[0] else
                  "non_finite" if h["rejected"].startswith("non-finite") else "loss_rose")}
                 for h in d["history"]]
    for s_ in steps:
        ph = out.setdefault(s_["phase"], {})
        ph[s_["verdict"]] = ph.get(s_["verdict"], 0) + 1
    return out


def coupled_runs_table() -> str:
    rows = ["| run | held-out loss | paper / tuned | peak control (limit) | wall time, load average "
            "| sample-rollouts (global phase) | proposals: verdicts | tuned gains (alpha, beta, "
            "gamma, kappa, sigma) |", "|---|---|---|---|---|---|---|---|"]
    for name, what in COUPLED_RUNS:
        d, m = _doc(name)
        if d is None:
            continue
        p, t = d["evaluation"]["paper"], d["evaluation"]["tuned"]
        ratio = p["heldout_loss"] / t["heldout_loss"] if t.get("heldout_loss") else None
        load = m.get("load_average_seen") or (
            f"{m['load_average_before'][0]:.1f} / {m['load_average_after'][0]:.1f}"
            if m.get("load_average_before") else "n/a")
        wall = f"{m['wall_s'] / 60:.0f} min, {load}" if m.get("wall_s") else "n/a"
        verdicts = "; ".join(f"{ph}: " + ", ".join(f"{v} {k}" for k, v in sorted(c.items()))
                             for ph, c in _verdicts(d).items())
        g = d["gains"] or {}
        used = d["rollouts_used"]
        rows.append(f"| {what} | {_g(t.get('heldout_loss'))} | "
                    f"{'n/a' if ratio is None else _g(ratio, '.1f') + 'x'} | "
                    f"{_g(t.get('peak_control'), '.4g')} ({d['peak_limit']:.4g}) | {wall} | "
                    f"{used['total']} ({used.get('global_phase', 0)}) | {verdicts} | "
                    + (", ".join(_g(g.get(k)) for k in ("alpha", "beta", "gamma", "kappa", "sigma"))
                       if g else "none within the limit") + " |")
    d, _ = _doc("coupled-arms")
    if d is not None:
        p = d["evaluation"]["paper"]
        rows.insert(2, f"| the paper's gains | {_g(p['heldout_loss'])} | 1x | "
                    f"{_g(p['peak_control'], '.4g')} ({d['peak_limit']:.4g}) | - | - | - | 3, 13, 3, 19, 1 |")
    return "\n".join(rows)


def before_steps_table() -> str:
    d, _ = _doc("coupled-arms-before")
    if d is None:
        return "(no docs/tuning/coupled-arms-before yet)"
    start = d["settings"]["candidates"][0]
    lim = d["settings"]["validation_peak_limits_per_sample"]
    rows = [f"The paper's gains on the validation samples: loss {start['validation_loss']:.3g}, "
            f"largest peak {start['validation_peak']:.4g}; the samples' limits "
            + ", ".join(f"{v:.4g}" for v in lim) + ".", "",
            "| step | proposed: validation loss | largest validation peak | projected | why rejected "
            "| next step length |", "|---|---|---|---|---|---|"]
    for h in d["history"]:
        why = (h.get("rejected") or "accepted").split(";")
        proj = h.get("projected")
        rows.append(f"| {h['step']} | {_g(h.get('validation_loss'))} | {_g(h.get('validation_peak'), '.4g')} "
                    f"| {'no' if not proj else 'predicted ' + format(proj['predicted'], '+.3f')} "
                    f"| {why[0]} | {why[-1].split('now ')[-1] if len(why) > 1 else ''} |")
    return "\n".join(rows)


def global_table() -> str:
    d, _ = _doc("coupled-arms")
    if d is None:
        return "(no docs/tuning/coupled-arms yet)"
    g0 = d["evaluation"]["paper"]["gains"]
    rows = ["| generation | gains / the paper's (alpha, beta, gamma, kappa, sigma) | validation loss "
            "| largest validation peak | verdict |", "|---|---|---|---|---|"]
    for s_ in d["steps"]:
        if s_["phase"] != "global":
            continue
        f = ", ".join(f"{s_['proposed'][k] / g0[k]:.3g}"
                      for k in ("alpha", "beta", "gamma", "kappa", "sigma"))
        rows.append(f"| {s_['generation']} | {f} | {_g(s_['validation_loss'])} | "
                    f"{_g(s_['validation_peak'], '.4g')} | {s_['verdict']} |")
    return "\n".join(rows)


def coupled_grid_table() -> str:
    r = json.loads((ROOT / "benchmarks" / "results.json").read_text()).get("tune_vs_grid_coupled_arms")
    if not r:
        return ("(no tune_vs_grid_coupled_arms entry in benchmarks/results.json yet: run "
                "python -m benchmarks.tune_vs_grid --problem coupled-arms)")
    tg, gg = r["tuned_gains"] or {}, r["grid_best_gains"] or {}
    factors = ", ".join(f"{f:.3g}" for f in r["grid_factors"])
    n = r["grid_points"]
    return "\n".join([
        f"On `{r['scenario']}` over {r['t1']:g} s, {r['heldout_samples']} held-out samples, peak limit "
        f"{r['peak_limit']:.4g} ({r['peak_limit_rule']}); the grid: {', '.join(r['grid_names'])} at "
        f"{factors} x the paper's ({n} points, gamma 3):", "",
        "| | held-out loss | peak control | sample-rollouts | wall time (s) "
        "| gains (alpha, beta, gamma, kappa, sigma) |",
        "|---|---|---|---|---|---|",
        f"| paper | {_g(r['paper_loss'])} | {_g(r['paper_peak_control'], '.4g')} | - | - | 3, 13, 3, 19, 1 |",
        f"| best of the grid (selected on the held-out samples; {r['grid_feasible_points']} of {n} "
        f"within the limit, {r['grid_non_finite_points']} non-finite) | {_g(r['grid_best_loss'])} | "
        f"{_g(r['grid_best_peak_control'], '.4g')} | {r['grid_rollouts']} | {r['grid_wall_s']:.0f} | "
        + ", ".join(_g(gg.get(k)) for k in ("alpha", "beta", "gamma", "kappa", "sigma")) + " |",
        f"| `jaxne tune` (defaults) | {_g(r['tuned_loss'])} | {_g(r['tuned_peak_control'], '.4g')} | "
        f"{r['tuned_rollouts']} | {r['tuned_wall_s']:.0f} | "
        + ", ".join(_g(tg.get(k)) for k in ("alpha", "beta", "gamma", "kappa", "sigma")) + " |", "",
        f"Tuned / grid best: {_g(r['ratio_tuned_to_grid'], '.3f')}x the loss; paper / tuned: "
        f"{_g(r['ratio_paper_to_tuned'], '.1f')}x."])


RECHECK = HERE / "recheck"


def checks_table() -> str:
    """usv-monotone and sparse-arms with the tuner of issue 31, beside their earlier results
    (docs/tuning/recheck/: ``usv-monotone.json``, and ``python docs/make_tuning.py recheck SEED``)."""
    rows = ["| problem | paper: held-out loss | before issue 31: tuned | now: tuned | now: the measure "
            "| global phase: candidates scored, moves | wall time (CPU), load average |",
            "|---|---|---|---|---|---|---|"]
    usv = RECHECK / "usv-monotone.json"
    if usv.exists():
        u = json.loads(usv.read_text())
        r = json.loads((ROOT / "benchmarks" / "results.json").read_text()).get("tune_vs_grid", {})
        g = u["global"] or {}
        rows.append(f"| usv-monotone (30 s, default limit) | {_g(u['paper'], '.5g')} | "
                    f"{_g(r.get('tuned_loss'), '.5g')} | {_g(u['tuned'], '.5g')} | tuned / grid best "
                    f"{_g(u['ratio_to_grid'], '.4f')}x (grid best {_g(u['grid_best'], '.5g')}) | "
                    f"{g.get('scored')}, {g.get('moves')} | {u['wall_s'] / 60:.0f} min "
                    f"({_g(u.get('cpu_s', 0) / 60, '.0f')} min), "
                    f"{u['load'][0][0]:.0f}-{u['load'][1][0]:.0f} |")
    runs = [(p, "") for p in sorted(RECHECK.glob("sparse-arms-*/tuned_gains.json"))] + [
        (p, ", its `sampling=` removed: the draws sized to the arm (issue 32)")
        for p in sorted((HERE / "default-draws").glob("sparse-arms-*/tuned_gains.json"))]
    for path, how in runs:
        d = json.loads(path.read_text())
        seed = path.parent.name.split("-")[-1]
        old = HERE / f"sparse-arms-{seed}" / "tuned_gains.json"
        # the earlier run drew the example's own samples: no "before" for the default draws
        before = (json.loads(old.read_text())["evaluation"]["tuned"]["heldout_loss"]
                  if old.exists() and not how else None)
        p, t = d["evaluation"]["paper"], d["evaluation"]["tuned"]
        m = json.loads((path.parent / "machine.json").read_text())
        g = d["settings"]["global_phase"] or {}
        rows.append(f"| sparse-arms seed {seed} (60 s, default limit{how}) | {_g(p['heldout_loss'])} | "
                    + (f"{_g(before)} ({_g(p['heldout_loss'] / before, '.2f')}x) | " if before else "- | ")
                    + f"{_g(t['heldout_loss'])} | paper / tuned "
                    f"{_g(p['heldout_loss'] / t['heldout_loss'] if t['heldout_loss'] else None, '.2f')}x, "
                    f"peak {_g(t['peak_control'] / p['peak_control'] if t['peak_control'] else None, '.3f')}"
                    "x "
                    f"the paper's | {g.get('scored')}, {g.get('moves')} | {m['wall_s'] / 60:.0f} min "
                    f"({_g(m.get('cpu_s', 0) / 60, '.0f')} min), {m['load_average_before'][0]:.0f}-"
                    f"{m['load_average_after'][0]:.0f} |")
    return "\n".join(rows)


COUPLED_BLOCKS = {"coupled-runs": coupled_runs_table, "coupled-before": before_steps_table,
                  "coupled-global": global_table, "coupled-grid": coupled_grid_table,
                  "coupled-checks": checks_table}


def write_coupled_doc(path: pathlib.Path = COUPLED_DOC) -> None:
    """The tables of docs/tuning/coupled-arms.md, from the saved runs."""
    write_readme(path, blocks=COUPLED_BLOCKS)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="?", choices=["run", "coupled", "recheck"])
    ap.add_argument("seed", nargs="?", type=int)
    ap.add_argument("--t1", type=float, default=60.0)
    ap.add_argument("--readme", action="store_true")
    ap.add_argument("--global-budget", type=int, default=None)
    ap.add_argument("--name", default="coupled-arms")
    ap.add_argument("--coupled-doc", action="store_true")
    ap.add_argument("--default-draws", action="store_true",
                    help="recheck: without the example's own sampling (the draws sized to the arm)")
    ap.add_argument("--only", nargs="*", default=None, help="blocks to rewrite (default all)")
    a = ap.parse_args()
    if a.what == "run":
        print(run(a.seed, a.t1))
    if a.what == "recheck":
        print(recheck(a.seed, a.t1, a.default_draws))
    if a.what == "coupled":
        print(run_coupled(a.t1, a.global_budget, a.name))
    if a.coupled_doc:
        write_coupled_doc()
    if a.readme:
        write_readme(only=a.only)
