"""Fixed step against adaptive steps on the exact sgn and on its tanh boundary layer.

Why `jaxne.simulate` defaults to fixed-step Heun for the exact sgn: measured here (after
compilation) on
`usv-monotone` (12 USVs, the paper's gains and disturbance) over a short horizon, in one run.

    python -m benchmarks.sign_solvers [--t1 20] [--readme]

``--readme`` writes the table into README.md between its ``<!-- sign-solvers -->`` marks.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import jaxne
from jaxne.scenarios import load

from .readme import README, update_readme


def main(t1: float = 20.0):
    sc = load("usv-monotone")
    ne = jaxne.solve_ne(sc.game)
    rows = []
    cases = [("exact", "heun", 1e-3), ("exact", "tsit5", 1e-3), ("tanh", "tsit5", 1e-3),
             ("tanh", "heun", 1e-3)]
    ref = None
    for sign, solver, dt in cases:
        opts = jaxne.SimulationOptions(solver=solver, dt=dt, rtol=1e-6, atol=1e-8, save_every=t1 / 4,
                                       chunks=1, max_steps=400_000)
        # compile: the same options (save_every and max_steps are part of the program), a
        # short horizon (simulate runs every horizon on one compiled chunk)
        sc.simulate(t1=min(t1, 0.5), sign=sign, options=opts, progress=False)
        t = time.perf_counter()
        tr = sc.simulate(t1=t1, sign=sign, options=opts, x_star=ne.x, progress=False)
        wall = time.perf_counter() - t
        x = np.asarray(tr.x[-1])
        if ref is None:
            ref = x
        steps = int(round(t1 / dt)) if solver == "heun" else None
        rows.append((sign, solver, tr.status, steps, wall, float(np.abs(x - ref).max()),
                     float(np.asarray(tr.error_to(ne.x))[-1])))
    print(table(rows, t1, sc.epsilon))
    return rows


def table(rows, t1, epsilon) -> str:
    """The README's table of :func:`main`'s rows."""
    lines = [f"`usv-monotone`, {t1:g} s, tanh epsilon = {epsilon:g}, after compilation, "
             f"{time.strftime('%Y-%m-%d')}:", "",
             "| sign | solver | status | fixed steps | wall (s) | max \\|x - x(exact, Heun)\\| (m) "
             "| relative error to the NE |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        steps = f"{r[3]:,}" if r[3] else "adaptive"
        solver = {"heun": "Heun, dt = 1e-3", "tsit5": "Tsit5 + PID, rtol 1e-6"}[r[1]]
        lines.append(f"| {r[0]} | {solver} | {r[2]} | {steps} | {r[4]:.1f} | {r[5]:.3g} | {r[6]:.3g} |")
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--t1", type=float, default=20.0)
    ap.add_argument("--readme", action="store_true", help="write the table into README.md")
    a = ap.parse_args()
    rows = main(a.t1)
    if a.readme:
        update_readme(README, "\n" + table(rows, a.t1, load("usv-monotone").epsilon) + "\n",
                      mark="sign-solvers")
