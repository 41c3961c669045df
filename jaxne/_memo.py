"""Results that depend only on a game, computed once: the package's one cache mechanism.

:func:`shared` is what every cache of a game's results goes through (the quadratic verdict, the
closed loop's affine tracker model, tuning's reference NE). It has two levels, for two reasons:

- :func:`memo`: one dict per game *object*, dropped with it. One ``solve_ne`` asks for the
  content key, the quadratic verdict and model and the stacked constraints a dozen times, and
  hashing a 120-agent game's arrays alone takes 0.2 s.
- :func:`content_key`: a key equal for two games with the same structure and the same numbers,
  which the caches shared between equal games use (:mod:`jaxne._quadratic`'s verdicts, the
  closed loop's affine tracker model): loading a scenario again does not recompute them.

A game holding a numpy array (which can be written in place) is never memoised, and a game
holding tracers (inside ``jit``) has no content key: for both, nothing is remembered.
"""

from __future__ import annotations

import hashlib
import weakref
from typing import cast

import jax
import jax.core
import jax.numpy as jnp
import numpy as np

__all__ = ["content_key", "memo", "shared"]

#: Entries kept by :func:`shared` across games (oldest dropped first).
SHARED_LIMIT = 64
#: (name, content key) -> (the game, kept alive with its value; the value).
_SHARED: dict[tuple, tuple] = {}

#: id(obj) -> (weak reference to obj, {what: value}).
_MEMO: dict[int, tuple] = {}


def memo(obj) -> dict:
    """``obj``'s own dict of computed results (created empty; dropped with ``obj``).

    An object holding a numpy array gets a fresh, unkept dict on every call: nothing is
    remembered for it, since its numbers can change under the same identity.
    """
    key = id(obj)
    hit = _MEMO.get(key)
    if hit is not None and hit[0]() is obj:
        return hit[1]
    if any(isinstance(a, np.ndarray) for a in jax.tree.leaves(obj)):
        return {}

    def drop(ref, key=key):
        if _MEMO.get(key, (None,))[0] is ref:
            del _MEMO[key]

    entry = {}
    _MEMO[key] = (weakref.ref(obj, drop), entry)
    return entry


def content_key(tree):
    """A hashable key of ``tree`` (a game): its structure (the pytree definition, so the cost
    objects' types and static fields) and its numbers (shape, dtype, weak type and bytes of
    every array; a typed PRNG key by its bits).

    Falls back to ``("id", id(tree))`` when a static part is unhashable, and returns ``None``
    for a tree holding tracers: do not cache. Not memoised here (see
    :meth:`jaxne.CoalitionGame.content_key`).
    """
    leaves, treedef = jax.tree.flatten(tree)
    parts = []
    for a in leaves:
        if isinstance(a, jax.core.Tracer):
            return None
        if isinstance(a, (jax.Array, np.ndarray, np.generic)):
            weak = bool(getattr(a, "weak_type", False))
            if jnp.issubdtype(a.dtype, jax.dtypes.prng_key):  # typed keys: their bits
                typed = cast(jax.Array, a)  # a typed key is a JAX array, never numpy
                a, kind = jax.random.key_data(typed), f"key<{jax.random.key_impl(typed)}>"
            else:
                kind = str(a.dtype)
            arr = np.ascontiguousarray(np.asarray(a))
            parts.append((arr.shape, kind, weak, hashlib.sha1(arr.tobytes()).hexdigest()))
        else:
            parts.append(a)
    key = ("content", treedef, tuple(parts))
    try:
        hash(key)
    except TypeError:
        return ("id", id(tree))
    return key


def shared(game, name: str, compute):
    """``compute()``, once per game object and once per game *content*, under ``name``.

    First ``game``'s own :func:`memo`; then a cache shared between equal games (by
    :meth:`~jaxne.CoalitionGame.content_key`, at most :data:`SHARED_LIMIT` entries); a game
    with no content key (holding tracers) computes every time. ``compute`` takes no argument.
    """
    kept = memo(game)
    if name in kept:
        return kept[name]
    key = game.content_key()
    hit = None if key is None else _SHARED.get((name, key))
    if hit is not None:
        kept[name] = hit[1]
        return hit[1]
    value = compute()
    if key is not None:
        while len(_SHARED) >= SHARED_LIMIT:
            _SHARED.pop(next(iter(_SHARED)))
        _SHARED[(name, key)] = (game, value)
    kept[name] = value
    return value
