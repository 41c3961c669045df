"""24 two-link arms in 3 coalitions of 8 on path graphs: where the coupling multipliers'
consensus sets the pace (what ``examples/sparse-arms.toml``'s ``build`` names).

The game is ``jaxne.random_games.random_quadratic_game(seed, 24, 2, 3, margin=0.5)``: random
strongly monotone quadratic costs, a box on every arm's joint angles and one coupling row per
coalition. Each coalition talks over a path graph (agent k with k + 1), the swarm over a
directed ring. With a path of 8 the coalition Laplacian's smallest non-zero eigenvalue is
``2 - 2 cos(pi / 8) = 0.152``: the consensus of (LagMulti) on the coupling multipliers is
slow, and no gain of the paper acts on it; the consensus gain ``sigma`` (jaxne's extension,
README "Tuning the gains") does.

Run:  jaxne run examples/sparse-arms.toml --t1 60
      jaxne tune examples/sparse-arms.toml --t1 60
"""

from __future__ import annotations

import numpy as np

import jaxne
from jaxne.montecarlo import MCConfig
from jaxne.plants import TwoLinkArm
from jaxne.random_games import random_quadratic_game

N_AGENTS, COALITIONS, MEMBERS = 24, 3, 8
#: How Monte Carlo and tuning draw this problem's samples: each arm's five parameters within
#: +-5 % of the nominal arm's, and joint-torque disturbances of at most 0.13 N m (2 % of the
#: gravity torque p4): this problem is about the multipliers' consensus, not disturbance
#: rejection. The defaults are for the 23.8 kg ship: +-20 %, drawn independently per
#: parameter, gives nearly singular arms (``min det E = p1 p2 - p2^2 - p3^2`` down to 0.0008
#: against 0.0069 nominal) on which the paper's gains blow up within a second at dt = 1e-3;
#: 3.7 N m makes every held-out sample non-finite before 60 s, and 0.65 N m leaves a tracking
#: error of 6-9 % at 60 s whatever the consensus does.
SAMPLING = MCConfig(mu_spread=0.05, amplitude=0.1, square_amplitude=0.02, noise_amplitude=0.01)


def build_problem(seed: int = 3) -> jaxne.Problem:
    """The 24-arm problem for generator seed ``seed`` (the TOML file uses seed 3)."""
    game = random_quadratic_game(seed, N_AGENTS, 2, COALITIONS, margin=0.5)
    path = jaxne.Graph.from_edges(MEMBERS, [(k, k + 1) for k in range(MEMBERS - 1)], directed=False)
    ring = jaxne.Graph.from_edges(N_AGENTS, [(k, (k + 1) % N_AGENTS) for k in range(N_AGENTS)],
                                  directed=True)
    # auxiliary agents start at the plants, estimates at zero, a correct parameter prior
    loop = jaxne.LoopOptions(eta0="x0", estimates0="zero", mu_hat0="plant")
    return jaxne.Problem(game, TwoLinkArm(), [path] * COALITIONS, ring, np.zeros((N_AGENTS, 2)),
                         loop=loop, name="sparse-arms", t1=60.0,
                         description="24 two-link arms, 3 coalitions of 8 on path graphs, a ring",
                         scene=jaxne.Scene(coalition_names=("A", "B", "C")), sampling=SAMPLING)
