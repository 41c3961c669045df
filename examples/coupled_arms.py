"""18 two-link arms playing a strongly coupled game: where the paper's gains are far too small
(what ``examples/coupled-arms.toml``'s ``build`` names).

The game is ``jaxne.random_games.random_quadratic_game(21, 18, 2, 3, margin=3.0,
coupling_strength=10.0)``: random strongly monotone quadratic costs (margin 3, the
pseudo-gradient's Lipschitz constant 12.3, 34.6 with the coupling rows), a box on every arm's
joint angles and one coupling row per coalition. Each coalition of 6 talks over a path graph,
the swarm over a directed ring. ``jaxne.equilibrium.gain_bounds`` asks alpha > 809, beta >
3.2e5, kappa > 8.8e4 (Theorem 1's sufficient bounds): the paper's alpha = 3, beta = 13, kappa
= 19 are 270x, 24,500x and 4,600x below them. In the loop they are too small by a few times,
not by thousands: alpha = 10 alone, or beta = kappa = 60, cuts the held-out loss about 30x at
the same peak control (docs/tuning/coupled-arms.md).

Run:  jaxne run examples/coupled-arms.toml --t1 60
      jaxne tune examples/coupled-arms.toml --t1 60 --peak-limit 18.2
"""

from __future__ import annotations

import numpy as np

import jaxne
from jaxne.montecarlo import MCConfig
from jaxne.plants import TwoLinkArm
from jaxne.random_games import random_quadratic_game

N_AGENTS, COALITIONS, MEMBERS = 18, 3, 6
#: How Monte Carlo and tuning draw this problem's samples: as ``examples/sparse_arms.py`` (arm
#: parameters within +-5 % of nominal, joint-torque disturbances of at most 0.13 N m), for the
#: same reason: the defaults describe the 23.8 kg ship, and on these arms they give nearly
#: singular plants on which no gain survives a minute at dt = 1e-3.
SAMPLING = MCConfig(mu_spread=0.05, amplitude=0.1, square_amplitude=0.02, noise_amplitude=0.01)


def build_problem(seed: int = 21, coupling_strength: float = 10.0) -> jaxne.Problem:
    """The 18-arm problem for generator seed ``seed`` (the TOML file uses 21 and 10.0)."""
    game = random_quadratic_game(seed, N_AGENTS, 2, COALITIONS, margin=3.0,
                                 coupling_strength=coupling_strength)
    path = jaxne.Graph.from_edges(MEMBERS, [(k, k + 1) for k in range(MEMBERS - 1)], directed=False)
    ring = jaxne.Graph.from_edges(N_AGENTS, [(k, (k + 1) % N_AGENTS) for k in range(N_AGENTS)],
                                  directed=True)
    # auxiliary agents start at the plants, estimates at zero, a correct parameter prior
    loop = jaxne.LoopOptions(eta0="x0", estimates0="zero", mu_hat0="plant")
    return jaxne.Problem(game, TwoLinkArm(), [path] * COALITIONS, ring, np.zeros((N_AGENTS, 2)),
                         loop=loop, name="coupled-arms", t1=60.0,
                         description="18 two-link arms, a strongly coupled game, 3 coalitions "
                                     "of 6 on path graphs, a ring",
                         scene=jaxne.Scene(coalition_names=("A", "B", "C")), sampling=SAMPLING)
