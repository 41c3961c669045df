"""Where one evaluation of the 12-USV vector field spends its time, block by block.

Each equation block is timed inside one compiled loop on the state of ``usv-monotone`` (no
Python dispatch; the loop's own cost subtracted), next to the whole field, the same field
called once per Python call, the baseline's numpy right-hand side, and XLA's
FLOP count: the field is tiny (tens of kFLOP), so its time is the fixed cost of many small
kernels, not arithmetic. ``python -m benchmarks.profile_field`` prints the table.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxne.dynamics import (
    adaptive_el_controller,
    coupling_multiplier_consensus,
    estimate_actions,
    local_multiplier_flow,
    track_coalition_gradient,
)
from jaxne.scenarios import load

from .timing import in_loop, per_call


def profile(scenario: str = "usv-monotone", iterations: int = 4000, repeats: int = 5) -> dict:
    """Microseconds per call of each block and of the whole field; the numpy RHS in ms."""
    from .usv12 import baseline

    sc = load(scenario)
    loop, y = sc.build()
    g = sc.gains
    t = jnp.asarray(0.5)
    S = y.estimates()

    def controllers(y):
        d = loop.disturbance(t)

        def agent(plant, x, xd, eta, theta, mu_hat, d_hat, dd):
            u, dmu, ddh, e = adaptive_el_controller(plant, x, xd, eta, theta, theta, mu_hat, d_hat,
                                                    g.gamma, jnp.sign, 1.0)
            return plant.acceleration(x, xd, u, dd), dmu, ddh
        return jax.vmap(agent)(loop.plant, y.x, y.xdot, y.eta, y.theta, y.mu_hat, y.d_hat, d)

    blocks = {
        "whole vector field": (lambda t, y, g: loop(t, y, g), (t, y, g)),
        "EL controllers + plants (EL_controller, EL_Sys)": (controllers, (y,)),
        "cost gradients at the estimates (TrackGrad input)": (lambda S: loop.tracker_inputs(S), (S,)),
        "gradient tracking (TrackGrad)": (lambda y, gi: track_coalition_gradient(
            y.xi, y.zeta, gi, loop.coalition_graph, g.beta), (y, loop.tracker_inputs(S))),
        "action estimation (EstAct)": (lambda S: estimate_actions(S, loop.global_graph, g.kappa), (S,)),
        "multipliers (LagMulti)": ((lambda y: (
            local_multiplier_flow(y.eta, y.theta, y.omega, loop.B, loop.b),
            coupling_multiplier_consensus(y.eta, y.lam, y.rho, loop.G, loop.g, loop.coalition_graph))),
            (y,)),
    }
    us = {k: 1e6 * in_loop(f, *a, iterations=iterations, repeats=repeats) for k, (f, a) in blocks.items()}
    us["whole vector field, one jitted call from Python"] = 1e6 * per_call(
        jax.jit(lambda t, y, g: loop(t, y, g)), t, y, g)
    compiled = jax.jit(lambda t, y, g: loop(t, y, g)).lower(t, y, g).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    base, y0 = baseline(sc, "tanh")
    numpy_ms = 1e3 * per_call(lambda: base.rhs(0.5, y0))
    return {"microseconds": us, "flops_per_eval": float(cost.get("flops", float("nan"))),
            "numpy_rhs_ms": numpy_ms, "numpy_over_jaxne_per_eval": numpy_ms * 1e3 / us["whole vector field"]}


if __name__ == "__main__":
    res = profile()
    print("| block | us per call |\n|---|---|")
    for k, v in res["microseconds"].items():
        print(f"| {k} | {v:.1f} |")
    print(f"\nXLA FLOPs per evaluation: {res['flops_per_eval']:.3g}; numpy RHS {res['numpy_rhs_ms']:.2f} ms "
          f"({res['numpy_over_jaxne_per_eval']:.0f}x the field in a compiled loop)")
