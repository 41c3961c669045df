"""The cost of a task engine: a Monte Carlo study on a Dask ``LocalCluster`` of 2 worker
processes (one CPU device each, one task per chunk) against the same study in this process on
2 CPU devices (the chunk's samples sharded over both), side by side in one run.

Both compute the same chunks (the results are checked identical). The first cluster run
includes each worker's set-up (rebuilding the problem, the reference NE, compiling the rollout);
the second, on the same warm workers, only the tasks, their files and the scheduler, which is
what the engine adds to a long study. ``python -m benchmarks.cluster`` prints the section.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import time

import numpy as np

from jaxne.montecarlo import montecarlo
from jaxne.scenarios import load


def _timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def engine_overhead(samples: int = 64, t1: float = 20.0, chunk: int = 8,
                    scenario: str = "usv-monotone") -> dict:
    """Wall time of ``samples`` rollouts over ``t1`` in ``chunk``-sample chunks: in process, then
    on a fresh and on a warm 2-worker ``LocalCluster``; the ratios cluster / in-process."""
    try:
        import distributed
    except ImportError:
        return {"note": "dask's distributed is not installed (pip install 'jaxne[cluster]')"}
    sc = load(scenario)
    args = dict(chunk=chunk, t1=t1, progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        t_in, ref = _timed(lambda: montecarlo(sc, samples, 0, out=f"{tmp}/in", **args))
        t_in2, _ = _timed(lambda: montecarlo(sc, samples, 0, out=f"{tmp}/in2", **args))
        flags = re.sub(r"--xla_force_host_platform_device_count=\d+", "", os.environ.get("XLA_FLAGS", ""))
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None, env={"XLA_FLAGS": flags.strip()}) as cl, \
                distributed.Client(cl) as client:
            t_cold, res = _timed(lambda: montecarlo(sc, samples, 0, out=f"{tmp}/cold", executor=client,
                                                    **args))
            t_warm, _ = _timed(lambda: montecarlo(sc, samples, 0, out=f"{tmp}/warm", executor=client,
                                                  **args))
    same = all(np.array_equal(getattr(ref, f), getattr(res, f), equal_nan=True)
               for f in ("error", "effort", "peak_u", "d_hat", "mu_error", "finite"))
    return {"scenario": scenario, "samples": samples, "t1": t1, "chunk": chunk,
            "in_process_devices": 2, "cluster_workers": 2, "identical": bool(same),
            "in_process_s": t_in, "in_process_compiled_s": t_in2, "cluster_cold_s": t_cold,
            "cluster_warm_s": t_warm, "cold_ratio": t_cold / t_in, "warm_ratio": t_warm / t_in2}


if __name__ == "__main__":
    from jaxne.runtime import use_all_cpu_cores

    use_all_cpu_cores(2)
    print(json.dumps(engine_overhead(), indent=2))
