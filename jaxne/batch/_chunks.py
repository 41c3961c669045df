"""Monte Carlo's files: the chunk files (arrays and their metadata), the configuration hash
each one records, and the key every sample index is folded into.

A resumed run must match the hash in everything that changes the results: the problem (its
initial state, plants, graphs, constraints and costs), the gains, the loop and solver options,
the sampling bounds, the whole key, the sample count, the chunk and the horizon. A damaged
chunk file is named with the fix (delete it and resume).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import zipfile

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import stack_plants
from ..errors import fail
from ..io._files import atomic_path

__all__ = ["FIELDS", "as_key", "config_hash", "load_chunk", "problem_fingerprint", "save_chunk"]

#: the per-sample arrays of a chunk file
FIELDS = ("error", "effort", "peak_u", "d_hat", "mu_error", "finite")


def as_key(key):
    """``(key, seed, words)`` for ``key`` (an integer seed, a raw ``uint32`` key or a typed
    ``jax.random.key``): the key to fold sample indices into, the seed (``None`` for a key) and
    the key's whole data as a list of ints (what the chunk files record)."""
    if isinstance(key, (bool, np.bool_)):
        fail("key", f"expected an integer seed or a jax.random key, got {key!r}", "pass --seed S")
    if isinstance(key, (int, np.integer)):
        seed = int(key)
        if not -2**63 <= seed < 2**63:
            fail("seed", f"{seed} does not fit in 64 bits", "pass a seed between -2**63 and 2**63 - 1")
        key = jax.random.PRNGKey(seed)
        return key, seed, [int(w) for w in np.asarray(key).ravel()]
    dtype = getattr(key, "dtype", None)
    if dtype is None:
        fail("key", f"expected an integer seed or a jax.random key, got {type(key).__name__}",
             "pass an integer or jax.random.PRNGKey(seed)")
    typed = jnp.issubdtype(dtype, jax.dtypes.prng_key)
    data = np.asarray(jax.random.key_data(key) if typed else key)
    if (typed and key.shape != ()) or (not typed and (data.dtype != np.uint32 or data.shape != (2,))):
        fail("key", f"expected one key (a uint32 array of shape (2,) or a typed key), got shape "
             f"{tuple(np.shape(key))} and dtype {dtype}", "pass jax.random.PRNGKey(seed)")
    return (key if typed else jnp.asarray(data)), None, [int(w) for w in data.ravel()]


def _text(value) -> str:
    """A value as text for the configuration hash: floats to 9 digits relative to the array's
    largest entry (so that machines of one multi-process run agree), with the shape."""
    if value is None:
        return "None"
    a = np.asarray(value)
    if a.dtype.kind in "fc":
        a = a.astype(float)
        scale = float(np.max(np.abs(a))) if a.size and np.all(np.isfinite(a)) else 0.0
        if scale > 0:
            a = np.round(a / scale, 9) + 0.0  # + 0.0: no -0.0
        return f"{scale:.9g}:" + ",".join(f"{v:.9f}" for v in a.ravel().tolist()) + str(a.shape)
    return str(a.tolist())


def problem_fingerprint(problem) -> list:
    """What makes the samples' results besides the options: the initial state, the plants (kind
    and nominal parameters), the graphs, the constraints and the costs (their values and
    pseudo-gradient at ``x0`` and at ``x0 + 1``)."""
    game = problem.game
    x0 = jnp.asarray(problem.x0, dtype=float)
    plants = stack_plants(problem.plants, game.n)
    graphs = (problem.coalition_graphs, problem.global_graph)
    return [str(game.coalitions), _text(x0), str(jax.tree.structure(plants)),
            [_text(a) for a in jax.tree.leaves(plants)], str(jax.tree.structure(graphs)),
            [_text(a) for a in jax.tree.leaves(graphs)],
            [_text(getattr(game, k)) for k in ("local_A", "local_b", "coupling_A", "coupling_b")],
            [(_text(game.cost(x)), _text(game.pseudo_gradient(x))) for x in (x0, x0 + 1.0)]]


def config_hash(problem, n_samples, key_words, t1, chunk, cfg, gains, sweep=None) -> str:
    """The hash every chunk file records: a resumed run must match it in everything that changes
    the results (problem, gains, loop and solver options, sampling bounds, key, samples, chunk,
    horizon)."""
    data = {"raw": problem.raw, "source": problem.source, "n": n_samples, "key": key_words,
            "t1": t1, "chunk": chunk, "cfg": dataclasses.asdict(cfg),
            "gains": gains.to_dict(), "loop": problem.loop.to_dict(),
            "options": dataclasses.asdict(problem.options),
            "problem": problem_fingerprint(problem)}
    if not problem.realism.ideal:  # absent for the ideal loop: earlier runs' hashes stay valid
        data["realism"] = problem.realism.to_dict()
    if sweep is not None:
        data["sweep"] = sweep
    blob = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def save_chunk(path: pathlib.Path, arrays: dict, meta: dict) -> None:
    """Write ``arrays`` and ``meta`` (as JSON) to the ``.npz`` file ``path`` atomically."""
    with atomic_path(path) as tmp:
        np.savez(tmp, **arrays, meta=json.dumps(meta, sort_keys=True))


def load_chunk(path: pathlib.Path, expect: dict) -> dict:
    """The :data:`FIELDS` arrays of the chunk file ``path``; a one-line error when it is damaged
    (delete it and resume) or its metadata differs from ``expect`` (another run's file)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in FIELDS}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, TypeError) as exc:
        fail(str(path), f"is damaged or not a chunk file ({type(exc).__name__}: {exc})",
             "delete it and resume (--resume recomputes the missing chunk)")
    if not isinstance(meta, dict) or {k: meta.get(k) for k in expect} != expect:
        got = {k: meta.get(k) for k in expect} if isinstance(meta, dict) else meta
        fail(str(path), f"was written by a different run ({got})",
             "use another --out folder, or the same problem, gains, options, seed, samples, chunk "
             "and t1")
    return arrays
