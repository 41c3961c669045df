"""Scaling of the closed loop in the number of agents, and its distance from the machine's peak.

For each ``n`` in 12, 48, 192, 768: a random game whose costs each read 3 other agents
(:func:`jaxne.random_games.random_sparse_game`, 4 coalitions), random connected coalition
graphs (spanning tree plus n/8 edges each), a sparse strongly connected digraph (a cycle plus
n/2 arcs), USV plants, the paper's gains and disturbance. Measured, after compilation:

- time per vector-field evaluation, inside one compiled loop (no Python dispatch), and per
  jitted call from Python;
- time per simulated second (fixed-step Heun, dt = 1e-3, exact sgn, through ``jaxne.simulate``);
- memory of the compiled vector field (XLA's memory analysis: arguments + outputs + temporaries)
  and the state's size (the estimator alone holds ``n^2 r`` numbers);
- FLOPs per evaluation from XLA's cost analysis; achieved FLOP/s against a large float64
  matmul measured in the same run.

The exponent is the least-squares slope of log(time per evaluation) against log(n).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxne
from jaxne.disturbances import Sinusoids
from jaxne.dynamics import Gains
from jaxne.plants import USV3DOF
from jaxne.random_games import random_connected_graph, random_sparse_game, random_strong_digraph

from .timing import in_loop, timed


def matmul_peak(size: int = 2048, repeats: int = 5) -> float:
    """FLOP/s of a ``size x size`` float64 matmul in XLA (best of ``repeats``)."""
    a = jax.random.normal(jax.random.PRNGKey(0), (size, size))
    f = jax.jit(lambda x: x @ x)
    f(a).block_until_ready()
    best = min(timed(lambda: f(a).block_until_ready()) for _ in range(repeats))
    return 2.0 * size**3 / best


def problem(n: int, seed: int = 0):
    """The scaling problem with ``n`` agents: ``(game, coalition_graphs, global_graph, x0)``."""
    game = random_sparse_game(seed, n, 3, 4)
    cg = [random_connected_graph(len(m), max(1, len(m) // 8), seed + 1 + i)
          for i, m in enumerate(game.coalitions)]
    gg = random_strong_digraph(n, n // 2, seed + 7)
    x0 = np.random.default_rng(seed).uniform(-20, 20, (n, 3))
    return game, cg, gg, x0


def measure(n: int, sim_seconds: float, evals: int) -> dict:
    """Every number of one size (see the module docstring)."""
    game, cg, gg, x0 = problem(n)
    pr = jaxne.Problem(game, USV3DOF(), cg, gg, x0, disturbance=Sinusoids.paper(n),
                       loop=jaxne.LoopOptions(eta0="x0", estimates0="eta0"),
                       options=jaxne.SimulationOptions(solver="heun", dt=1e-3, save_every=sim_seconds,
                                                       chunks=1))
    loop, y = pr.build()
    gains = Gains()
    t = time.perf_counter()
    compiled = jax.jit(loop.__call__).lower(0.1, y, gains).compile()
    compile_s = time.perf_counter() - t
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    mem = compiled.memory_analysis()
    t0 = jnp.asarray(0.1)
    jax.block_until_ready(compiled(t0, y, gains))
    per_call = min(timed(lambda: jax.block_until_ready([compiled(t0, y, gains) for _ in range(evals)]))
                   for _ in range(3)) / evals
    per_eval = in_loop(lambda t, y, g: loop(t, y, g), t0, y, gains, iterations=evals, repeats=3)
    pr.simulate(t1=sim_seconds, gains=gains, progress=False)  # compile
    tr = pr.simulate(t1=sim_seconds, gains=gains, progress=False)
    state_numbers = sum(int(np.prod(a.shape)) for a in jax.tree.leaves(y))
    return {"n": n, "per_eval_s": per_eval, "per_python_call_s": per_call,
            "per_sim_second_s": tr.wall_time / sim_seconds,
            "simulated_s": sim_seconds, "status": tr.status, "compile_s": compile_s,
            "flops_per_eval": float(cost.get("flops", float("nan"))),
            "memory_bytes": int(mem.argument_size_in_bytes + mem.output_size_in_bytes
                                + mem.temp_size_in_bytes),
            "temp_bytes": int(mem.temp_size_in_bytes), "state_numbers": state_numbers,
            "estimator_numbers": n * n * 3}


def slope(xs, ys) -> float:
    """Least-squares slope of ``log ys`` against ``log xs``."""
    return float(np.polyfit(np.log(xs), np.log(ys), 1)[0])


def scaling(sizes=(12, 48, 192, 768), sim_seconds=None, evals=None) -> dict:
    """Run :func:`measure` for each size; fit the exponents; compare with the matmul peak."""
    peak = matmul_peak(512 if max(sizes) < 100 else 2048)
    rows = []
    for n in sizes:
        rows.append(measure(n, sim_seconds or (0.2 if n <= 192 else 0.05), evals or max(10, 20000 // n)))
    return summarise(rows, peak)


def summarise(rows: list[dict], peak: float) -> dict:
    """``rows`` of :func:`measure` with their FLOP/s and share of ``peak``, and the exponents
    (least-squares slopes in log n; with one row there is nothing to fit)."""
    ns = [r["n"] for r in rows]
    for r in rows:
        r["flops_per_s"] = r["flops_per_eval"] / r["per_eval_s"]
        r["fraction_of_peak"] = r["flops_per_s"] / peak
    fit = lambda key: slope(ns, [r[key] for r in rows]) if len(rows) > 1 else None  # noqa: E731
    return {"sizes": ns, "rows": rows, "exponent": fit("per_eval_s"),
            "exponent_per_sim_second": fit("per_sim_second_s"),
            "exponent_memory": fit("memory_bytes"), "exponent_flops": fit("flops_per_eval"),
            "matmul_peak_flops_per_s": peak}


def plot(result: dict, path) -> None:
    """Log-log plot of time per evaluation and per simulated second, with n and n^2 guides."""
    import matplotlib.pyplot as plt

    ns = np.array(result["sizes"], float)
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label in (("per_eval_s", "per vector-field evaluation"),
                       ("per_sim_second_s", "per simulated second (Heun, dt 1e-3)")):
        ax.loglog(ns, [r[key] for r in result["rows"]], "o-", label=label)
    base = result["rows"][0]["per_eval_s"]
    for p, style in ((1, ":"), (2, "--")):
        ax.loglog(ns, base * (ns / ns[0]) ** p, "k" + style, lw=0.8, label=f"n^{p}")
    ax.set(xlabel="agents n", ylabel="wall time (s)",
           title=f"closed-loop cost: slope {result['exponent']:.2f} per evaluation")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
