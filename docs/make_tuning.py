"""The README's tuning numbers: `jaxne tune` on sparse-arms (three generator seeds) and the
usv-monotone gradient-against-grid comparison, written as tables between markers.

Run from the repository root:
  python docs/make_tuning.py run SEED [--t1 60]   # jaxne tune's defaults on sparse-arms, seed SEED
                                                 # -> docs/tuning/sparse-arms-SEED/ (about 20 min)
  python -m benchmarks.tune_vs_grid              # usv-monotone: tune and the 3^4 grid (results.json)
  python docs/make_tuning.py --readme            # the tables, from those files, into README.md
"""

import argparse
import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
HERE = ROOT / "docs" / "tuning"


def run(seed: int, t1: float = 60.0) -> pathlib.Path:
    """`jaxne tune examples/sparse-arms.toml --t1 T` (otherwise its defaults) for generator seed."""
    sys.path.insert(0, str(ROOT / "examples"))
    from sparse_arms import build_problem

    from jaxne.io import provenance
    from jaxne.tune import TuneOptions, compute, table, write

    sc = build_problem(seed)
    out = HERE / f"sparse-arms-{seed}"
    argv = ["docs/make_tuning.py", "run", str(seed), "--t1", str(t1)]
    options = TuneOptions(steps=25, batch=4, t1=t1, learning_rate=0.1, heldout=4,
                          params="alpha,beta,gamma,kappa,sigma", peak_limit=None)
    study = compute(sc, options, key=0, progress=True)
    files = write(study, out, provenance=provenance(sc, argv=argv))
    print(table(study))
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
    from jaxne.tune import PEAK_SLACK

    r = json.loads((ROOT / "benchmarks" / "results.json").read_text()).get("tune_vs_grid")
    if not r:
        return "(no tune_vs_grid entry in benchmarks/results.json yet: run python -m benchmarks.tune_vs_grid)"
    tg, gg = r["tuned_gains"] or {}, r["grid_best_gains"] or {}
    return "\n".join([
        f"On `{r['scenario']}` over {r['t1']:g} s, {r['heldout_samples']} held-out samples, peak limit "
        f"{r['peak_limit']:.4g} (the paper's gains' held-out peak + 0.1 %):", "",
        "| | held-out loss | peak control | sample-rollouts | wall time (s) "
        "| gains (alpha, beta, gamma, kappa, sigma) |",
        "|---|---|---|---|---|---|",
        f"| paper | {_g(r['paper_loss'])} | {_g(r['peak_limit'] / (1 + PEAK_SLACK), '.4g')} | - | - "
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
    from jaxne.tune import TuneStudy, table

    s = json.loads(path.read_text())
    return (f"`jaxne tune examples/sparse-arms.toml --t1 {s['settings']['t1']:g} --sensitivity` "
            f"({s['settings']['samples']} held-out samples; d / d log p at the paper's gains):\n\n"
            + table(TuneStudy(sensitivity=s)))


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


def write_readme(readme: pathlib.Path = README, only=None) -> None:
    """Each block between its ``<!-- NAME -->`` and ``<!-- /NAME -->`` markers."""
    text = readme.read_text()
    for name, make in BLOCKS.items():
        if only and name not in only:
            continue
        start, end = f"<!-- {name} -->", f"<!-- /{name} -->"
        if start not in text:
            continue
        head, rest = text.split(start, 1)
        text = head + start + "\n\n" + make() + "\n\n" + rest[rest.index(end):]
    readme.write_text(text)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="?", choices=["run"])
    ap.add_argument("seed", nargs="?", type=int)
    ap.add_argument("--t1", type=float, default=60.0)
    ap.add_argument("--readme", action="store_true")
    ap.add_argument("--only", nargs="*", default=None, help="blocks to rewrite (default all)")
    a = ap.parse_args()
    if a.what == "run":
        print(run(a.seed, a.t1))
    if a.readme:
        write_readme(only=a.only)
