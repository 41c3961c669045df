"""The sampled effects' jump map: what happens at a sample instant, between two flows of the field.

The paper's loop is continuous and has no such map (hence no label). Three of the departures
from it in :mod:`jaxne.dynamics.realism` act only at sample instants ``k T``:

- noisy **sensing** (:class:`jaxne.Sensing`): a fresh draw of the noise on the ``x`` and ``x'``
  the controller measures;
- lossy sampled **communication** (:class:`jaxne.Communication`): every agent sends its
  messages (:meth:`ClosedLoop.messages`), a ring buffer delays them by ``delay`` periods, and
  each arrow delivers its packet with probability ``1 - dropout`` (a lost one leaves the
  receiver with the last value it got);
- sampled-data **control** (:class:`jaxne.Control`): (EL_controller) runs on the state it
  measures then, and its physical command and adaptive rates are held until the next sample.

(Actuator limits are not sampled: they act inside the field.) What the effects hold lives in
the state (:class:`jaxne.dynamics.realism.Held`, with zero derivative), so the loop stays one
pure vector field that diffrax integrates; this map changes only ``y.held``. A rollout applies
it before every fixed step (:class:`jaxne.Substepped`'s ``jump``). An effect takes its sample
when the step's nearest sample index (:func:`~jaxne.dynamics.realism.sample_index`) is past the
last one it took, and its random draws are keyed by that index
(:func:`~jaxne.dynamics.realism.draw_key`): the same however a horizon is chunked. The order
at one instant is sensing, communication, control, so that the controller measures with the
noise drawn at that instant.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..errors import fail
from .realism import Communication, Held, Realism, Sensing, draw_key, sample_index
from .state import Gains, LoopState

__all__ = ["sample_effects"]


def sample_effects(loop, t: Float[Array, ""], y: LoopState, gains: Gains,
                   h: Float[Array, ""]) -> LoopState:
    """The jump map at time ``t`` (``h``: the step): every sampled effect whose sample instant
    is due takes its sample (sensing, then communication, then control), the rest of the state
    unchanged. The identity for a loop with no sampled effect (the ideal loop).

    ``loop`` is the :class:`jaxne.dynamics.ClosedLoop` (not imported here: it imports this
    module); its realism, graphs, messages and controller are what the samples use. What
    :meth:`jaxne.dynamics.ClosedLoop.sample` does; see the module docstring.
    """
    R = loop.realism
    if not R.sampled:
        return y
    held = y.held
    if held is None:  # a state built for a loop without sampled effects
        fail("y.held", "the state holds no sampled values, but the loop has sampled effects",
             "build the state with this loop's initial_state(x0)")
    if R.sensing is not None:
        held = _due(t, h, "sensing", _sensing_period(R, h),
                    lambda hd, k: _sense(R.sensing, R.stream, hd, k), held)
    if R.communication is not None:
        held = _due(t, h, "communication", R.communication.period,
                    lambda hd, k: _communicate(loop, y, hd, k), held)
    if R.control is not None:
        y_now = eqx.tree_at(lambda st: st.held, y, held)
        held = _due(t, h, "control", R.control.period,
                    lambda hd, k: _control(loop, y_now, gains, hd, k), held)
    return eqx.tree_at(lambda st: st.held, y, held)


def _due(t, h, name: str, period, update, held: Held) -> Held:
    """``update(held, k)`` if sample ``k`` (the one nearest ``t``) of effect ``name`` is due,
    that is, later than the last one it took; else ``held`` unchanged."""
    k = sample_index(t, period, h)
    return jax.lax.cond(k > held.clock[name], lambda a: update(a, k), lambda a: a, held)


def _sensing_period(R: Realism, h):
    """The sensing period: its own, else the control period when control is sampled, else
    every step ``h``."""
    sn = R.sensing
    assert sn is not None  # called only when sensing is on
    if sn.period is not None:
        return sn.period
    return R.control.period if R.control is not None else h


def _sense(sn: Sensing, stream, held: Held, k) -> Held:
    """Sample ``k`` of the sensing noise: fresh Gaussian draws on ``x`` and ``x'``."""
    k1, k2 = jax.random.split(draw_key(sn.seed, stream, k))
    assert held.noise_x is not None  # ClosedLoop.initial_held sets it when sensing is on
    shape = held.noise_x.shape
    return eqx.tree_at(lambda a: (a.noise_x, a.noise_xd, a.clock), held,
                       (jax.random.normal(k1, shape) * sn.noise,
                        jax.random.normal(k2, shape) * sn.noise_rate,
                        held.clock | {"sensing": k}))


def _communicate(loop, y: LoopState, held: Held, k) -> Held:
    """Sample ``k`` of the communication: send, delay, lose, hold."""
    cm = loop.realism.communication
    msg = loop.messages(y)  # inside the branch: computed only when a sample is due
    buf, sent = _delayed(cm, held.buffer, msg, k)
    arrive = _arrivals(loop, cm, k)
    rec = {}
    assert held.received is not None  # ClosedLoop.initial_held sets it when communication is on
    for n_, v in sent.items():
        ok = arrive["s" if n_ == "s" else "coalition"]
        new = v[loop._arrows(n_).senders]
        rec[n_] = jnp.where(ok.reshape((-1,) + (1,) * (new.ndim - 1)), new, held.received[n_])
    return eqx.tree_at(lambda a: (a.received, a.buffer, a.clock), held,
                       (rec, buf, held.clock | {"communication": k}),
                       is_leaf=lambda v: v is None)


def _delayed(cm: Communication, buf, msg: dict, k) -> tuple[dict | None, dict]:
    """``(buffer, sent)``: with a delay ``d``, this period's messages pushed into the ring
    buffer and the ones ``d`` periods old delivered; without, ``(None, msg)``."""
    if buf is None:
        return buf, msg
    D = cm.delay + 1
    slot = jnp.mod(k, D).astype(jnp.int32)
    buf = {n_: b.at[slot].set(msg[n_]) for n_, b in buf.items()}
    old = jnp.mod(k - cm.delay, D).astype(jnp.int32)
    return buf, {n_: b[old] for n_, b in buf.items()}


def _arrivals(loop, cm: Communication, k) -> dict:
    """Whether each arrow delivers its packet in period ``k`` (probability ``1 - dropout``,
    independent draws): ``{"s": (E_g,), "coalition": (E_c,)}`` booleans."""
    key = draw_key(cm.seed, loop.realism.stream, k)
    keys = {"s": jax.random.fold_in(key, 0), "coalition": jax.random.fold_in(key, 1)}
    arrive = {}
    for which, graph in (("s", loop.global_graph), ("coalition", loop.coalition_graph)):
        E = graph.senders.shape[0]
        arrive[which] = jax.random.uniform(keys[which], (E,)) >= cm.dropout
    return arrive


def _control(loop, y: LoopState, gains: Gains, held: Held, k) -> Held:
    """Sample ``k`` of the controller: (EL_controller) on the state measured now (with the
    held noise), its command and adaptive rates held until the next sample."""
    _, dtheta = loop._auxiliary(y, gains)
    tau, dmu, dd, _ = loop._command(y, dtheta, gains)
    return eqx.tree_at(lambda a: (a.tau, a.dmu, a.dd, a.clock), held,
                       (tau, dmu, dd, held.clock | {"control": k}))
