"""A tiny problem for the tests' plumbing: 4 USVs in 2 coalitions of a random strongly monotone
game (box and coupling constraints, some active), the paper's gains and disturbance, exact sgn.
It compiles in a few seconds where the 12-USV scenario takes tens (`tiny.toml` loads it)."""

import numpy as np

import jaxne
from jaxne.disturbances import paper_disturbance
from jaxne.plants import USV3DOF
from jaxne.random_games import random_quadratic_game


def build() -> jaxne.Problem:
    """The tiny problem (see the module docstring)."""
    game = random_quadratic_game(3, 4, 3, 2, margin=1.0)
    pair = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    ring = jaxne.Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0)], directed=True)
    x0 = np.random.default_rng(0).normal(size=(4, 3))
    return jaxne.Problem(game, USV3DOF(), [pair, pair], ring, x0, disturbance=paper_disturbance(4),
                         loop=jaxne.LoopOptions(eta0="x0", estimates0="eta0"),
                         options=jaxne.SimulationOptions(save_every=0.1), name="tiny", t1=1.0)
