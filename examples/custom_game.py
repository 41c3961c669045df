"""A user-written 2-coalition game on two-link arms: costs, constraints, graphs, NE, simulation.

Run:  python examples/custom_game.py [--t1 60] [--out DIR]
  or: jaxne run examples/custom_game.toml   (also montecarlo, tune: build_problem is the hook)
Three "red" arms hold joint targets while two "blue" arms chase the red mean; every joint stays
in [-1, 1] rad, and red's summed first joint is capped (a coupling constraint, like the paper's
supply lines). The oracle's NE is certified, then the paper's algorithm drives TwoLinkArm plants
(gravity, unknown parameters) to it; the script writes summary.json and error.png.
"""

import argparse
import json
import pathlib

import jax.numpy as jnp
import numpy as np

import jaxne
from jaxne.figures import error_plot
from jaxne.plants import TwoLinkArm

HOME = jnp.array([[-0.8, 0.6], [-0.8, 0.0], [-0.8, -0.6], [0.9, 0.5], [0.9, -0.5]])


def cost(x):
    """x: (5, 2) joint angles -> (5,) local costs J_ij."""
    red, blue = x[:3], x[3:]
    j_red = jnp.sum((red - HOME[:3]) ** 2, axis=1) + 0.3 * red @ blue.mean(axis=0)
    j_blue = jnp.sum((blue - red.mean(axis=0)) ** 2, axis=1) + 0.5 * jnp.sum((blue - HOME[3:]) ** 2, axis=1)
    return jnp.concatenate([j_red, j_blue])


def build_game():
    """Box constraints on every joint, a coupling cap on red's summed first joint."""
    box_A = np.broadcast_to(np.vstack([np.eye(2), -np.eye(2)]), (5, 4, 2))   # B_ij x_ij <= b_ij
    G, g = np.zeros((5, 1, 2)), np.zeros((5, 1))
    G[:3, 0, 0], g[:3, 0], g[3:, 0] = 1.0, -2.7 / 3, 1.0  # red: sum of q1 <= -2.7; blue: inactive
    return jaxne.CoalitionGame([[0, 1, 2], [3, 4]], cost, box_A, np.ones((5, 4)), G, g,
                               names=["red1", "red2", "red3", "blue1", "blue2"])


def build_problem() -> jaxne.Problem:
    """The game on arms as a jaxne.Problem (what custom_game.toml's `build` names)."""
    red = jaxne.Graph.from_edges(3, [(0, 1), (1, 2)], directed=False)
    blue = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    ring = jaxne.Graph.from_edges(5, [(0, 1), (1, 2), (2, 3), (3, 4), (4, 0)], directed=True)
    # the paper's gains, exact sgn, Heun steps; a correct parameter prior (see the README)
    return jaxne.Problem(build_game(), TwoLinkArm(), [red, blue], ring, np.zeros((5, 2)),
                         loop=jaxne.LoopOptions(eta0="x0", estimates0="eta0", mu_hat0="plant"),
                         name="custom-game", t1=60.0, scene=jaxne.Scene(coalition_names=("red", "blue")))


def main(out: pathlib.Path, t1: float):
    problem = build_problem()
    game, graphs = problem.game, (problem.coalition_graphs, problem.global_graph)
    ne = jaxne.solve_ne(game)
    print("NE joint angles:\n", np.round(ne.x, 4), "\n", ne.certificate)
    assert ne.certificate.ok(1e-8, 1e-7), "the NE failed its certificate"
    bounds = jaxne.gain_bounds(game, *graphs)
    print("Theorem 1 sufficient gains:", {k: bounds[k] for k in ("alpha", "beta", "gamma", "kappa")})
    traj = problem.simulate(t1=t1, x_star=ne.x)
    err = np.asarray(traj.error_to(ne.x))
    print(f"{traj.status}: relative error {err[-1]:.2e} at t = {traj.ts[-1]:g} s ({traj.wall_time:.1f} s)")
    out.mkdir(parents=True, exist_ok=True)
    error_plot(traj.ts, err, out / "error.png", title="two-link arms: distance to the NE",
               ylabel="||x(t) - x*|| / ||x(0) - x*||")
    summary = {"ne": ne.to_dict(), "gain_bounds": bounds, "final_relative_error": float(err[-1]),
               "assumptions": jaxne.check_assumptions(game, ne.x, *graphs)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {out / 'summary.json'} and {out / 'error.png'}")
    return err


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/custom_game"))
    ap.add_argument("--t1", type=float, default=60.0, help="simulated seconds")
    args = ap.parse_args()
    main(args.out, args.t1)
