"""The oracle against NashOpt: ``jaxne.solve_ne`` (certificate included) on the same games.

``python -m benchmarks.oracle [--sizes 60 120] [--repeats 3] [--readme]`` builds random
strongly monotone quadratic games (:func:`jaxne.random_games.random_quadratic_game`: ``r = 3``,
4 coalitions, boxes on every coordinate and 2 coupling rows per coalition, some of each
active), hands NashOpt the same game as matrices (``GNEP_LQ``: each coalition one player with
its mean cost, boxes as bounds, the coupling rows as constraints; a variational equilibrium
is the NE here because no row is shared between players) and times, as the median of
``repeats`` runs:

- ``solve_ne`` on a fresh copy of the game each run (its quadratic test, Slater LPs, KKT QP,
  polishing and certificate all included; compiled JAX code is reused across copies, as it is
  for a user who solves many games of one shape);
- every NashOpt ``GNEP_LQ`` method that applies (``dr_daqp``, ``lemke``, ``lemke_dual``,
  ``op_extrap``, ``qp_gnep``; its default MILP method, ``highs``, did not finish the 60-agent
  game in 8 minutes), construction included. NashOpt returns no certificate.

A method counts when its answer agrees with jaxne's to 1e-6 (max abs difference over
``max(1, |x|)``); ``speedup_vs_nashopt_<n>`` is NashOpt's **fastest** such method over jaxne
(the best baseline, not its slowest). One extra, instrumented ``solve_ne`` run records where
the time goes (exclusive seconds per part, :func:`time_split`). Writes ``oracle`` into
``benchmarks/results.json`` (other sections kept); ``--readme`` writes the table into
README.md between its ``<!-- oracle -->`` marks. NashOpt is a benchmark-only dependency
(``pip install -e '.[bench]'``); without it only jaxne is timed.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
import json
import os
import pathlib
import platform
import statistics
import time

import equinox as eqx
import jax
import numpy as np

import jaxne
from jaxne.random_games import random_quadratic_game

from .readme import README, update_readme

HERE = pathlib.Path(__file__).resolve().parent
METHODS = ("dr_daqp", "lemke", "lemke_dual", "op_extrap", "qp_gnep")
AGREE = 1e-6
GOAL = 10.0  # issue 18's target: solve_ne and certificate 10x NashOpt's fastest method


def game_for(n: int, seed: int = 0):
    """The benchmark's game with ``n`` agents (a new object each call: no cached verdicts),
    its arrays on the device before it is returned (the transfer of the 120-agent game's 124 MB
    of cost matrices returns before the copy ends; NashOpt's matrices are ready too)."""
    game = random_quadratic_game(seed, n, 3, 4, p=2)
    jax.block_until_ready(eqx.filter(game, eqx.is_array))
    return game


def nashopt_data(game) -> dict:
    """The game as NashOpt's ``GNEP_LQ`` data: one player per coalition, cost the mean of its
    members' quadratics, boxes as ``lb``/``ub``, the coupling rows as ``A x <= b``."""
    P, p = np.asarray(game.cost.P), np.asarray(game.cost.p)
    r = game.r
    dim = [len(m) * r for m in game.coalitions]
    Q = [P[list(m)].mean(axis=0) for m in game.coalitions]
    c = [p[list(m)].mean(axis=0) for m in game.coalitions]
    b = np.asarray(game.local_b)  # local_A is [I; -I] per agent
    sc = game.stacked_constraints()
    return dict(dim=dim, Q=Q, c=c, lb=-b[:, r:].reshape(-1), ub=b[:, :r].reshape(-1),
                A=sc.A[sc.n_local:], b=sc.c[sc.n_local:])


def nashopt_solve(data: dict, method: str) -> np.ndarray:
    """NashOpt's equilibrium by ``method`` (its prints silenced)."""
    from nashopt import GNEP_LQ

    with contextlib.redirect_stdout(io.StringIO()):
        g = GNEP_LQ(data["dim"], data["Q"], data["c"], lb=data["lb"], ub=data["ub"], A=data["A"],
                    b=data["b"], variational=True, solver=method)
        return np.asarray(g.solve().x, dtype=float)


class _Split:
    """Exclusive wall time per labelled function (a caller's time excludes its labelled callees)."""

    def __init__(self):
        self.seconds, self.calls, self.stack = {}, {}, []

    def wrap(self, owner, name, label):
        real = getattr(owner, name)

        @functools.wraps(real)
        def timed(*args, **kwargs):
            self.stack.append(0.0)
            t = time.perf_counter()
            try:
                return real(*args, **kwargs)
            finally:
                total = time.perf_counter() - t
                inner = self.stack.pop()
                self.seconds[label] = self.seconds.get(label, 0.0) + total - inner
                self.calls[label] = self.calls.get(label, 0) + 1
                if self.stack:
                    self.stack[-1] += total
        return real, timed


def time_split(game) -> dict:
    """One ``solve_ne(game)`` with each part timed: ``{"total_s", "parts": {label: {"s",
    "calls"}}}``; the parts add up to the total (``solve_ne (rest)`` is what no label covers)."""
    import cvxpy as cp
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL

    from jaxne import _game as game_mod
    from jaxne import _memo as memo
    from jaxne import _quadratic as quadratic
    from jaxne.equilibrium import _certificate as certificate
    from jaxne.equilibrium import _oracle as oracle
    from jaxne.equilibrium import _qp as qp

    sp = _Split()
    targets = [
        (oracle, "solve_ne", "solve_ne (rest)"),
        (oracle, "slater_margins", "Slater LPs (clarabel's own interface)"),
        (game_mod.CoalitionGame, "is_quadratic", "quadratic test (python)"),
        (game_mod.CoalitionGame, "pseudo_gradient_jacobian", "JAX: dF/dx (Jacobians)"),
        (memo, "content_key", "content key (hashing the game's arrays)"),
        (game_mod.CoalitionGame, "pseudo_gradient", "JAX: F"),
        (game_mod.CoalitionGame, "coalition_costs", "JAX: costs"),
        (quadratic, "model_of_form", "declared quadratic model (numpy)"),
        (quadratic, "check_declaration", "declaration checked against J"),
        (qp, "active_set_vi", "active-set solves (numpy: KKT point, best responses, projection)"),
        (oracle, "affine_vi_kkt", "KKT QP (python, numpy)"),
        (qp, "polish", "polishing (active-set least squares)"),
        (qp, "psd_part", "PSD parts (eigh)"),
        (cp.Problem, "solve", "cvxpy canonicalisation"),
        (CLARABEL, "solve_via_data", "clarabel"),
        (oracle, "certify", "certificate (numpy: eig, norms, scales)"),
        (certificate, "Projector", "certificate: projection set-up"),
        (certificate, "box_qp_min", "certificate: best-response QPs (python)"),
    ]
    saved = []
    try:
        for owner, name, label in targets:
            real, timed = sp.wrap(owner, name, label)
            saved.append((owner, name, real))
            setattr(owner, name, timed)
        t = time.perf_counter()
        oracle.solve_ne(game)
        total = time.perf_counter() - t
    finally:
        for owner, name, real in reversed(saved):
            setattr(owner, name, real)
    parts = {k: {"s": sp.seconds[k], "calls": sp.calls[k]}
             for k in sorted(sp.seconds, key=lambda k: -sp.seconds[k])}
    return {"total_s": total, "parts": parts}


def measure(n: int, repeats: int = 3) -> dict:
    """jaxne and every NashOpt method on the ``n``-agent game (module docstring)."""
    game_for(n)  # build once: the first build pays numpy's allocations
    jaxne.solve_ne(game_for(n))  # compile (JAX); the timed runs below reuse it
    times, res = [], None
    for _ in range(repeats):
        g = game_for(n)
        t = time.perf_counter()
        res = jaxne.solve_ne(g)
        times.append(time.perf_counter() - t)
    x = res.x.reshape(-1)
    cert = res.certificate
    row = {"n": n, "variables": int(x.size), "jaxne_s": statistics.median(times),
           "jaxne_runs_s": times, "kkt_residual": cert.kkt_residual,
           "relative_exploitability": cert.relative_exploitability, "scope": cert.scope,
           "split": time_split(game_for(n)), "nashopt": {}}
    try:
        import nashopt
    except ImportError:
        row["nashopt_version"] = None
        return row
    row["nashopt_version"] = getattr(nashopt, "__version__", None) or _dist_version("nashopt")
    data = nashopt_data(game_for(n))
    scale = max(1.0, float(np.abs(x).max()))
    for method in METHODS:
        try:
            nashopt_solve(data, method)  # first call: imports, jit of its helpers
            ts, xs = [], None
            for _ in range(repeats):
                t = time.perf_counter()
                xs = nashopt_solve(data, method)
                ts.append(time.perf_counter() - t)
        except Exception as exc:  # noqa: BLE001 - a method that fails is reported, not fatal
            row["nashopt"][method] = {"error": f"{type(exc).__name__}: {exc}"[:300]}
            continue
        diff = float(np.abs(xs - x).max()) / scale
        med = statistics.median(ts)
        row["nashopt"][method] = {"s": med, "runs_s": ts, "max_rel_difference": diff,
                                  "agrees": diff <= AGREE, "speedup": med / row["jaxne_s"]}
    ok = {m: v for m, v in row["nashopt"].items() if v.get("agrees")}
    if ok:
        best = min(ok, key=lambda m: ok[m]["s"])
        row["nashopt_fastest"] = best
        row["nashopt_fastest_s"] = ok[best]["s"]
        row["speedup_vs_nashopt"] = ok[best]["s"] / row["jaxne_s"]
        row["max_rel_difference"] = max(v["max_rel_difference"] for v in ok.values())
    return row


def run(sizes=(60, 120), repeats: int = 3) -> dict:
    """:func:`measure` at each size, with the headline keys ``speedup_vs_nashopt_<n>``."""
    rows = [measure(n, repeats) for n in sizes]
    out = {"sizes": list(sizes), "repeats": repeats, "rows": rows, "agreement_tol": AGREE,
           "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
           "date": time.strftime("%Y-%m-%d")}
    for r in rows:
        if "speedup_vs_nashopt" in r:
            out[f"speedup_vs_nashopt_{r['n']}"] = r["speedup_vs_nashopt"]
            out[f"max_rel_difference_{r['n']}"] = r["max_rel_difference"]
        out[f"jaxne_s_{r['n']}"] = r["jaxne_s"]
    return out


def table(res: dict) -> str:
    """The README table of :func:`run`'s result."""
    lines = [f"Measured on {res['date']}, {res['machine']['cpus']} cores, median of "
             f"{res['repeats']} runs; jaxne's time is `solve_ne` with its certificate, NashOpt's "
             f"a solve without one (NashOpt {res['rows'][0].get('nashopt_version')}):", "",
             "| agents (variables) | jaxne `solve_ne` | NashOpt methods (agreement) | jaxne against "
             "NashOpt's fastest | largest parts of jaxne's time |", "|---|---|---|---|---|"]
    for r in res["rows"]:
        meth = ", ".join(f"{m} {v['s']:.3f} s ({v['max_rel_difference']:.0e})" if "s" in v else
                         f"{m} failed" for m, v in r["nashopt"].items()) or "NashOpt not installed"
        sp = "; ".join(f"{k} {v['s']:.2f} s" for k, v in list(r["split"]["parts"].items())[:4])
        speed = (f"{r['speedup_vs_nashopt']:.2g}x ({r['nashopt_fastest']})"
                 if "speedup_vs_nashopt" in r else "n/a")
        lines.append(f"| {r['n']} ({r['variables']}) | {r['jaxne_s']:.3f} s | {meth} | {speed} | "
                     f"{sp} (of {r['split']['total_s']:.2f} s) |")
    got = [f"{r['speedup_vs_nashopt']:.2g}x at {r['n']} agents" for r in res["rows"]
           if "speedup_vs_nashopt" in r]
    if got:
        met = all(r.get("speedup_vs_nashopt", 0) >= GOAL for r in res["rows"])
        lines += ["", f"Goal: `solve_ne` with its certificate at least {GOAL:g}x faster than "
                  f"NashOpt's fastest method: {'met' if met else 'not met'} ({', '.join(got)})."]
    return "\n".join(lines)


def _dist_version(name: str):
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[60, 120])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(HERE / "results.json"))
    ap.add_argument("--readme", action="store_true", help="write the table into README.md")
    a = ap.parse_args(argv)
    res = run(tuple(a.sizes), a.repeats)
    path = pathlib.Path(a.out)
    results = json.loads(path.read_text()) if path.exists() else {}
    results["oracle"] = res
    from jaxne.io import atomic_write_json

    atomic_write_json(path, results)
    text = table(res)
    if a.readme:
        update_readme(README, text, mark="oracle")
    print(text)
    return res


if __name__ == "__main__":
    main()
