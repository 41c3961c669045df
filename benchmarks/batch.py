"""Per-sample cost of one batched Monte Carlo chunk against the same rollouts one at a time.

Both sides run the same compiled rollout (`jaxne.batch.Batch.rollout`), on the same samples,
in one process: the batch as one vmapped call of width B, the sequential side as B calls of
width 1. Compilation is excluded from both (each is called once before timing).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import AxisType, Mesh, NamedSharding, PartitionSpec

from jaxne import solve_ne
from jaxne.batch import Batch, MCConfig, sample_batch
from jaxne.scenarios import load


def setup(scenario: str, t1: float):
    """The problem, sampling bounds, Monte Carlo loop, initial state and a timed batch runner."""
    sc = load(scenario)
    cfg = MCConfig()
    batch = Batch.of(sc, t1, cfg, solve_ne(sc.game).x)  # saved on the problem's grid
    run = lambda d, m: jax.block_until_ready(batch.rollout(sc.gains, d, m))
    return sc, cfg, batch.loop, batch.y0, run


def sharded(inputs, width: int):
    """Shard a batch's inputs over the local devices, as montecarlo does, when they divide it."""
    devices = jax.local_devices()
    if len(devices) > 1 and width % len(devices) == 0:
        mesh = Mesh(np.array(devices), ("samples",), axis_types=(AxisType.Auto,))  # diffrax: Auto
        return jax.device_put(inputs, NamedSharding(mesh, PartitionSpec("samples")))
    return inputs


def batch_vs_sequential(samples: int = 256, t1: float = 2.0, scenario: str = "usv-monotone",
                        batch_repeats: int = 3) -> dict:
    """Time ``samples`` rollouts as one batch and as ``samples`` single calls; return the ratio.

    The sequential time is one pass over all ``samples`` calls (an average over many calls);
    the batch, one call, is timed ``batch_repeats`` times and its median used, so that one
    burst of load on a shared machine does not decide the ratio (all runs are reported).
    """
    sc, cfg, loop, y0, run = setup(scenario, t1)
    key = jax.random.PRNGKey(0)
    d_all, m_all = sharded(sample_batch(sc, key, range(samples), t1, cfg), samples)
    singles = [sample_batch(sc, key, [i], t1, cfg) for i in range(samples)]
    run(*singles[0])  # compile width 1
    run(d_all, m_all)  # compile width B
    t = time.perf_counter()
    seq = [run(*s) for s in singles]
    t_seq = time.perf_counter() - t
    runs = []
    for _ in range(batch_repeats):  # the sequential side averages over many calls already
        t = time.perf_counter()
        batch = run(d_all, m_all)
        runs.append(time.perf_counter() - t)
    t_batch = float(np.median(runs))
    diff = max(float(np.abs(np.asarray(batch["error"][i]) - np.asarray(seq[i]["error"][0])).max())
               for i in range(samples))
    return {"samples": samples, "t1": t1, "batch_s": t_batch, "batch_runs_s": runs, "sequential_s": t_seq,
            "per_sample_batch_s": t_batch / samples, "per_sample_sequential_s": t_seq / samples,
            "per_sample_ratio": t_seq / t_batch, "max_abs_difference": diff,
            "devices": len(jax.local_devices()), "backend": jax.default_backend()}


def batch_sweep(widths=(1, 4, 16, 64, 256, 1024), t1: float = 2.0, single_calls: int = 16,
                scenario: str = "usv-monotone") -> dict:
    """Samples per second at each batch width; ratios against width 1 (one rollout per call).

    Width 1 is timed over ``single_calls`` different samples; each wider batch once, after its
    compilation. ``per_sample_ratio[W]`` is the width-1 time per sample over width ``W``'s.
    """
    sc, cfg, loop, y0, run = setup(scenario, t1)
    key = jax.random.PRNGKey(1)
    dt = float(sc.options.dt)
    rows = []
    for w in widths:
        calls = single_calls if w == 1 else 1
        inputs = [sharded(sample_batch(sc, key, range(c * w, (c + 1) * w), t1, cfg), w)
                  for c in range(calls)]
        t = time.perf_counter()
        run(*inputs[0])
        compile_s = time.perf_counter() - t
        t = time.perf_counter()
        for i in inputs:
            run(*i)
        per_sample = (time.perf_counter() - t) / (calls * w)
        rows.append({"width": w, "per_sample_s": per_sample, "samples_per_s": 1.0 / per_sample,
                     "first_call_s": compile_s})
    base = rows[0]["per_sample_s"]
    cost = jax.jit(loop.__call__).lower(jnp.asarray(0.1), y0, sc.gains).compile().cost_analysis()
    flops = float((cost[0] if isinstance(cost, (list, tuple)) else cost).get("flops", float("nan")))
    evals = 2 * int(round(t1 / dt))  # Heun: two evaluations per step
    for r in rows:
        r["per_sample_ratio"] = base / r["per_sample_s"]
        r["flops_per_s"] = flops * evals / r["per_sample_s"]
    return {"t1": t1, "widths": list(widths), "rows": rows, "flops_per_eval": flops,
            "per_sample_ratio": {str(r["width"]): r["per_sample_ratio"] for r in rows}}


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=256)
    ap.add_argument("--t1", type=float, default=2.0)
    print(json.dumps(batch_vs_sequential(ap.parse_args().samples, ap.parse_args().t1), indent=2))
