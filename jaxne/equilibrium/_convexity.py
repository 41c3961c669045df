"""A cost convex up to a quadratic, proved from its jaxpr: ``J = Q + R``, ``Q`` of degree <= 2 and
every element of ``R`` convex in the actions.

The own-action Hessian of a coalition cost is then at least ``Q``'s, a constant matrix, so one
eigenvalue of it proves the cost convex in its own actions on the whole feasible set, where
Hessians at samples would miss a feature between them (a narrow well). :func:`split` reads the
jaxpr as :func:`jaxne._polynomial.degree` does, giving each value the degree of its polynomial
part and the curvature of the rest (``zero``, ``convex``, ``concave`` or ``unknown``), by the
rules of disciplined convex programming:

- sums and moves join the curvatures (convex plus convex is convex; convex minus convex is not
  known); a product or ``dot_general`` by a constant keeps it for a constant ``>= 0``, flips it
  for one ``<= 0`` (constants are evaluated);
- ``exp`` and ``jax.numpy.logaddexp`` (convex, increasing) of an affine or convex argument are
  convex; ``cosh`` of an affine one too; ``log``, ``log1p`` and ``sqrt`` of an affine or concave
  argument are concave;
- anything else on a value that is not a polynomial, an atom of a polynomial of degree 2 (the
  well ``exp(-x^2)``) and every primitive that is not smooth (``abs``, ``max``, a comparison, a
  step) is ``unknown``: no proof.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.core import Literal

from .._polynomial import call_jaxpr, polynomial_rule

__all__ = ["Split", "split"]

ZERO, CONVEX, CONCAVE, UNKNOWN = "zero", "convex", "concave", "unknown"
_FLIP = {ZERO: ZERO, CONVEX: CONCAVE, CONCAVE: CONVEX, UNKNOWN: UNKNOWN}
#: Smooth atoms: (curvature, increasing), applied to arguments of degree <= 1.
_ATOMS = {"exp": (CONVEX, True), "logaddexp": (CONVEX, True), "cosh": (CONVEX, False),
          "log": (CONCAVE, True), "log1p": (CONCAVE, True), "sqrt": (CONCAVE, True)}
#: Primitives whose output's curvature is the join of their operands' (sums, moves, choices
#: among operands by constant indices), and those that flip their last operand's.
_JOIN = {"add", "add_any", "reduce_sum", "cumsum", "reduce_window_sum", "reshape",
         "broadcast_in_dim", "squeeze", "expand_dims", "transpose", "rev", "slice", "concatenate",
         "stack", "unstack", "tile", "pad", "copy", "copy_p", "reduce_precision",
         "sharding_constraint", "mesh_cast", "stop_gradient", "gather", "dynamic_slice",
         "dynamic_update_slice", "scatter", "scatter-add", "scatter_add", "select_n",
         "convert_element_type", "split"}
_FLIPS = {"neg", "sub"}


@dataclasses.dataclass(frozen=True)
class _Value:
    """A value's polynomial degree ``d``, the curvature ``c`` of the rest, and its numbers
    when it is a constant."""

    d: float
    c: str
    value: object = None


def _join(cs) -> str:
    cs = {c for c in cs if c != ZERO}
    return ZERO if not cs else cs.pop() if len(cs) == 1 else UNKNOWN


def _sign(k) -> int:
    k = np.asarray(k)
    return 1 if np.all(k >= 0) else -1 if np.all(k <= 0) else 0


@dataclasses.dataclass(frozen=True)
class Split:
    """A proof that ``J = Q + R`` (module docstring); :meth:`quadratic` evaluates ``Q``."""

    jaxpr: object
    consts: tuple
    atoms: frozenset  # the equations whose outputs are R's atoms, each by its path (below)
    calls: dict  # a call equation's path -> (jaxpr, consts, operands skipped), read inside
    # An equation's path: the ids of the call equations it is read inside, then its own id
    # (a sub-jaxpr that two calls share can hold an atom at one and a constant at the other).

    def quadratic(self, x, consts=None):
        """``Q(x)``: the jaxpr with the atoms of ``R`` replaced by zeros (traceable in ``x`` and
        in ``consts``, the jaxpr's constants: pass them to a ``jit`` as arguments rather than
        closing over them, which XLA would fold)."""
        return _evaluate(self, self.jaxpr, self.consts if consts is None else consts, [x])[0]


def split(fn, x) -> Split | str:
    """A :class:`Split` of ``fn`` (``J(x) -> (n,)``, traced at ``x``, an array or
    :class:`jax.ShapeDtypeStruct`), or why the rules cannot give one."""
    closed = jax.make_jaxpr(fn)(x)
    atoms, calls, why = set(), {}, []
    consts = [_Value(0.0, ZERO, c) for c in closed.consts]
    (out,) = _walk(closed.jaxpr, consts, [_Value(1.0, ZERO)], atoms, calls, why)
    if out.c in (ZERO, CONVEX) and out.d <= 2:
        return Split(closed.jaxpr, tuple(closed.consts), frozenset(atoms), calls)
    if out.c == CONCAVE:
        return "its jaxpr has a concave part that these rules cannot show cancelled"
    if why:
        return f"its jaxpr applies {', '.join(dict.fromkeys(why))}, which these rules cannot show convex"
    return f"its polynomial part has degree {out.d:g}"


def _walk(jaxpr, consts, inputs, atoms, calls, why, path=()) -> list[_Value]:
    """The abstract value of each output of ``jaxpr`` (module docstring), read inside the calls
    ``path``."""
    env = dict(zip(jaxpr.constvars, consts)) | dict(zip(jaxpr.invars, inputs))

    def read(v):
        return _Value(0.0, ZERO, v.val) if isinstance(v, Literal) else env[v]

    for eqn in jaxpr.eqns:
        ins = [read(v) for v in eqn.invars]
        if all(v.value is not None for v in ins):  # constants: evaluate them
            outs = [_Value(0.0, ZERO, o) for o in _bind(eqn, [v.value for v in ins])]
        else:
            outs = _step(eqn, ins, atoms, calls, why, (*path, id(eqn)))
        env.update(zip(eqn.outvars, outs))
    return [read(v) for v in jaxpr.outvars]


def _step(eqn, ins, atoms, calls, why, key) -> list[_Value]:
    """The abstract values of ``eqn``'s outputs, some operand not a constant; ``key``: its path."""
    name, n_out = eqn.primitive.name, len(eqn.outvars)
    atom = "logaddexp" if name == "custom_jvp_call" and _jax_logaddexp(eqn) else name
    sub = None if atom == "logaddexp" else _inside(eqn, ins)
    if sub is not None:
        calls[key] = sub
        return _walk(sub[0], [_Value(0.0, ZERO, c) for c in sub[1]], ins[sub[2]:], atoms, calls,
                     why, key)
    free = [v for v in ins if v.value is None]
    if atom in _ATOMS:
        atoms.add(key)
        return [_atom(atom, free, why)] * n_out
    d = polynomial_rule(eqn, [v.d for v in ins])
    c = _curvature(name, ins, free)
    if d is None or (c == UNKNOWN and all(v.c != UNKNOWN for v in free)):
        why.append(name if d is None else _why(name, ins, free))
        return [_Value(math.inf, UNKNOWN)] * n_out
    return [_Value(x, c) for x in (d if isinstance(d, list) else [d] * n_out)]


def _inside(eqn, ins) -> tuple | None:
    """``(jaxpr, consts, operands to skip)`` that a call, or a ``cond`` on a constant index,
    runs; ``None`` for any other equation."""
    if eqn.primitive.name == "cond" and ins[0].value is not None:
        branches = eqn.params["branches"]
        b = branches[int(np.clip(np.asarray(ins[0].value), 0, len(branches) - 1))]
        return b.jaxpr, b.consts, 1
    sub = call_jaxpr(eqn)
    return None if sub is None else (*sub, 0)


def _curvature(name, ins, free) -> str:
    """The curvature of the non-polynomial part of ``name``'s output."""
    if all(v.c == ZERO for v in free):
        return ZERO
    if name in ("mul", "dot_general", "div") and len(free) == 1:
        k = [v.value for v in ins if v.value is not None]
        if name == "div" and ins[1].value is None:
            return UNKNOWN
        s = _sign(k[0]) if k else 0
        return free[0].c if s > 0 else _FLIP[free[0].c] if s < 0 else UNKNOWN
    if name in _FLIPS:
        flipped = [_FLIP[v.c] if k == len(ins) - 1 else v.c for k, v in enumerate(ins)]
        return _join(flipped)
    return _join(v.c for v in free) if name in _JOIN else UNKNOWN


def _why(name, ins, free) -> str:
    """Why a polynomial primitive's output has no known curvature."""
    if name in ("mul", "dot_general", "div"):
        return (f"{name} of two non-constant values, not both polynomials" if len(free) > 1 else
                "div by a non-constant value" if name == "div" and ins[1].value is None else
                f"{name} by a constant of both signs")
    if name in _JOIN or name in _FLIPS:
        return f"{name} of a convex and a concave value"
    return f"{name} of a value that is not a polynomial"


def _atom(name, free, why) -> _Value:
    """An atom of ``R``: convex or concave by its composition rule, else unknown."""
    curv, increasing = _ATOMS[name]
    if all(v.d <= 1 for v in free) and all(
            v.c == ZERO or (increasing and v.c == curv) for v in free):
        return _Value(0.0, curv)
    degree = max(v.d for v in free)
    why.append(f"{name} of a polynomial of degree {degree:g}" if degree > 1 else
               f"{name} of a {'concave' if curv == CONVEX else 'convex'} value")
    return _Value(0.0, UNKNOWN)


def _jax_logaddexp(eqn) -> bool:
    """Whether a ``custom_jvp_call`` is JAX's own ``logaddexp`` (smooth and convex, though its
    primal is written with a ``max`` and an ``abs``)."""
    info = getattr(getattr(eqn.params.get("call_jaxpr"), "jaxpr", None), "debug_info", None)
    src = str(getattr(info, "func_src_info", "") or "").replace("\\", "/")
    return getattr(info, "func_name", None) == "logaddexp" and "jax/_src/" in src


def _bind(eqn, values) -> list:
    """``eqn`` applied to ``values`` (as ``jax.core.eval_jaxpr`` does)."""
    params = eqn.primitive.get_bind_params(eqn.params)
    subfuns, params = params if isinstance(params, tuple) else ((), params)  # older JAX: a pair
    with eqn.ctx.manager:
        out = eqn.primitive.bind(*subfuns, *values, **params)
    return list(out) if eqn.primitive.multiple_results else [out]


def _evaluate(split: Split, jaxpr, consts, args, path=()) -> list:
    """``jaxpr`` on ``args`` with :attr:`Split.atoms` replaced by zeros, reading inside the
    calls :func:`split` read inside (``path``: those this one is read inside)."""
    env = dict(zip(jaxpr.constvars, consts)) | dict(zip(jaxpr.invars, args))

    def read(v):
        return v.val if isinstance(v, Literal) else env[v]

    for eqn in jaxpr.eqns:
        ins, key = [read(v) for v in eqn.invars], (*path, id(eqn))
        if key in split.atoms:
            outs = [jnp.zeros(v.aval.shape, v.aval.dtype) for v in eqn.outvars]
        elif key in split.calls:
            jaxpr_in, consts_in, skip = split.calls[key]
            outs = _evaluate(split, jaxpr_in, consts_in, ins[skip:], key)
        else:
            outs = _bind(eqn, ins)
        env.update(zip(eqn.outvars, outs))
    return [read(v) for v in jaxpr.outvars]
