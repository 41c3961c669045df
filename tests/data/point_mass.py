"""Four point masses on a line (r = 1) in two coalitions of two, with no constraint at all
(p = 0): the smallest loop that compiles in seconds, for the hardening and fuzz tests.

A test copies this file beside its build file, which imports :func:`line_problem` from it, so
every test's build file is one call."""

import jax.numpy as jnp
import numpy as np

import jaxne


class PointMass(jaxne.plants.ELPlant):
    def __init__(self, m=1.0):
        self.mu = {"m": jnp.asarray(float(m))}

    @property
    def dof(self):
        return 1

    def inertia(self, x, mu):
        return mu["m"] * jnp.eye(1)

    def coriolis(self, x, xd, mu):
        return jnp.zeros((1, 1))

    def d_term(self, x, xd, y, mu):
        return jnp.zeros(1)


def line_problem(x0=((1.0,), (-0.5,), (0.3,), (0.8,)), *, name="line", t1=0.2, disturbance=None):
    """The four masses with costs ``x_i^2``, pairs within each coalition, a directed ring."""
    game = jaxne.CoalitionGame([[0, 1], [2, 3]], lambda x: jnp.sum(x ** 2, axis=1), action_dim=1)
    pair = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    ring = jaxne.Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0)], directed=True)
    return jaxne.Problem(game, PointMass(), [pair, pair], ring, np.asarray(x0, dtype=float),
                         disturbance=disturbance,
                         loop=jaxne.LoopOptions(eta0="x0", estimates0="eta0", mu_hat0="plant"),
                         options=jaxne.SimulationOptions(save_every=0.05), name=name, t1=t1)

