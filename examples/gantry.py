"""Four 2.5 kg gantry carriages in two coalitions: a plant that is not the ship, where Monte
Carlo's default draws are sized to it (what ``examples/gantry.toml``'s ``build`` names).

Each carriage moves on two rails, ``x = (x, y)`` in metres: ``E = m I``, no Coriolis term,
viscous rail friction ``D = c y``; the mass and the two friction coefficients are the unknown
``mu``. The game is ``jaxne.random_games.random_quadratic_game(3, 4, 2, 2, margin=1.0)`` (box
and coupling constraints). No ``sampling=`` is given: Monte Carlo and tuning draw disturbances
of the acceleration the USV defaults give the 23.8 kg ship (0.222 N sinusoids here, not 3 N)
and a parameter spread that keeps every drawn inertia above half the nominal (20 %).

Run:  jaxne run examples/gantry.toml --t1 20
      jaxne montecarlo examples/gantry.toml --samples 16 --t1 20
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
import numpy as np

import jaxne
from jaxne.plants import ELPlant
from jaxne.random_games import random_quadratic_game


class Gantry(ELPlant):
    """A carriage of mass ``m`` on two rails with viscous friction ``c_x``, ``c_y``."""

    coordinates: ClassVar[tuple] = ("x", "y")
    units: ClassVar[tuple] = ("m", "m")
    force_units: ClassVar[tuple] = ("N", "N")
    parameter_units: ClassVar[dict] = {"mass": "kg", "c_x": "kg s-1", "c_y": "kg s-1"}

    def __init__(self, mass=2.5, c_x=1.5, c_y=1.5):
        self.mu = {"mass": jnp.asarray(mass), "c_x": jnp.asarray(c_x), "c_y": jnp.asarray(c_y)}

    @property
    def dof(self):
        return 2

    def inertia(self, x, mu):
        return mu["mass"] * jnp.eye(2)

    def coriolis(self, x, xd, mu):
        return jnp.zeros((2, 2))

    def d_term(self, x, xd, y, mu):  # D(x, xd) y with y = xd: rail friction
        return jnp.array([mu["c_x"] * y[0], mu["c_y"] * y[1]])


def build_problem() -> jaxne.Problem:
    """Four carriages, two coalitions of two, a directed ring; auxiliary agents at the plants."""
    game = random_quadratic_game(3, 4, 2, 2, margin=1.0)
    pair = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    ring = jaxne.Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0)], directed=True)
    x0 = np.random.default_rng(0).normal(size=(4, 2))
    return jaxne.Problem(game, Gantry(), [pair, pair], ring, x0, name="gantry", t1=20.0,
                         loop=jaxne.LoopOptions(eta0="x0", estimates0="eta0"),
                         options=jaxne.SimulationOptions(save_every=0.1),
                         scene=jaxne.Scene(coalition_names=("A", "B")))

