"""A new Euler-Lagrange plant in a few lines: write E, C and D; the regressor comes by autodiff.

Run:  python examples/custom_plant.py [--t1 30] [--out DIR]
A drone holding altitude moves in the horizontal plane with linear and quadratic air drag:
E = m I, C = 0, D = (c_lin + c_quad |xdot|) y. Its three parameters are unknown to the
adaptive controller (mu_hat starts at 0). The script checks Lemma 2(3) (the regressor times
mu reproduces E yhat + C ytilde + D) and drives four drones to a random game's certified NE.
"""

import argparse
import pathlib

import jax.numpy as jnp
import numpy as np

import jaxne
from jaxne.figures import error_plot
from jaxne.plants import ELPlant
from jaxne.random_games import random_quadratic_game


class PlanarDrone(ELPlant):
    """x = (p_x, p_y); unknown mu = mass, linear and quadratic drag."""

    def __init__(self, mass=1.2, c_lin=0.4, c_quad=0.1):
        self.mu = {"mass": jnp.asarray(mass), "c_lin": jnp.asarray(c_lin), "c_quad": jnp.asarray(c_quad)}

    @property
    def dof(self):
        return 2

    def inertia(self, x, mu):
        return mu["mass"] * jnp.eye(2)

    def coriolis(self, x, xd, mu):
        return jnp.zeros((2, 2))

    def d_term(self, x, xd, y, mu):  # enters (EL_Sys) as D(x, xd) y with y = xd
        return (mu["c_lin"] + mu["c_quad"] * jnp.abs(xd)) * y


def main(t1: float, out: pathlib.Path):
    drone = PlanarDrone()
    x, xd, yh, yt = (jnp.array(v) for v in ([1.0, 2.0], [0.5, -1.0], [0.1, 0.3], [-0.2, 0.4]))
    Ups, known = drone.regressor(x, xd, yh, yt)  # (2, 3) by jax.linearize, never by hand
    gap = jnp.abs(Ups @ drone.mu_vector() + known - drone.expression(x, xd, yh, yt, drone.mu_vector()))
    print(f"regressor {Ups.shape} over {drone.param_names}; Lemma 2(3) holds to {float(gap.max()):.1e}")
    game = random_quadratic_game(0, 4, 2, 2, margin=1.0)  # 2 coalitions of 2, boxes and coupling
    ne = jaxne.solve_ne(game)
    pair = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    ring = jaxne.Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0)], directed=True)
    x0 = np.asarray(ne.x) + 0.5
    traj = jaxne.simulate(game, drone, [pair, pair], ring, x0, t1, eta0="x0", estimates0="eta0",
                          x_star=ne.x, progress=False)
    err = np.asarray(traj.error_to(ne.x))
    mu_hat = np.asarray(traj.states.mu_hat[-1])
    print(f"{traj.status}: relative error {err[-1]:.2e} at {traj.ts[-1]:g} s; mu_hat of agent 0 "
          f"{np.round(mu_hat[0], 3)} (true {np.round(drone.mu_vector(), 3)}: not identified, not needed)")
    out.mkdir(parents=True, exist_ok=True)
    error_plot(traj.ts, err, out / "error.png", title="planar drones: distance to the NE",
               ylabel="||x(t) - x*|| / ||x(0) - x*||")
    print(f"wrote {out / 'error.png'}")
    return err


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t1", type=float, default=30.0)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/custom_plant"))
    args = ap.parse_args()
    main(args.t1, args.out)
