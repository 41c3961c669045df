"""Per-sample cost of one batched Monte Carlo chunk against the same rollouts one at a time.

Both sides run the same compiled rollout (`jaxne.montecarlo._batch`), on the same samples,
in one process: the batch as one vmapped call of width B, the sequential side as B calls of
width 1. Compilation is excluded from both (each is called once before timing).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from jaxne.montecarlo import MCConfig, _batch, _build, _mesh
from jaxne.montecarlo import sample_batch as _inputs
from jaxne.oracle import solve_ne
from jaxne.scenarios import load


def batch_vs_sequential(samples: int = 256, t1: float = 2.0, scenario: str = "usv-monotone") -> dict:
    """Time ``samples`` rollouts as one batch and as ``samples`` single calls; return the ratio."""
    sc = load(scenario)
    cfg = MCConfig()
    x_star = solve_ne(sc.game).x
    loop, y0, xs = _build(sc, t1, cfg, x_star)
    ts = jnp.linspace(0.0, t1, max(2, int(round(t1 / sc.options.save_every)) + 1))
    key = jax.random.PRNGKey(0)
    dt = float(sc.options.dt)
    run = lambda d, m: jax.block_until_ready(_batch(loop, y0, xs, sc.gains, d, m, ts, t1, dt))
    d_all, m_all = _inputs(sc, key, range(samples), t1, cfg)
    devices = jax.local_devices()
    if len(devices) > 1 and samples % len(devices) == 0:  # the batch is sharded as in montecarlo
        d_all, m_all = jax.device_put((d_all, m_all),
                                      NamedSharding(_mesh(devices), PartitionSpec("samples")))
    singles = [_inputs(sc, key, [i], t1, cfg) for i in range(samples)]
    run(*singles[0])  # compile width 1
    run(d_all, m_all)  # compile width B
    t = time.perf_counter()
    batch = run(d_all, m_all)
    t_batch = time.perf_counter() - t
    t = time.perf_counter()
    seq = [run(*s) for s in singles]
    t_seq = time.perf_counter() - t
    diff = max(float(np.abs(np.asarray(batch["error"][i]) - np.asarray(seq[i]["error"][0])).max())
               for i in range(samples))
    return {"samples": samples, "t1": t1, "batch_s": t_batch, "sequential_s": t_seq,
            "per_sample_batch_s": t_batch / samples, "per_sample_sequential_s": t_seq / samples,
            "per_sample_ratio": t_seq / t_batch, "max_abs_difference": diff,
            "devices": len(jax.local_devices()), "backend": jax.default_backend()}


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=256)
    ap.add_argument("--t1", type=float, default=2.0)
    print(json.dumps(batch_vs_sequential(ap.parse_args().samples, ap.parse_args().t1), indent=2))
