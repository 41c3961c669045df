"""Monte Carlo's files: the chunk files (arrays and their metadata), the configuration hash
each one records, and the key every sample index is folded into.

A resumed run must match the hash in everything that changes the results: the problem (its
initial state, plants, graphs, constraints and costs), the gains, the loop and solver options,
the sampling bounds, the whole key, the sample count, the chunk and the horizon. A damaged
chunk file is named with the fix (delete it and resume).

What the hash cannot see is code: a plant whose damping law lives in a module the build file
imports hashes the same after that module changed (its parameters, tree structure and the build
file's bytes are equal). Each chunk file therefore also records :func:`code_hash`, a hash of the
jaxpr of the loop's vector field and outputs (every function the rollout calls, wherever it was
imported from, jaxne's and the plant's included), as its own ``code`` field: checked when the
file has one, so chunks written before it existed still resume (their code cannot be checked).
A jaxpr, not the source files: it sees every module and closure the field calls, and nothing a
comment or a refactoring changes. And every array of a chunk must have the shape the run
expects (its samples, save times and agents) before it is used.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import re
import zipfile

import jax
import jax.numpy as jnp
import numpy as np

from .._integrate import batch_stepping
from ..dynamics import stack_plants
from ..errors import fail
from ..io._files import atomic_path

__all__ = ["FIELDS", "as_key", "chunk_shapes", "code_hash", "config_hash", "load_chunk",
           "problem_fingerprint", "save_chunk"]

#: the per-sample arrays of a chunk file
FIELDS = ("error", "effort", "peak_u", "d_hat", "mu_error", "finite")
#: metadata a chunk file is checked against only when it records it (files written before
#: the field existed still resume)
OPTIONAL = ("code",)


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
    horizon). Not the step schedule, which batched rollouts do not use
    (:func:`jaxne._integrate.batch_stepping`): a study of a scenario that ships one resumes
    the chunks written before it did."""
    raw = problem.raw
    if "dt_after" in raw.get("simulation", {}):
        sim = {k: v for k, v in raw["simulation"].items() if k != "dt_after"}
        raw = {k: v for k, v in raw.items() if k != "simulation"} | ({"simulation": sim} if sim else {})
    data = {"raw": raw, "source": problem.source, "n": n_samples, "key": key_words,
            "t1": t1, "chunk": chunk, "cfg": dataclasses.asdict(cfg),
            "gains": gains.to_dict(), "loop": problem.loop.to_dict(),
            "options": dataclasses.asdict(batch_stepping(problem.options)),
            "problem": problem_fingerprint(problem)}
    if not problem.realism.ideal:  # absent for the ideal loop: earlier runs' hashes stay valid
        data["realism"] = problem.realism.to_dict()
    if sweep is not None:
        data["sweep"] = sweep
    blob = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def code_hash(loop, y0, gains) -> str:
    """A hash of the code a rollout of ``loop`` runs: the jaxpr of its vector field and of its
    outputs at ``(0, y0, gains)`` (the plant's, the costs' and the disturbance's code wherever
    it was imported from, and jaxne's), with the values of its constants.

    The same in every process and on every machine of a run: the jaxpr is read equation by
    equation (not as printed text, whose layout is the printer's: it names and hoists shared
    sub-jaxprs), variables are numbered in order of use, object addresses are dropped and
    floats, literals and constants alike, are rounded to 9 significant digits as
    :func:`config_hash` rounds the problem's numbers. Another jax version may trace to another
    jaxpr: a resume across an upgrade is then refused, as one with other code is.
    """
    def f(t, y, g):
        return loop(t, y, g), loop.outputs(t, y, g).u

    closed = jax.make_jaxpr(f)(jnp.zeros(()), y0, gains)
    return _jaxpr_digest(closed, {})[:16]


def _numbers(text: str) -> str:
    """``text`` without object addresses, its floats to 9 significant digits."""
    text = re.sub(r" at 0x[0-9a-fA-F]+", "", text)
    return re.sub(r"(?<![\w.])\d+\.\d*(?:e[+-]?\d+)?|(?<![\w.])\d+e[+-]?\d+",
                  lambda m: f"{float(m.group()):.9g}", text)


def _jaxpr_digest(closed, seen: dict) -> str:
    """The sha256 of a closed jaxpr's equations (primitives, parameters, shapes, the order in
    which they use their variables) and constants; ``seen``: the digests of the sub-jaxprs
    already read, by identity."""
    jaxpr, consts = (closed.jaxpr, closed.consts) if hasattr(closed, "consts") else (closed, [])
    if id(closed) in seen:
        return seen[id(closed)][0]
    names: dict = {}

    def var(x):
        if type(x).__name__ == "Literal":
            return _numbers(f"{x.val!r}:{x.aval}")
        if type(x).__name__ == "DropVar":
            return "_"
        names.setdefault(id(x), f"v{len(names)}")
        return f"{names[id(x)]}:{x.aval.str_short()}"

    def param(p):
        if hasattr(p, "eqns") or (hasattr(p, "jaxpr") and hasattr(p, "consts")):
            return "jaxpr " + _jaxpr_digest(p, seen)
        if isinstance(p, (tuple, list)):
            return "(" + ",".join(param(q) for q in p) + ")"
        if callable(p) and hasattr(p, "__qualname__"):
            return f"function {getattr(p, '__module__', '')}.{p.__qualname__}"
        return _numbers(repr(p))

    digest = hashlib.sha256()
    digest.update((" ".join(var(x) for x in jaxpr.constvars) + " | "
                   + " ".join(var(x) for x in jaxpr.invars) + "\n").encode())
    for e in jaxpr.eqns:
        ps = ",".join(f"{k}={param(e.params[k])}" for k in sorted(e.params))
        digest.update(f"{e.primitive.name}[{ps}] {' '.join(var(x) for x in e.invars)} -> "
                      f"{' '.join(var(x) for x in e.outvars)}\n".encode())
    digest.update(("out " + " ".join(var(x) for x in jaxpr.outvars) + "\n").encode())
    for c in consts:
        if jnp.issubdtype(getattr(c, "dtype", np.float64), jax.dtypes.prng_key):
            c = jax.random.key_data(c)
        digest.update(_text(c).encode())
    seen[id(closed)] = (digest.hexdigest(), closed)  # the object kept: its id stays its own
    return seen[id(closed)][0]


def chunk_shapes(rows: int, times: int, agents: int) -> dict:
    """The shape of each of :data:`FIELDS` in a chunk of ``rows`` samples saved at ``times``
    times, of ``agents`` agents."""
    return {"error": (rows, times), "effort": (rows, times), "peak_u": (rows,),
            "d_hat": (rows, agents), "mu_error": (rows, agents), "finite": (rows,)}


def _line(value, limit: int) -> str:
    """``value`` as text on one line, at most ``limit`` characters."""
    text = " ".join(str(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def save_chunk(path: pathlib.Path, arrays: dict, meta: dict) -> None:
    """Write ``arrays`` and ``meta`` (as JSON) to the ``.npz`` file ``path`` atomically."""
    with atomic_path(path) as tmp:
        np.savez(tmp, **arrays, meta=json.dumps(meta, sort_keys=True))


def load_chunk(path: pathlib.Path, expect: dict, shapes: dict | None = None) -> dict:
    """The :data:`FIELDS` arrays of the chunk file ``path``; a one-line error when it is damaged
    (delete it and resume), its metadata differs from ``expect`` (another run's file; a key of
    :data:`OPTIONAL` is compared only when the file records it) or, with ``shapes``
    (:func:`chunk_shapes`), an array is not a real number array of its shape there."""
    fix = "delete it and resume (--resume recomputes the missing chunk)"
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in FIELDS}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, TypeError,
            RecursionError) as exc:
        fail(str(path), f"is damaged or not a chunk file ({type(exc).__name__}: "
             f"{_line(exc, 200)})", fix)
    if not isinstance(meta, dict):
        fail(str(path), f"was written by a different run (its metadata is {_line(repr(meta), 200)})",
             "use another --out folder, or delete it and resume")
    keys = [k for k in expect if k not in OPTIONAL or k in meta]
    differ = [k for k in keys if meta.get(k) != expect[k]]
    if differ == ["code"]:
        fail(str(path), f"was written by a different run: by other code (its code hash "
             f"{_line(repr(meta['code']), 40)}, this run's {expect['code']}): the plant's, the costs' or "
             "the loop's code changed since (a module the build file imports, jaxne or jax)",
             f"use another --out folder, or delete {pathlib.Path(path).parent} to recompute "
             "every sample with the code as it is now")
    if differ:
        got = {k: meta.get(k) for k in keys}
        fail(str(path), f"was written by a different run ({_line(got, 400)}; it differs in "
             f"{', '.join(differ)})", "use another --out folder, or the same problem, gains, "
             "options, seed, samples, chunk and t1")
    for k, shape in (shapes or {}).items():
        a = arrays[k]
        if a.dtype.kind not in "biuf" or a.shape != tuple(shape):
            axes = {"error": "save times", "effort": "save times"}.get(k, "agents")
            what = f"{shape[0]} samples" + (f" x {shape[1]} {axes}" if len(shape) > 1 else "")
            fail(str(path), f"holds {k} of shape {a.shape} ({a.dtype}) where this run's chunk "
                 f"needs {tuple(shape)} real numbers ({what}): it is damaged, or not this "
                 "run's", fix)
    return arrays
