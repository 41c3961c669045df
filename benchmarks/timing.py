"""Timing helpers shared by the benchmarks: a call inside a compiled loop, a timed call, and
the best of several passes of Python calls."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

__all__ = ["in_loop", "per_call", "timed"]


def in_loop(fn, *args, iterations=4000, repeats=5) -> float:
    """Seconds per call of ``fn`` inside one compiled ``fori_loop`` (no Python dispatch).

    Each iteration perturbs the inputs by ``0 * carry`` so XLA cannot hoist the call out of the
    loop; the empty loop's time (the same perturbation, no call) is subtracted.
    """
    def looped(with_call):
        def body(i, acc):
            a = jax.tree.map(lambda v: v + 0.0 * acc, args)
            if not with_call:
                return acc + 1e-30 * sum(jnp.sum(v) for v in jax.tree.leaves(a))
            return acc + 1e-30 * sum(jnp.sum(v) for v in jax.tree.leaves(fn(*a)))
        return jax.jit(lambda: jax.lax.fori_loop(0, iterations, body, jnp.zeros(())))

    def best(f):
        f().block_until_ready()
        return min(timed(lambda: f().block_until_ready()) for _ in range(repeats))

    full, empty = best(looped(True)), best(looped(False))
    return (full - empty if full > empty else full) / iterations  # noise: fall back to an upper bound


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def per_call(fn, *args, calls=200, repeats=3) -> float:
    fn(*args)
    return min(timed(lambda: [fn(*args) for _ in range(calls)]) for _ in range(repeats)) / calls
