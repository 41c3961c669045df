"""A user-written 2-coalition game: define costs and constraints, solve and certify the NE.

Run:  python examples/custom_game.py [--out DIR]
Three "red" robots guard home points while facing two "blue" robots that chase the red
centroid; everyone stays in the box [-1, 1]^2, and the red team's summed x-coordinate is
capped (a coupling constraint, like the paper's supply lines).
"""

import argparse
import json
import pathlib

import jax.numpy as jnp
import numpy as np

import jaxne

HOME = jnp.array([[-0.8, 0.6], [-0.8, 0.0], [-0.8, -0.6], [0.9, 0.5], [0.9, -0.5]])


def cost(x):
    """x: (5, 2) positions -> (5,) local costs J_ij."""
    red, blue = x[:3], x[3:]
    j_red = jnp.sum((red - HOME[:3]) ** 2, axis=1) + 0.3 * red @ blue.mean(axis=0)
    j_blue = jnp.sum((blue - red.mean(axis=0)) ** 2, axis=1) + 0.5 * jnp.sum((blue - HOME[3:]) ** 2, axis=1)
    return jnp.concatenate([j_red, j_blue])


def build_game():
    box_A = np.broadcast_to(np.vstack([np.eye(2), -np.eye(2)]), (5, 4, 2))   # B_ij x_ij <= b_ij
    box_b = np.ones((5, 4))
    G = np.zeros((5, 1, 2))
    G[:3, 0, 0] = 1.0                                                         # sum of red x ...
    g = np.zeros((5, 1))
    g[:3, 0] = -2.7 / 3                                                       # ... <= -2.7
    g[3:, 0] = 1.0                                                            # blue: 0 <= 2 (inactive)
    return jaxne.CoalitionGame([[0, 1, 2], [3, 4]], cost, box_A, box_b, G, g,
                               names=["red1", "red2", "red3", "blue1", "blue2"])


def main(out: pathlib.Path):
    game = build_game()
    ne = jaxne.solve_ne(game)
    print("NE positions:\n", np.round(ne.x, 4))
    print("coupling multipliers:", ne.coupling_multipliers.ravel())
    print(ne.certificate)
    red = jaxne.Graph.from_edges(3, [(0, 1), (1, 2)], directed=False)
    blue = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    ring = jaxne.Graph.from_edges(5, [(0, 1), (1, 2), (2, 3), (3, 4), (4, 0)], directed=True)
    bounds = jaxne.theory.gain_bounds(game, [red, blue], ring)
    print("Theorem 1 sufficient gains:", {k: bounds[k] for k in ("alpha", "beta", "gamma", "kappa")})
    out.mkdir(parents=True, exist_ok=True)
    summary = {"ne": ne.to_dict(), "gain_bounds": bounds,
               "assumptions": jaxne.assumptions.check_assumptions(game, ne.x, [red, blue], ring)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {out / 'summary.json'}")
    assert ne.certificate.ok(1e-8, 1e-7), "the NE failed its certificate"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/custom_game"))
    main(ap.parse_args().out)
