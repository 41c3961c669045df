"""Measures of a rollout, one home each: used by ``run``, Monte Carlo, tuning and the plots.

Conventions (the same everywhere):

- **relative error** ``||x(t) - x*|| / ||x(0) - x*||`` (Frobenius over agents and coordinates);
  from a start at the NE (``||x(0) - x*|| <= AT_THE_NE max(||x*||, 1)``) it has nothing to be
  relative to (before: ``||x - x*|| / 1e-300``, 1e299 for a loop that moved a metre, judged
  "converging"), so it is the **absolute** error ``||x(t) - x*||``, in the plant's units, and
  :func:`error_note` says so (``jaxne run`` prints it with the run's status and writes it in
  ``summary.json``'s ``message``);
- **time to a threshold**: the first saved time after which the error stays below the
  threshold to the end; ``NaN`` when it is not below at the last saved time (never reached,
  or reached and left), and ``NaN`` for a non-finite curve;
- **effort rate** ``sum_a ||u_a||^2`` (EL coordinates); the **integrated effort** is its
  integral, accumulated along the rollout (:func:`jaxne.rollout`'s ``running_cost``);
- **peak control** ``max_a ||u_a||`` over agents (and over saved times).

:func:`norm` keeps NaN and inf (a diverged sample must never look converged) and has a finite
derivative at 0 (no NaN tangents when tuning).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

__all__ = ["effort_rate", "peak_control", "relative_error", "time_to"]

#: A start within this distance of the NE, relative to ``max(||x*||, 1)``, is at the NE: the
#: relative error is then the absolute one (:func:`relative_error`).
AT_THE_NE = 1e-9


@functools.partial(jax.jit, static_argnames="axis")
def norm(v: Float[Array, "..."], axis=None) -> Float[Array, "..."]:
    """Euclidean norm over ``axis`` that keeps NaN/inf and is differentiable at 0.

    These measures are compiled (``jax.jit``; inlined inside a traced caller): run op by op on
    a trajectory, each of their operations would compile a program of its own per shape."""
    sq = jnp.sum(v**2, axis=axis)
    zero = sq == 0
    return jnp.where(zero, 0.0, jnp.sqrt(jnp.where(zero, 1.0, sq)))


def relative_error(x: Float[Array, "*T n r"], x_star: Float[Array, "n r"],
                   x0: Float[Array, "n r"] | None = None) -> Float[Array, "*T"]:
    """``||x - x*|| / ||x0 - x*||``; ``x0`` defaults to ``x[0]`` (a time axis first). From a
    start at the NE (:func:`starts_at_the_ne`) the absolute error ``||x - x*||``: see the
    module's conventions and :func:`error_note`."""
    return _relative_error(*(_array(a) for a in (x, x_star, x0)))


def starts_at_the_ne(x0, x_star) -> bool:
    """Whether ``||x0 - x*|| <= AT_THE_NE max(||x*||, 1)``: the relative error of a run from
    ``x0`` is then its absolute error (host numpy)."""
    x0, x_star = np.asarray(x0, dtype=float), np.asarray(x_star, dtype=float)
    return bool(np.linalg.norm(x0 - x_star) <= AT_THE_NE * max(np.linalg.norm(x_star), 1.0))


def error_note(x0, x_star) -> str | None:
    """What a report says of its error from ``x0`` to ``x_star``: ``None``, or, from a start at
    the NE, that the error reported as relative is absolute."""
    if not starts_at_the_ne(x0, x_star):
        return None
    gap = float(np.linalg.norm(np.asarray(x0, dtype=float) - np.asarray(x_star, dtype=float)))
    return (f"x(0) is at the reference NE (||x(0) - x*|| = {gap:.3g}), so the error reported as "
            "relative is the absolute ||x - x*|| (in the plant's units)")


def _array(a):
    """``a`` as an array for a compiled measure (nested lists too; arrays and tracers as they are)."""
    return a if a is None or isinstance(a, (jax.Array, np.ndarray, np.generic)) else np.asarray(a)


@jax.jit
def _relative_error(x, x_star, x0):
    err = norm(x - x_star, axis=(-2, -1))
    base = norm((x[0] if x0 is None else x0) - x_star, axis=(-2, -1))
    at_ne = base <= AT_THE_NE * jnp.maximum(norm(x_star, axis=(-2, -1)), 1.0)
    return err / jnp.where(at_ne, 1.0, base)  # at the NE: absolute (see the conventions)


def time_to(ts: Float[ArrayLike, " T"], err: Float[ArrayLike, "*S T"], threshold: float) -> np.ndarray:
    """First time in ``ts`` after which ``err`` stays below ``threshold`` (over the last axis).

    **Returns:** a float array of the leading shape (a 0-d array for one curve), ``NaN`` where
    the last value is not below the threshold. ``float(...)`` of it, or
    :func:`jaxne.io._files.atomic_write_json` (NaN -> null), gives the reported value.
    """
    ts, err = np.asarray(ts, dtype=float), np.asarray(err, dtype=float)
    if err.shape[-1] == 0:
        return np.full(err.shape[:-1], np.nan)
    below = err < threshold  # False for NaN
    idx = np.arange(err.shape[-1])
    last_bad = np.where(~below, idx, -1).max(axis=-1)
    first_good = np.clip(last_bad + 1, 0, err.shape[-1] - 1)
    return np.where(below[..., -1], ts[first_good], np.nan)


def effort_rate(t, y, outputs, gains) -> Float[Array, ""]:
    """``sum_a ||u_a||^2``: the integrand of the integrated control effort (a ``running_cost``)."""
    return jnp.sum(outputs.u ** 2)


def peak_control(u: Float[ArrayLike, "*T n r"]) -> Float[Array, ""]:
    """``max ||u_a||`` over agents and any leading (time) axes; NaN if any entry is NaN."""
    return _peak_control(_array(u))


@jax.jit
def _peak_control(u):
    return jnp.max(norm(u, axis=-1))
