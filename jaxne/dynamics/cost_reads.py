"""Which agents' actions each cost reads, proved from the cost's jaxpr (not sampled).

(TrackGrad)'s input is ``dJ_ij(chi_ij)/dx_ik``: every agent's cost gradient at its *own*
estimate ``chi_ij``. A cost written for all agents at once, ``J(x) -> (n,)``, evaluated at ``n``
different points costs ``n`` evaluations of every cost. When ``J_b`` reads only a few agents'
actions (its *reads* ``D_b``), agents whose reads are disjoint can share one evaluation
(:mod:`jaxne.dynamics.coalition_gradients`); this module finds the reads.

:func:`agents_read` traces ``J`` with :func:`jax.make_jaxpr` and carries, for every element of
every value, the set of agents whose actions it depends on (a boolean array with one more axis,
of length ``n``). Values computed from constants alone are evaluated, so that gather indices,
slices and predicates are known numbers. The rules:

- elementwise primitives: the union of the operands' sets (a ``select_n`` on a predicate
  that depends on the actions: the predicate's set too);
- moves and sums with known indices (``gather``, ``slice``, ``reshape``, ``transpose``,
  ``concatenate``, ``pad``, ``reduce_sum``, ``dot_general``, ``scatter-add``, ...): the primitive
  itself applied to 0/1 indicators of the sets (non-negative, so nothing cancels), per agent;
  a ``dot_general`` with a constant operand keeps that operand's zero pattern;
- ``jit``, ``custom_jvp_call``, ``custom_vjp_call``, ``closed_call``, ``remat`` and a ``cond``
  on a known index are read inside;
- anything else (``while``, ``scan``, ``sort``, a gather at indices that depend on the actions,
  a primitive this module does not know): every output element depends on every agent any
  operand depends on. Conservative: a rule can only add agents, never drop one.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.core import Literal, Primitive

from .._polynomial import call_jaxpr

__all__ = ["agents_read"]

_ELEMENTWISE = {
    "add", "add_any", "sub", "mul", "div", "rem", "neg", "max", "min", "pow", "integer_pow",
    "square", "sqrt", "rsqrt", "cbrt", "exp", "exp2", "log", "log1p", "expm1", "tanh",
    "logistic", "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "asinh",
    "acosh", "atanh", "abs", "sign", "floor", "ceil", "round", "is_finite", "select_n", "clamp",
    "convert_element_type", "eq", "ne", "lt", "le", "gt", "ge", "and", "or", "not", "xor",
    "nextafter", "erf", "erfc", "erf_inv", "lgamma", "digamma", "copy", "copy_p", "real",
    "imag", "conj", "stop_gradient", "reduce_precision", "logaddexp",
}
#: Moves and non-negative sums: the primitive applied to indicators gives the sets. The
#: operands at these positions must be known (indices, predicates); the rest are data.
_INDEXED = {"gather": (1,), "dynamic_slice": "tail1", "dynamic_update_slice": "tail2",
            "scatter-add": (1,), "scatter_add": (1,), "select_n": (0,)}
_MOVES = {"reshape", "broadcast_in_dim", "squeeze", "expand_dims", "transpose", "rev", "slice",
          "concatenate", "stack", "unstack", "tile", "pad", "reduce_sum", "reduce_max", "cumsum",
          "copy", "copy_p", "sharding_constraint", "optimization_barrier", "split"}
#: Reductions whose indicator form is another reduction (max of 0/1 indicators: the union).
_AS_UNION = {"reduce_min": "reduce_max", "reduce_prod": "reduce_sum", "reduce_and": "reduce_max",
             "reduce_or": "reduce_max", "argmax": "reduce_max", "argmin": "reduce_max",
             "cumprod": "cumsum", "cummax": "cumsum", "cummin": "cumsum", "cumlogsumexp": "cumsum"}


class _Known:
    """A value computed from constants alone (its number)."""

    def __init__(self, value):
        self.value = np.asarray(value)


def agents_read(cost, n: int, r: int) -> np.ndarray:
    """``D`` ``(n, n)`` boolean: ``D[b, k]`` when ``cost(x)[b]`` may depend on ``x[k]`` (module
    docstring; an over-estimate where a rule is conservative, never an under-estimate)."""
    closed = jax.make_jaxpr(cost)(jax.ShapeDtypeStruct((n, r), jnp.float64))
    x_sets = np.zeros((n, r, n), dtype=bool)
    x_sets[np.arange(n), :, np.arange(n)] = True
    env_consts = [_Known(c) for c in closed.consts]
    out = _run(closed.jaxpr, env_consts, [x_sets], n)[0]
    if isinstance(out, _Known):
        return np.zeros((n, n), dtype=bool)
    return np.broadcast_to(out, (n, n)).copy()


def _run(jaxpr, consts, inputs, n):
    """The outputs' sets (or known values) of ``jaxpr`` from its constants and inputs."""
    env = dict(zip(jaxpr.constvars, consts)) | dict(zip(jaxpr.invars, inputs))

    def read(v):
        return _Known(v.val) if isinstance(v, Literal) else env[v]

    for eqn in jaxpr.eqns:
        args = [read(v) for v in eqn.invars]
        outs = _rule(eqn, args, n)
        env.update(zip(eqn.outvars, outs))
    return [read(v) for v in jaxpr.outvars]


def _rule(eqn, args, n) -> list:
    """The outputs of one equation: known values when every operand is known, else sets."""
    name = eqn.primitive.name
    sub = call_jaxpr(eqn)
    if sub is not None:
        return _run(sub[0], [_Known(c) for c in sub[1]], args, n)
    if all(isinstance(a, _Known) for a in args):
        fast = _numpy_known(name, eqn.params, [a.value for a in args])
        if fast is not None:
            return [_Known(fast)]
        params = eqn.primitive.get_bind_params(eqn.params)
        outs = eqn.primitive.bind(*[a.value for a in args], **params)
        outs = outs if eqn.primitive.multiple_results else [outs]
        return [_Known(o) for o in outs]
    if name == "cond" and isinstance(args[0], _Known):
        branch = eqn.params["branches"][int(args[0].value)]
        return _run(branch.jaxpr, [_Known(c) for c in branch.consts], args[1:], n)
    shapes = [tuple(v.aval.shape) for v in eqn.outvars]
    try:
        if name in _ELEMENTWISE:
            return [_union(args, shapes[0], n)]
        if name == "dot_general":
            return [_dot(eqn, args, n)]
        fast = _numpy_move(name, eqn.params, args, shapes, n)
        if fast is not None:
            return [fast]
        if name in _MOVES or name in _INDEXED or name in _AS_UNION:
            return _indicators(eqn, args, n)
    except Exception:  # noqa: BLE001 - a rule that cannot run falls back to the safe answer
        pass
    return [_everything(args, s, n) for s in shapes]


_NUMPY = {"add": np.add, "sub": np.subtract, "mul": np.multiply, "neg": np.negative,
          "lt": np.less, "le": np.less_equal, "gt": np.greater, "ge": np.greater_equal,
          "eq": np.equal, "ne": np.not_equal, "and": np.logical_and, "or": np.logical_or,
          "not": np.logical_not, "max": np.maximum, "min": np.minimum}


def _numpy_known(name, params, vals):
    """A known value computed in numpy for the index arithmetic costs use (``None``: let the
    primitive compute it; eager JAX compiles a program per primitive and shape)."""
    if name in _NUMPY and all(np.issubdtype(v.dtype, np.integer) or v.dtype == bool for v in vals):
        return _NUMPY[name](*vals)
    if name == "select_n" and all(v.dtype != np.float16 for v in vals):
        return np.choose(vals[0].astype(np.int64), vals[1:])
    if name == "convert_element_type":
        return vals[0].astype(params["new_dtype"])
    if name in ("broadcast_in_dim", "reshape", "squeeze", "expand_dims", "transpose",
                "concatenate", "slice"):
        return _numpy_move(name, params, vals, None, None)
    return None


def _numpy_move(name, params, args, shapes, n):
    """A move of the sets (``n`` given: operands are sets, known ones have none) or of known
    values (``n`` is ``None``) in numpy; ``None`` for a move this function does not write."""
    sets = n is not None
    extra = (n,) if sets else ()
    tail = (slice(None),) if sets else ()

    def arr(a, shape):
        return np.zeros(shape + extra, dtype=bool) if sets and isinstance(a, _Known) else a

    if name == "broadcast_in_dim":
        a = args[0]
        op_shape = tuple(a.shape[:-1]) if sets else tuple(a.shape)
        tmp = [1] * len(params["shape"])
        for i, d in enumerate(params["broadcast_dimensions"]):
            tmp[d] = op_shape[i]
        return np.broadcast_to(a.reshape(tuple(tmp) + extra), tuple(params["shape"]) + extra)
    if name == "reshape" and params.get("dimensions") is None:
        return args[0].reshape(tuple(params["new_sizes"]) + extra)
    if name == "squeeze":
        return np.squeeze(args[0], axis=tuple(params["dimensions"]))
    if name == "expand_dims":
        return np.expand_dims(args[0], axis=tuple(params["dimensions"]))
    if name == "transpose":
        perm = tuple(params["permutation"])
        return args[0].transpose(perm + ((len(perm),) if sets else ()))
    if name == "slice":
        strides = params["strides"] or (1,) * len(params["start_indices"])
        idx = tuple(slice(a, b, c) for a, b, c in zip(params["start_indices"],
                                                      params["limit_indices"], strides))
        return args[0][idx + tail]
    if name == "concatenate" and sets:
        parts = [arr(a, tuple(v)) for a, v in zip(args, _operand_shapes(args, shapes, params))]
        return np.concatenate(parts, axis=params["dimension"])
    if name == "concatenate":
        return np.concatenate(args, axis=params["dimension"])
    if sets and name in ("reduce_sum", "reduce_max", "reduce_min", "reduce_prod", "reduce_and",
                         "reduce_or", "argmax", "argmin"):
        return args[0].any(axis=tuple(params["axes"]))
    return None


def _operand_shapes(args, shapes, params):
    """The operand shapes of a concatenation, known operands included (from the output's)."""
    out = []
    for a in args:
        out.append(tuple(a.value.shape) if isinstance(a, _Known) else tuple(a.shape[:-1]))
    return out


def _union(args, shape, n) -> np.ndarray:
    out = np.zeros(shape + (n,), dtype=bool)
    for a in args:
        if not isinstance(a, _Known):
            out |= a if a.ndim - 1 == len(shape) else np.broadcast_to(a, shape + (n,))
    return out


def _everything(args, shape, n) -> np.ndarray:
    """Every agent any operand depends on, for every output element."""
    agents = np.zeros(n, dtype=bool)
    for a in args:
        if not isinstance(a, _Known):
            agents |= a.reshape(-1, n).any(axis=0)
    return np.broadcast_to(agents, shape + (n,)).copy()


def _fixed_positions(name: str, count: int) -> tuple:
    spec = _INDEXED.get(name, ())
    if spec == "tail1":
        return tuple(range(1, count))
    if spec == "tail2":
        return tuple(range(2, count))
    return spec


def _indicators(eqn, args, n) -> list:
    """The primitive applied to 0/1 indicators of the operands' sets, one agent at a time
    (``vmap`` over the sets' last axis); known operands at index positions keep their values,
    known data operands contribute no agent."""
    prim: Primitive = eqn.primitive
    name = _AS_UNION.get(prim.name, prim.name)
    params = dict(eqn.params)
    if name != eqn.primitive.name:
        prim = getattr(jax.lax, name + "_p")
        params = {k: v for k, v in params.items() if k in ("axes", "axis", "reverse")}
        if "axes" not in params and "axis" in params and name == "reduce_max":
            params = {"axes": (params["axis"],), "out_sharding": None}
    fixed = _fixed_positions(eqn.primitive.name, len(args))
    if any(not isinstance(args[k], _Known) for k in fixed):
        raise ValueError("data-dependent indices")
    tracked = [k for k, a in enumerate(args) if not isinstance(a, _Known) and k not in fixed]

    def one(*ind):
        vals, it = [], iter(ind)
        for k, (a, v) in enumerate(zip(args, eqn.invars)):
            if k in fixed:
                vals.append(jnp.asarray(a.value))
            elif k in tracked:
                vals.append(next(it).astype(v.aval.dtype))
            else:
                vals.append(jnp.zeros(v.aval.shape, v.aval.dtype))
        out = prim.bind(*vals, **prim.get_bind_params(params))
        return out if prim.multiple_results else [out]

    ind = [jnp.asarray(args[k], dtype=jnp.float64) for k in tracked]
    outs = jax.vmap(one, in_axes=-1, out_axes=-1)(*ind)
    return [np.asarray(o) != 0 for o in outs]


def _dot(eqn, args, n) -> np.ndarray:
    """``dot_general``: each output element depends on the contracted rows of both operands;
    a known operand's zero entries contribute nothing (counts in ``float32`` einsums: exact)."""
    (lc, rc), (lb, rb) = eqn.params["dimension_numbers"]
    lhs, rhs = eqn.invars
    letters = iter("abcdefghijklmnopqrstuvwxy")
    ls = [next(letters) for _ in lhs.aval.shape]
    rs = [next(letters) for _ in rhs.aval.shape]
    for i, j in zip(list(lc) + list(lb), list(rc) + list(rb)):
        rs[j] = ls[i]
    out = ([ls[i] for i in lb] + [c for i, c in enumerate(ls) if i not in lc and i not in lb]
           + [c for j, c in enumerate(rs) if j not in rc and j not in rb])
    spec = lambda l_z, r_z: (f"{''.join(ls)}{'z' if l_z else ''},{''.join(rs)}{'z' if r_z else ''}"
                             f"->{''.join(out)}z")

    def pattern(a, v):
        if isinstance(a, _Known):
            return (np.asarray(a.value) != 0).astype(np.float32), None
        return np.ones(v.aval.shape, np.float32), a.astype(np.float32)

    lp, li = pattern(args[0], lhs)
    rp, ri = pattern(args[1], rhs)
    total = 0.0
    if li is not None:
        total = total + np.einsum(spec(True, False), li, rp, optimize=True)
    if ri is not None:
        total = total + np.einsum(spec(False, True), lp, ri, optimize=True)
    return np.asarray(total) != 0
