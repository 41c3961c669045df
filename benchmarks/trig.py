"""float64 sine and cosine: ``jnp.sin`` / ``jnp.cos`` against :mod:`jaxne.trig`, side by side.

XLA:CPU evaluates float64 ``sin`` element by element; ``jaxne.trig`` is a polynomial XLA
vectorises. Both are timed on the same million arguments in ``[-30, 30]`` (the range of the
Monte Carlo disturbances' ``w t + phi`` over 20 s), compiled, best of ``repeats``; the largest
difference to ``jnp`` is reported next to the times. :func:`batch_effect` measures what that
does to a Monte Carlo batch and to single rollouts: the same runs with the plant's and the
disturbances' ``jaxne.trig`` swapped for ``jnp.sin`` / ``jnp.cos``, side by side in one process.
``python -m benchmarks.trig [--batch]`` prints them.
"""

from __future__ import annotations

import contextlib
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxne  # noqa: F401  (float64)
from jaxne import trig

from .timing import timed


def _best(fn, x, repeats):
    jax.block_until_ready(fn(x))  # compile
    return min(timed(lambda: jax.block_until_ready(fn(x))) for _ in range(repeats))


def compare(size: int = 1_000_000, repeats: int = 10) -> dict:
    """Nanoseconds per element of each, their ratio, and the largest difference."""
    x = jax.random.uniform(jax.random.PRNGKey(0), (size,), minval=-30.0, maxval=30.0)
    pairs = {"sin": (jnp.sin, trig.sin), "cos": (jnp.cos, trig.cos),
             "sin and cos": (lambda v: (jnp.sin(v), jnp.cos(v)), trig.sincos)}
    out = {"size": size}
    for name, (ref, ours) in pairs.items():
        ref_j, ours_j = jax.jit(ref), jax.jit(ours)
        t_ref, t_ours = _best(ref_j, x, repeats), _best(ours_j, x, repeats)
        diff = max(float(np.abs(np.asarray(a) - np.asarray(b)).max())
                   for a, b in zip(jax.tree.leaves(ref_j(x)), jax.tree.leaves(ours_j(x))))
        out[name] = {"jnp_ns": 1e9 * t_ref / size, "jaxne_ns": 1e9 * t_ours / size,
                     "speedup": t_ref / t_ours, "max_abs_difference": diff}
    return out


@contextlib.contextmanager
def _jnp_trig():
    """The A/B baseline: the USV plant and the disturbances on ``jnp.sin`` / ``jnp.cos``."""
    import jaxne.disturbances as dist
    import jaxne.plants.usv as usv

    saved = usv.sincos, dist.sin
    usv.sincos, dist.sin = (lambda x: (jnp.sin(x), jnp.cos(x))), jnp.sin
    try:
        yield
    finally:
        usv.sincos, dist.sin = saved


def batch_effect(samples: int = 256, t1: float = 2.0, singles: int = 8,
                 reference: dict | None = None) -> dict:
    """Per-sample time of a ``samples``-wide batch and of ``singles`` single rollouts (the
    benchmark's ``usv-monotone`` rollouts, :mod:`benchmarks.batch`), with ``jnp`` trig and with
    ``jaxne.trig``; compilation excluded, caches cleared between the two. ``reference``: the
    ``jaxne.trig`` side already measured in this process (``batch_vs_sequential``'s result),
    so only the ``jnp`` side is run."""
    from jaxne.batch import sample_batch

    from .batch import setup, sharded

    out = {"samples": samples, "t1": t1, "singles": singles}
    sides = [("jnp", _jnp_trig)] + ([] if reference else [("jaxne_trig", contextlib.nullcontext)])
    if reference:
        out["jaxne_trig"] = {"per_sample_batch_s": reference["per_sample_batch_s"],
                             "per_sample_single_s": reference["per_sample_sequential_s"],
                             "per_sample_ratio": reference["per_sample_ratio"]}
    for name, ctx in sides:
        with ctx():
            jax.clear_caches()
            sc, cfg, _, _, run = setup("usv-monotone", t1)
            key = jax.random.PRNGKey(0)
            big = sharded(sample_batch(sc, key, range(samples), t1, cfg), samples)
            one = [sample_batch(sc, key, [i], t1, cfg) for i in range(singles)]
            run(*one[0])
            run(*big)
            t = time.perf_counter()
            for s in one:
                run(*s)
            t_one = (time.perf_counter() - t) / singles
            runs = []
            for _ in range(3):  # median of three, as benchmarks.batch does
                t = time.perf_counter()
                run(*big)
                runs.append(time.perf_counter() - t)
            t_big = float(np.median(runs)) / samples
        out[name] = {"per_sample_batch_s": t_big, "per_sample_single_s": t_one,
                     "per_sample_ratio": t_one / t_big}
    jax.clear_caches()
    out["batch_speedup"] = out["jnp"]["per_sample_batch_s"] / out["jaxne_trig"]["per_sample_batch_s"]
    out["single_speedup"] = out["jnp"]["per_sample_single_s"] / out["jaxne_trig"]["per_sample_single_s"]
    return out


if __name__ == "__main__":
    import sys

    if "--batch" in sys.argv:
        from jaxne.runtime import use_all_cpu_cores

        use_all_cpu_cores(None)
        import json

        print(json.dumps(batch_effect(), indent=2))
        raise SystemExit(0)
    res = compare()
    print("| function | jnp ns/element | jaxne.trig ns/element | ratio | max difference |")
    print("|---|---|---|---|---|")
    for k in ("sin", "cos", "sin and cos"):
        r = res[k]
        print(f"| {k} | {r['jnp_ns']:.2f} | {r['jaxne_ns']:.2f} | {r['speedup']:.1f}x | "
              f"{r['max_abs_difference']:.1e} |")
