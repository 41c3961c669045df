"""The assembled closed loop: plants + (EL_controller) + (AuxSys) + (LagMulti) + (TrackGrad) + (EstAct).

:class:`ClosedLoop` is one pure vector field ``f(t, state, gains)`` over a :class:`LoopState`,
vmapped over agents. It is what :func:`jaxne.rollout` hands to diffrax; beyond the ideal loop,
the jump map of :mod:`jaxne.dynamics.sampling` (:meth:`ClosedLoop.sample`) runs before every step.

The field does only the arithmetic it needs, its structure read once when the loop is built:
each agent's gradient rows of (TrackGrad) only (the nonzero entries of a quadratic game's
model, or reverse passes shared by agents whose costs read disjoint agents:
:mod:`jaxne.dynamics.coalition_gradients`); every Laplacian term as neighbour lists or dense,
per graph (:mod:`jaxne.dynamics.neighbours`); the plant's regressor written out where the plant
gives one (:meth:`jaxne.plants.ELPlant.regressor`); the small contractions of (AuxSys) and
(LagMulti) as products and sums XLA fuses, not matrix products. Measured on ``usv-monotone``
(``python -m benchmarks.profile_field``): the XLA FLOP count and kernels of one evaluation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._game import CoalitionGame
from .._graphs import Graph, validate_graphs
from ..errors import fail
from ..plants.base import ELPlant, inertia_defects, stacked_inertias
from .action_estimation import estimate_actions
from .auxiliary import ne_seeking_auxiliary, own_block
from .coalition_gradients import ColouredGradients, QuadraticRows, full_autodiff, tracker_model
from .controller import adaptive_el_controller
from .gradient_tracking import track_coalition_gradient
from .kernels import once
from .multipliers import coupling_multiplier_consensus, local_multiplier_flow
from .neighbours import NeighbourSums
from .options import LoopOptions
from .realism import Held, Realism, saturate
from .sampling import sample_effects
from .state import Gains, LoopState

__all__ = ["ClosedLoop", "LoopOutputs", "stack_plants"]


def stack_plants(plants, n: int) -> ELPlant:
    """One plant for all agents (broadcast), or ``n`` plants of one class stacked on axis 0."""
    if isinstance(plants, ELPlant):
        return jax.tree.map(lambda a: jnp.broadcast_to(a, (n,) + jnp.shape(a)), plants)
    plants = list(plants)
    if len(plants) != n:
        fail("plants", f"expected one plant or {n} (one per agent), got {len(plants)}",
             "pass a single ELPlant or a list with one per agent")
    kinds = {type(p) for p in plants}
    if len(kinds) != 1 or not isinstance(plants[0], ELPlant):
        fail("plants", f"all plants must be ELPlants of one class, got {sorted(k.__name__ for k in kinds)}",
             "simulate one plant class per run")
    return jax.tree.map(lambda *a: jnp.stack(a), *plants)


def _checked(disturbance, n: int, r: int):
    """``disturbance`` if it is a callable ``d(t)`` returning ``(n, r)`` (checked by tracing it
    once, no computation), else a :class:`ValidationError` naming the argument."""
    fix = (f"pass a callable d(t) -> (n, r) = ({n}, {r}), e.g. jaxne.disturbances.NoDisturbance({n}, {r}) "
           "or Sinusoids(amplitude, frequency, phase) with (n, r, M) arrays")
    if not callable(disturbance):
        fail("disturbance", f"must be a callable d(t), got {type(disturbance).__name__}", fix)
    try:
        out = jax.eval_shape(disturbance, jax.ShapeDtypeStruct((), jnp.float64))
    except Exception as exc:  # noqa: BLE001 - report any tracing failure as bad input
        fail("disturbance", f"calling d(t) at a scalar time t failed with {type(exc).__name__}: "
             f"{str(exc).splitlines()[0] if str(exc) else ''}", fix)
    shape = getattr(out, "shape", None)
    if shape is None or tuple(shape) != (n, r):
        fail("disturbance", f"d(t) must return one r-vector per agent, shape (n, r) = ({n}, {r}), "
             f"got {shape if shape is not None else type(out).__name__}", fix)
    return disturbance


def _sign(kind: str, epsilon: float):
    if kind == "exact":
        return jnp.sign
    return lambda e: jnp.tanh(e / epsilon)


class LoopOutputs(eqx.Module):
    """What the loop computes besides its derivative, at one ``(t, y)``.

    - ``u``: the control inputs of (EL_controller a), EL coordinates, ``(n, r)``;
    - ``e``: the tracking errors ``e = x' - xhat'`` of (EL_controller d), ``(n, r)``;
    - ``tau``: beyond the ideal loop (:class:`jaxne.Realism`), the physical input applied after
      the actuator limits, in the plant's own input coordinates, ``(n, r)``; ``None`` in the
      ideal loop, where it is ``plant.physical_input(x, u)``.
    """

    u: Float[Array, "n r"]
    e: Float[Array, "n r"]
    tau: Float[Array, "n r"] | None = None


class ClosedLoop(eqx.Module):
    """The closed-loop vector field of the paper's algorithm on ``game`` with ``plants``.

    **Arguments:** ``game``; ``plants`` (one :class:`jaxne.plants.ELPlant` or one per agent);
    ``coalition_graphs`` (one undirected connected graph per coalition, local indices);
    ``global_graph`` (strongly connected digraph over all agents); ``disturbance`` (a callable
    ``d(t) -> (n, r)``, physical frame; default none); ``options``
    (:class:`jaxne.dynamics.LoopOptions`: the sign, initial estimates, ``cost_scale``, ...);
    ``realism`` (:class:`jaxne.Realism`: actuator limits, sampled control, lossy sampled
    communication, noisy sensing; default none of them, the ideal loop).

    A pure function of ``(t, y, gains)`` (diffrax's ``f(t, y, args)``): every array it holds
    (plant parameters, disturbance, constraint data) is a pytree leaf, so a loop can be
    vmapped over plants or disturbances (:meth:`with_plant_parameters`,
    :meth:`with_disturbance`) and gains can be traced.
    """

    game: CoalitionGame
    plant: ELPlant
    coalition_graph: Graph
    global_graph: Graph
    disturbance: Callable  # d(t) -> (n, r), its shape checked by tracing it once
    B: jax.Array
    b: jax.Array
    G: jax.Array
    g: jax.Array
    member_index: jax.Array
    member_mask: jax.Array
    own_slot: jax.Array
    tracker: QuadraticRows | ColouredGradients | None
    coalition_sums: NeighbourSums
    global_sums: NeighbourSums
    options: LoopOptions = eqx.field(static=True)
    realism: Realism

    def __init__(self, game: CoalitionGame, plants, coalition_graphs: Sequence[Graph],
                 global_graph: Graph, disturbance=None, options: LoopOptions | None = None,
                 realism: Realism | None = None):
        from ..disturbances import NoDisturbance

        validate_graphs(game, coalition_graphs, global_graph)
        n, r = game.n, game.r
        self.plant = stack_plants(plants, n)
        dof = self.plant.dof
        if dof != r:
            fail("plants", f"the plants have {dof} degrees of freedom but the game's actions have "
                 f"r = {r}", "use plants whose configuration is the agent's action")
        options = LoopOptions() if options is None else options
        if not isinstance(options, LoopOptions):
            fail("options", f"expected a jaxne.LoopOptions, got {type(options).__name__}",
                 "pass options=jaxne.LoopOptions(...)")
        self.options = options
        realism = Realism() if realism is None else realism
        if not isinstance(realism, Realism):
            fail("realism", f"expected a jaxne.Realism, got {type(realism).__name__}",
                 "pass realism=jaxne.Realism(actuators=..., ...)")
        realism.check(r)
        self.realism = realism
        self.game = game
        self.coalition_graph = Graph.disjoint_union(list(coalition_graphs))
        self.global_graph = global_graph
        self.disturbance = NoDisturbance(n, r) if disturbance is None else _checked(disturbance, n, r)
        zeros = lambda *s: jnp.zeros(s)
        self.B = game.local_A if game.local_A is not None else zeros(n, 0, r)
        self.b = game.local_b if game.local_b is not None else zeros(n, 0)
        self.G = game.coupling_A if game.coupling_A is not None else zeros(n, 0, r)
        self.g = game.coupling_b if game.coupling_b is not None else zeros(n, 0)
        m_max = max(game.coalition_sizes)
        idx = np.zeros((n, m_max), dtype=np.int32)
        mask = np.zeros((n, m_max), dtype=bool)
        own = np.zeros(n, dtype=np.int32)
        for members in game.coalitions:
            for j, a in enumerate(members):
                idx[a, : len(members)] = members
                idx[a, len(members):] = a
                mask[a, : len(members)] = True
                own[a] = j
        self.member_index, self.member_mask = jnp.asarray(idx), jnp.asarray(mask)
        self.own_slot = jnp.asarray(own)
        self.tracker = tracker_model(game, idx, mask)
        self.coalition_sums = NeighbourSums.of(self.coalition_graph)
        self.global_sums = NeighbourSums.of(global_graph)

    # ------------------------------------------------------------ compatibility
    sign = property(lambda self: self.options.sign, doc="``options.sign``.")
    epsilon = property(lambda self: self.options.epsilon, doc="``options.epsilon``.")
    adaptation_gain = property(lambda self: self.options.adaptation_gain,
                               doc="``options.adaptation_gain``.")
    cost_scale = property(lambda self: self.options.cost_scale, doc="``options.cost_scale``.")

    @property
    def m_max(self) -> int:
        """Size of the largest coalition (the tracker's padded member axis)."""
        return int(self.member_index.shape[1])

    @property
    def quad_H(self):
        """The stored entries of the game's quadratic model that (TrackGrad) uses (the nonzero
        entries of each agent's coalition rows, or the dense rows), ``None`` when the loop
        takes the gradients by reverse passes (:mod:`jaxne.dynamics.coalition_gradients`)."""
        if not isinstance(self.tracker, QuadraticRows):
            return None
        rows = self.tracker
        return rows.dense if rows.dense is not None else rows.bucket

    # ------------------------------------------------------------ variations
    def with_plant_parameters(self, mu: dict) -> ClosedLoop:
        """The same loop on plants with true parameters ``mu`` (a dict of ``(n,)`` arrays, like
        ``loop.plant.mu``); what Monte Carlo varies. The controller never sees ``mu``."""
        return eqx.tree_at(lambda lo: lo.plant.mu, self, mu)

    def with_disturbance(self, disturbance) -> ClosedLoop:
        """The same loop under another disturbance ``d(t) -> (n, r)``."""
        return eqx.tree_at(lambda lo: lo.disturbance, self, disturbance)

    def with_realism(self, realism: Realism) -> ClosedLoop:
        """The same loop with other :class:`jaxne.Realism` values (of the same structure when
        the initial state is reused: the same effects on, the same delay)."""
        return eqx.tree_at(lambda lo: lo.realism, self, realism)

    # ------------------------------------------------------------ state
    def initial_state(self, x0, xdot0=None) -> LoopState:
        """The initial :class:`LoopState` at plant configuration ``x0`` (and velocity ``xdot0``,
        default 0), with the algorithm's states set by :attr:`options` (``eta0``,
        ``estimates0``, ``mu_hat0``, ``d_hat0``; all zero as in the paper by default).

        Checks that every plant's inertia matrix ``E`` is positive definite at ``x0``. The
        arrays are float64 of fixed shapes, so every rollout from here reuses one compilation.
        """
        o = self.options
        n, r = self.game.n, self.game.r
        x0 = self.game.check_point(x0, "x0")
        xdot0 = jnp.zeros((n, r)) if xdot0 is None else self.game.check_point(xdot0, "xdot0")
        eta = x0 if o.eta0 == "x0" else jnp.zeros((n, r))
        s = jnp.broadcast_to(eta, (n, n, r)) if o.estimates0 == "eta0" else jnp.zeros((n, n, r))
        v = self.plant.num_params // n  # the plant is stacked over agents
        q, p, m = self.B.shape[1], self.G.shape[1], self.m_max
        z = jnp.zeros
        if o.mu_hat0 == "zero":
            mu0 = z((n, v))
        elif o.mu_hat0 == "plant":
            mu0 = jax.vmap(lambda pl: pl.mu_vector())(self.plant)
        else:
            mu0 = jnp.asarray(o.mu_hat0, dtype=float)
            if mu0.shape != (n, v):
                fail("loop.mu_hat0", f"expected shape ({n}, {v}), got {mu0.shape}",
                     "give one parameter vector per agent")
        y = LoopState(x=x0, xdot=xdot0, mu_hat=mu0, d_hat=jnp.full(n, float(o.d_hat0)), eta=eta,
                      theta=z((n, r)), omega=z((n, q)), lam=z((n, p)), rho=z((n, p)),
                      xi=z((n, m, r)), zeta=z((n, m, r)), s=jnp.asarray(s))
        self.check_inertia(y.x)
        y = jax.tree.map(lambda a: jax.device_put(np.asarray(a, dtype=np.float64)), y)
        return y if not self.realism.sampled else eqx.tree_at(
            lambda st: st.held, y, self.initial_held(y), is_leaf=lambda v: v is None)

    def messages(self, y: LoopState) -> dict:
        """What every agent sends (:class:`jaxne.Communication`): its row of ``s`` (with
        ``s_pp = eta_p``) over the global digraph; ``xi``, ``zeta``, ``P_+(lambda)``, ``rho``
        over its coalition's graph."""
        return {"s": y.estimates(), "xi": y.xi, "zeta": y.zeta, "pl": jax.nn.relu(y.lam),
                "rho": y.rho}

    def _arrows(self, name: str):
        return self.global_graph if name == "s" else self.coalition_graph

    def initial_held(self, y: LoopState) -> Held:
        """The held values at ``t0``: no sample taken yet (clocks at -1), zero command and
        noise, every receiver holding its neighbours' initial messages."""
        R, n, r = self.realism, self.game.n, self.game.r
        z = lambda a: jnp.zeros_like(a)
        kw = {}
        clock = {}
        if R.control is not None:
            clock["control"] = jnp.array(-1.0)
            kw.update(tau=z(y.x), dmu=z(y.mu_hat), dd=z(y.d_hat))
        if R.sensing is not None:
            clock["sensing"] = jnp.array(-1.0)
            kw.update(noise_x=jnp.zeros((n, r)), noise_xd=jnp.zeros((n, r)))
        if R.communication is not None:
            clock["communication"] = jnp.array(-1.0)
            msg = self.messages(y)
            kw["received"] = {k: v[self._arrows(k).senders] for k, v in msg.items()}
            D = R.communication.delay + 1
            if D > 1:
                kw["buffer"] = {k: jnp.broadcast_to(v, (D,) + v.shape) for k, v in msg.items()}
        return Held(clock=clock, **kw)

    def check_inertia(self, x) -> None:
        """Raise a :class:`jaxne.errors.ValidationError` naming the agents whose ``E(x)`` is not
        positive definite (the rule of :func:`jaxne.plants.base.inertia_defects`)."""
        defective, w = inertia_defects(stacked_inertias(self.plant, jnp.asarray(x, dtype=float)))
        bad = np.flatnonzero(defective)
        if len(bad):
            fail("plants", f"the inertia matrix E is not positive definite at x0 for agents "
                 f"{bad.tolist()} (smallest eigenvalue {w.min():.4g})",
                 "check the plant parameters (for the USV: erratum 1 makes M symmetric)")

    # ------------------------------------------------------------ the field
    def tracker_inputs(self, estimates, *, exact_autodiff: bool = False, factor=None, eta=None):
        """``dJ_ij(chi_ij)/dx_ik`` on the padded member axis, times ``cost_scale`` (times a
        traced ``factor`` when given, :class:`jaxne.dynamics.FactoredGains`).

        ``estimates``: every agent's estimate ``chi`` ``(n, n, r)`` (row ``a`` is ``chi_a``), or,
        with ``eta`` given, the state's ``s``, whose diagonal is then ``eta`` (not read).
        Computed the way :mod:`jaxne.dynamics.coalition_gradients` chose for this game (the
        nonzero entries of a quadratic model, or reverse passes shared by agents with disjoint
        reads); with ``exact_autodiff=True``, by one reverse pass per agent through its cost.
        """
        c = self.options.cost_scale if factor is None else self.options.cost_scale * factor
        model, s = self.tracker, estimates
        if eta is None:
            eta = jnp.diagonal(estimates, axis1=0, axis2=1).T
        if isinstance(model, QuadraticRows) and not exact_autodiff:
            return c * model(s, eta)
        chi = jnp.where(np.eye(self.game.n, dtype=bool)[..., None], eta[None], s)
        if exact_autodiff or model is None:
            return c * full_autodiff(self.game.cost, chi, self.member_index, self.member_mask)
        assert isinstance(model, ColouredGradients)  # QuadraticRows returned above either way
        return c * model(self.game.cost, chi)

    def field_and_outputs(self, t, y: LoopState, gains: Gains) -> tuple[LoopState, LoopOutputs]:
        """``(dy/dt, outputs)`` at ``(t, y)`` in one evaluation: every block of the paper.

        The consensus terms use the neighbours' live values, or under lossy sampled
        communication (:class:`jaxne.Communication`) the ones their receivers hold
        (``y.held.received``)."""
        R = self.realism
        if R.ideal or R.communication is None:
            received = None
        else:
            assert y.held is not None  # initial_state holds a Held for every sampled loop
            received = y.held.received
        return self._field(t, y, gains, received)

    def _field(self, t, y: LoopState, gains: Gains, received: dict | None):
        """``(dy/dt, outputs)`` with the neighbours' values in the consensus terms (LagMulti),
        (TrackGrad), (EstAct) taken from ``received`` (per arrow, as
        :class:`jaxne.dynamics.realism.Held` holds them), live where it is ``None``; then
        (EL_controller) and (EL_Sys), ideal or beyond (:meth:`_ideal_plants`,
        :meth:`_realistic_plants`)."""
        pair = lambda a, b: None if received is None else (received[a], received[b])
        S = y.estimates()
        grad_in = self.tracker_inputs(y.s, eta=y.eta, factor=gains.loop_factor("cost_scale"))
        deta, dtheta = self._auxiliary(y, gains)
        domega = local_multiplier_flow(y.eta, y.theta, y.omega, self.B, self.b)
        dlam, drho = coupling_multiplier_consensus(y.eta, y.lam, y.rho, self.G, self.g,
                                                   self.coalition_sums, gains.sigma,
                                                   pair("pl", "rho"))
        dxi, dzeta = track_coalition_gradient(y.xi, y.zeta, grad_in, self.coalition_sums,
                                              gains.beta, pair("xi", "zeta"))
        ds = estimate_actions(S, self.global_sums, gains.kappa,
                              None if received is None else received["s"])
        plants = self._ideal_plants if self.realism.ideal else self._realistic_plants
        xdd, dmu, dd, held_rate, out = plants(t, y, dtheta, gains)
        # each computed derivative in one kernel: a solver reads it twice or more (Heun's second
        # stage and its update), and XLA would otherwise recompute it inside every reader
        xdd, dmu, dd, dtheta, domega, dlam, drho, dxi, dzeta, ds = once(
            (xdd, dmu, dd, dtheta, domega, dlam, drho, dxi, dzeta, ds))
        dy = LoopState(x=y.xdot, xdot=xdd, mu_hat=dmu, d_hat=dd, eta=deta, theta=dtheta,
                       omega=domega, lam=dlam, rho=drho, xi=dxi, zeta=dzeta, s=ds, held=held_rate)
        return dy, out

    def _ideal_plants(self, t, y: LoopState, dtheta, gains: Gains):
        """The ideal loop's (EL_controller) on the true state and (EL_Sys) driven by its EL
        input ``u``: ``(x'', mu_hat', d_hat', None, outputs)`` (no held values)."""
        sign, adaptation = self._sign_and_adaptation(gains)

        def agent(plant, x, xd, eta, theta, dth, mu_hat, d_hat, d, frame):
            u, dmu, dd, e = adaptive_el_controller(plant, x, xd, eta, theta, dth, mu_hat, d_hat,
                                                   gains.gamma, sign, adaptation, frame=frame)
            return plant.acceleration(x, xd, u, d, frame=frame), u, dmu, dd, e

        d = self.disturbance(t)
        xdd, u, dmu, dd, e = jax.vmap(agent)(self.plant, y.x, y.xdot, y.eta, y.theta, dtheta,
                                             y.mu_hat, y.d_hat, d, self._frame(y.x))
        return xdd, dmu, dd, None, LoopOutputs(u=u, e=e)

    def _frame(self, x):
        """Every plant's :meth:`~jaxne.plants.ELPlant.frame` at ``x``, computed once
        (:func:`~jaxne.dynamics.kernels.once`: the USV's heading polynomial in one kernel)."""
        return once(jax.vmap(lambda plant, xa: plant.frame(xa))(self.plant, x))

    def _auxiliary(self, y: LoopState, gains: Gains):
        """(AuxSys) for every agent: ``(eta', vartheta')``."""
        xi_own = own_block(y.xi, self.own_slot)
        return jax.vmap(ne_seeking_auxiliary, in_axes=(0,) * 8 + (None,))(
            y.eta, y.theta, xi_own, y.lam, y.omega, self.B, self.b, self.G, gains.alpha)

    def _sign_and_adaptation(self, gains: Gains):
        o = self.options
        f_eps, f_ad = gains.loop_factor("epsilon"), gains.loop_factor("adaptation_gain")
        sign = _sign(o.sign, o.epsilon if f_eps is None else o.epsilon * f_eps)
        return sign, (o.adaptation_gain if f_ad is None else o.adaptation_gain * f_ad)

    def _command(self, y: LoopState, dtheta, gains: Gains):
        """(EL_controller) on what the controller measures (``x``, ``x'`` plus the held sensing
        noise): ``(tau_command, mu_hat', d_hat', e)``, ``tau`` in the plants' input coordinates,
        the adaptive rates zeroed where anti-windup holds them."""
        h, R = y.held, self.realism
        x, xd = y.x, y.xdot
        if R.sensing is not None:
            # initial_state holds a Held with the noise for every loop with sensing
            assert h is not None and h.noise_x is not None and h.noise_xd is not None
            x, xd = x + h.noise_x, xd + h.noise_xd
        sign, adaptation = self._sign_and_adaptation(gains)

        def agent(plant, x, xd, eta, theta, dth, mu_hat, d_hat, frame):
            u, dmu, dd, e = adaptive_el_controller(plant, x, xd, eta, theta, dth, mu_hat, d_hat,
                                                   gains.gamma, sign, adaptation, frame=frame)
            return plant.physical_input(x, u, frame=frame), dmu, dd, e

        tau, dmu, dd, e = jax.vmap(agent)(self.plant, x, xd, y.eta, y.theta, dtheta, y.mu_hat,
                                          y.d_hat, self._frame(x))
        A = R.actuators
        if A is not None and A.anti_windup:  # conditional integration
            free = ~jnp.any(jnp.abs(tau) > A.limit, axis=-1)
            dmu, dd = jnp.where(free[:, None], dmu, 0.0), jnp.where(free, dd, 0.0)
        return tau, dmu, dd, e

    def _realistic_plants(self, t, y: LoopState, dtheta, gains: Gains):
        """(EL_controller) and (EL_Sys) beyond the ideal loop (:mod:`jaxne.dynamics.realism`):
        the held or live command through the actuator limits, in the plants' input
        coordinates: ``(x'', mu_hat', d_hat', held', outputs)``, ``held'`` zero."""
        R, h = self.realism, y.held
        tau, dmu, dd, e = self._command(y, dtheta, gains)
        if R.control is not None:  # zero-order hold of the sampled controller
            assert h is not None and h.tau is not None  # held by every loop with sampled control
            tau, dmu, dd = h.tau, h.dmu, h.dd
        if R.actuators is not None:
            tau = saturate(tau, R.actuators)
        d = self.disturbance(t)

        def plant_step(plant, x, xd, tau_a, d_a, frame):
            u = plant.input_map(x) @ tau_a
            return plant.acceleration(x, xd, u, d_a, frame=frame), u

        xdd, u = jax.vmap(plant_step)(self.plant, y.x, y.xdot, tau, d, self._frame(y.x))
        held_rate = None if h is None else jax.tree.map(jnp.zeros_like, h)
        return xdd, dmu, dd, held_rate, LoopOutputs(u=u, e=e, tau=tau)

    def sample(self, t, y: LoopState, gains: Gains, h) -> LoopState:
        """The discrete update at time ``t`` (``h``: the step): every sampled effect whose sample
        instant is due takes its sample (sensing, then communication, then control), the rest
        of the state unchanged. The identity for the ideal loop. What a rollout applies before
        every step (:class:`jaxne.Substepped`); the jump map of
        :mod:`jaxne.dynamics.sampling`."""
        return sample_effects(self, t, y, gains, h)

    def __call__(self, t, y: LoopState, gains: Gains) -> LoopState:
        """The vector field ``dy/dt`` (diffrax signature ``f(t, y, args)``)."""
        return self.field_and_outputs(t, y, gains)[0]

    def outputs(self, t, y: LoopState, gains: Gains) -> LoopOutputs:
        """The controls ``u`` and tracking errors ``e`` at ``(t, y)`` (:class:`LoopOutputs`)."""
        return self.field_and_outputs(t, y, gains)[1]

    def controls(self, t, y: LoopState, gains: Gains):
        """``(u, e)`` at ``(t, y)``, ``(n, r)`` each (the tuple form of :meth:`outputs`)."""
        out = self.outputs(t, y, gains)
        return out.u, out.e
