"""The USV swarm confrontation through the Python API: what `jaxne run usv-monotone` does, step by step.

Run:  python examples/usv_confrontation.py [--scenario usv-monotone] [--t1 600] [--out DIR]
Loads the scenario (a jaxne.Problem from a TOML file shipped with the package), computes and
certifies the reference NE, checks Assumptions 1-4 and Theorem 1's sufficient gains with
numbers, simulates the paper's algorithm, and draws the battlefield (Fig. 3) and the distance
to the NE.
"""

import argparse
import pathlib

import numpy as np

import jaxne
from jaxne.figures import battlefield, error_plot
from jaxne.metrics import time_to


def main(name: str, t1: float, out: pathlib.Path):
    sc = jaxne.scenarios.load(name)  # a jaxne.Problem: game, plants, graphs, gains, x0, options
    print(f"{sc.name}: {sc.game.n} USVs in coalitions {sc.game.coalitions}")
    ne = jaxne.solve_ne(sc.game)  # raises NotMonotoneError on usv-paper (Assumption 1 fails)
    print(f"reference NE: relative KKT residual {ne.certificate.kkt_residual:.1e}, relative "
          f"exploitability {ne.certificate.relative_exploitability:.1e}")
    checks = jaxne.check_assumptions(sc.game, ne.x, sc.coalition_graphs, sc.global_graph)
    for key, value in checks.items():
        print(f"  {key}: holds = {value.get('holds')}")
    bounds = jaxne.gain_bounds(sc.game, sc.coalition_graphs, sc.global_graph)
    print("Theorem 1 asks for", {k: bounds[k] for k in ("alpha", "beta", "gamma", "kappa")},
          "; the paper uses", sc.gains.to_dict())
    traj = sc.simulate(t1=t1, x_star=ne.x)  # exact sgn, Heun, the scenario's options
    err = np.asarray(traj.error_to(ne.x))
    print(f"{traj.status}: relative error {err[-1]:.2e} at {traj.ts[-1]:g} s; below 1e-3 from "
          f"{float(time_to(traj.ts, err, 1e-3)):g} s; {traj.wall_time:.1f} s wall")
    out.mkdir(parents=True, exist_ok=True)
    battlefield(traj, sc.game, out / "battlefield.png", x_star=ne.x, scene=sc.scene,
                title=f"{sc.name}: USV trajectories")
    error_plot(traj.ts, err, out / "error.png", title=f"{sc.name}: distance to the NE",
               ylabel="||x(t) - x*|| / ||x(0) - x*||")
    print(f"wrote {out / 'battlefield.png'} and {out / 'error.png'}")
    return traj, err


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="usv-monotone")
    ap.add_argument("--t1", type=float, default=None, help="seconds (default: the scenario's)")
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/usv_confrontation"))
    args = ap.parse_args()
    main(args.scenario, args.t1, args.out)
