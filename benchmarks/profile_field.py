"""Where one evaluation of the 12-USV vector field spends its time, block by block.

Each equation block is timed inside one compiled loop on the state of ``usv-monotone`` (no
Python dispatch; the loop's own cost subtracted), next to the whole field, the same field
called once per Python call, the baseline's numpy right-hand side, and what XLA makes of one
evaluation (:func:`kernels`): its FLOP count and its kernels (fusions, matrix products, other
thunks) in the optimised HLO, once with the loop's arrays as constants (the field compiled on
its own, as before issue 29) and once as arguments (as ``simulate`` compiles it), and the same
for one Heun step (two evaluations and the update). The field is tiny (about 20 kFLOP), so its
time is mostly the fixed cost of each kernel, not arithmetic (issue 29: from 51 fusions and 4
matrix products, 44.5 kFLOP, to about 20 fusions and no matrix product).
``python -m benchmarks.profile_field`` prints the table.
"""

from __future__ import annotations

import re

import equinox as eqx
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
        frame = jax.vmap(lambda p, x: p.frame(x))(loop.plant, y.x)

        def agent(plant, x, xd, eta, theta, mu_hat, d_hat, dd, fr):
            u, dmu, ddh, e = adaptive_el_controller(plant, x, xd, eta, theta, theta, mu_hat, d_hat,
                                                    g.gamma, jnp.sign, 1.0, frame=fr)
            return plant.acceleration(x, xd, u, dd, frame=fr), dmu, ddh
        return jax.vmap(agent)(loop.plant, y.x, y.xdot, y.eta, y.theta, y.mu_hat, y.d_hat, d, frame)

    inputs = loop.tracker_inputs(y.s, eta=y.eta)
    blocks = {
        "whole vector field": (lambda t, y, g: loop(t, y, g), (t, y, g)),
        "EL controllers + plants (EL_controller, EL_Sys)": (controllers, (y,)),
        "cost gradients at the estimates (TrackGrad input)": (
            lambda y: loop.tracker_inputs(y.s, eta=y.eta), (y,)),
        "gradient tracking (TrackGrad)": (lambda y, gi: track_coalition_gradient(
            y.xi, y.zeta, gi, loop.coalition_sums, g.beta), (y, inputs)),
        "action estimation (EstAct)": (lambda S: estimate_actions(S, loop.global_sums, g.kappa), (S,)),
        "multipliers (LagMulti)": ((lambda y: (
            local_multiplier_flow(y.eta, y.theta, y.omega, loop.B, loop.b),
            coupling_multiplier_consensus(y.eta, y.lam, y.rho, loop.G, loop.g, loop.coalition_sums))),
            (y,)),
    }
    us = {k: 1e6 * in_loop(f, *a, iterations=iterations, repeats=repeats) for k, (f, a) in blocks.items()}
    us["whole vector field, one jitted call from Python"] = 1e6 * per_call(
        jax.jit(lambda t, y, g: loop(t, y, g)), t, y, g)
    hlo = kernels(loop, y, g)
    base, y0 = baseline(sc, "tanh")
    numpy_ms = 1e3 * per_call(lambda: base.rhs(0.5, y0))
    return {"microseconds": us, "flops_per_eval": hlo["field"]["flops"], "kernels": hlo,
            "numpy_rhs_ms": numpy_ms, "numpy_over_jaxne_per_eval": numpy_ms * 1e3 / us["whole vector field"]}


def _count(compiled) -> dict:
    """XLA's FLOP count and the kernels of a compiled program's entry computation (or, for a
    loop, of its body): fusions, matrix products (``dot``) and other thunks (copies, gathers,
    concatenations, reductions left unfused)."""
    text = compiled.as_text()
    body = re.search(r"while\([^)]*\), condition=%?[\w.\-]+, body=%?([\w.\-]+)", text)
    if body:
        start = text.index("\n%" + body.group(1) + " ")
        part = text[start:text.index("\n}\n", start)]
    else:
        part = text[text.index("ENTRY"):]
    ops = re.findall(r"= \S+ ([\w-]+)\(", part)
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    skip = {"parameter", "constant", "get-tuple-element", "bitcast", "tuple", "while"}
    return {"flops": float(cost.get("flops", float("nan"))), "fusions": ops.count("fusion"),
            "dots": ops.count("dot"),
            "other_kernels": sum(1 for o in ops if o not in skip | {"fusion", "dot"})}


def kernels(loop, y, gains, dt: float = 1e-3) -> dict:
    """:func:`_count` of one evaluation (``field``: the loop's arrays as constants, as the
    benchmarks have compiled it; ``field_as_argument``: as ``simulate`` compiles it) and of one
    Heun step of a ``fori_loop`` (``heun_step``, the loop as an argument; the FLOP count is of
    a single step compiled on its own)."""
    t = jnp.asarray(0.5)

    def heun(lp, y0, gg, steps):
        def step(i, z):
            k1 = lp(i * dt, z, gg)
            k2 = lp(i * dt + dt, jax.tree.map(lambda a, b: a + dt * b, z, k1), gg)
            return jax.tree.map(lambda a, b, c: a + 0.5 * dt * (b + c), z, k1, k2)
        return jax.lax.fori_loop(0, steps, step, y0) if steps else step(0, y0)

    const = jax.jit(lambda t, y, g: loop(t, y, g)).lower(t, y, gains).compile()
    arg = eqx.filter_jit(lambda lp, t, y, g: lp(t, y, g)).lower(loop, t, y, gains).compile().compiled
    looped = eqx.filter_jit(heun).lower(loop, y, gains, 2).compile().compiled
    single = eqx.filter_jit(heun).lower(loop, y, gains, 0).compile().compiled
    step = _count(looped) | {"flops": _count(single)["flops"]}
    return {"field": _count(const), "field_as_argument": _count(arg), "heun_step": step}


if __name__ == "__main__":
    res = profile()
    print("| block | us per call |\n|---|---|")
    for k, v in res["microseconds"].items():
        print(f"| {k} | {v:.1f} |")
    print(f"\nXLA FLOPs per evaluation: {res['flops_per_eval']:.3g}; numpy RHS {res['numpy_rhs_ms']:.2f} ms "
          f"({res['numpy_over_jaxne_per_eval']:.0f}x the field in a compiled loop)")
    for k, v in res["kernels"].items():
        print(f"{k}: {v['flops']:.0f} FLOPs, {v['fusions']} fusions, {v['dots']} matrix products, "
              f"{v['other_kernels']} other kernels")
