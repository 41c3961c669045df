"""A :class:`Problem`: everything a verb needs (game, plants, graphs, x0, gains, options), and
:func:`simulate`, the rollout of a Problem (or of its parts) in checked chunks.

Every verb (:func:`jaxne.simulate`, ``jaxne run``, :func:`jaxne.montecarlo`,
:func:`jaxne.tune`, the benchmarks) takes a Problem. The USV confrontation is one builder of
it (:func:`jaxne.scenarios.load` on a ``kind = "usv-confrontation"`` file); a user's own
function is another (``kind = "python"``, ``build = "FILE.py:FUNCTION"``), or build one in
Python directly::

    problem = jaxne.Problem(game, TwoLinkArm(), [red, blue], ring, np.zeros((5, 2)),
                            loop=jaxne.LoopOptions(eta0="x0", mu_hat0="plant"), t1=60.0)
    loop, y0 = problem.build()          # the pure vector field and its initial state
    traj = problem.simulate()           # chunks, progress bar, fault flags
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import equinox as eqx
import numpy as np

from ._graphs import Graph, validate_graphs
from ._options import SimulationOptions, as_gains, as_options, check_horizon, default_options
from ._simulate import simulate_loop
from ._trajectory import Trajectory
from .dynamics import ClosedLoop, Gains, LoopOptions, LoopState, Realism
from .errors import fail
from .plants.base import ELPlant

if TYPE_CHECKING:
    from ._game import CoalitionGame

__all__ = ["Problem", "Scene", "simulate"]


class Scene(eqx.Module):
    """What the figures draw besides the trajectories (all optional, plane coordinates).

    - ``box``: ``(x_min, x_max, y_min, y_max)``, a rectangle (the USV battlefield);
    - ``centres``: one ``(x, y)`` point per coalition (command centres);
    - ``lines``: one ``(line, limit)`` pair of vertical lines per coalition (supply line, and
      the mean-x limit its coupling constraint sets);
    - ``coalition_names``: one name per coalition for legends (default ``coalition 1``, ...);
    - ``heading``: the index of the coordinate of ``x`` that is a heading angle in radians
      (the USV's 2), drawn in ``headings.png``; ``None``: no heading figure;
    - ``roles``: one role name per agent (the USV's ``"intruder"`` / ``"defender"``), drawn with
      a marker of its own and named in the legend; ``None``: no roles.
    """

    box: tuple | None = None
    centres: tuple | None = None
    lines: tuple | None = None
    coalition_names: tuple | None = None
    heading: int | None = None
    roles: tuple | None = None


class Problem(eqx.Module):
    """A closed-loop problem any verb accepts.

    **Arguments:** ``game`` (:class:`jaxne.CoalitionGame`); ``plants`` (one
    :class:`jaxne.plants.ELPlant` or one per agent); ``coalition_graphs`` (one
    :class:`jaxne.Graph` per coalition); ``global_graph`` (the strongly connected digraph);
    ``x0`` ``(n, r)``; keyword: ``gains`` (:class:`jaxne.Gains`, default the paper's),
    ``loop`` (:class:`jaxne.LoopOptions`), ``options`` (:class:`jaxne.SimulationOptions`;
    default Heun at ``dt = 1e-3`` for the exact sgn, Tsit5 for tanh; ``gains`` and ``options``
    may be dicts of some of their fields, replacing those of the defaults),
    ``disturbance`` (``d(t) -> (n, r)``, default none), ``name``, ``description``, ``t1``
    (default horizon, s), ``scene`` (:class:`Scene`, for figures), ``config`` (the resolved
    scenario tables when loaded from TOML, for reports), ``source`` (where it came from),
    ``sampling`` (a :class:`jaxne.montecarlo.MCConfig`: how Monte Carlo and tuning draw this
    problem's random disturbances and plants; ``None``: the defaults), ``realism``
    (:class:`jaxne.Realism`: actuator limits, sampled control, lossy sampled communication,
    noisy sensing; default none, the ideal loop).

    Checked when built: types, ``x0``'s shape, ``t1 > 0``, the graphs (Assumption 4).
    """

    game: CoalitionGame
    plants: ELPlant | Sequence[ELPlant]
    coalition_graphs: list[Graph]
    global_graph: Graph
    x0: np.ndarray
    gains: Gains = eqx.field(default_factory=Gains)
    loop: LoopOptions = eqx.field(default_factory=LoopOptions)
    # None or a dict of some fields when given: __post_init__ makes it a SimulationOptions
    options: SimulationOptions = eqx.field(default=None)
    disturbance: Callable | None = None
    name: str = "problem"
    description: str = ""
    t1: float = 60.0
    scene: Scene = eqx.field(default_factory=Scene)
    config: dict | None = None
    source: dict | None = None
    sampling: object = None
    realism: Realism = eqx.field(default_factory=Realism)

    def __post_init__(self):
        if isinstance(self.gains, dict):  # a dict of gain names: the paper's gains, replaced
            self.gains = as_gains(self.gains, name="problem.gains")
        if isinstance(self.options, dict) or self.options is None:
            # the solver that suits the sign (Heun for sgn, Tsit5 for tanh), fields replaced
            base = default_options(self.loop) if isinstance(self.loop, LoopOptions) else SimulationOptions()
            self.options = as_options(self.options, base, "problem.options")

    def __check_init__(self):
        from ._game import CoalitionGame

        if not isinstance(self.game, CoalitionGame):
            fail("problem.game", f"expected a jaxne.CoalitionGame, got {type(self.game).__name__}",
                 "build the game with jaxne.CoalitionGame(...)")
        for field, cls in (("gains", Gains), ("loop", LoopOptions), ("options", SimulationOptions),
                           ("scene", Scene), ("realism", Realism)):
            v = getattr(self, field)
            if not isinstance(v, cls):
                fail(f"problem.{field}", f"expected a jaxne.{cls.__name__}, got {type(v).__name__}",
                     f"pass {field}=jaxne.{cls.__name__}(...)")
        check_horizon(self.t1, "problem.t1")
        if not isinstance(self.name, str) or not self.name:
            fail("problem.name", f"must be a non-empty string, got {self.name!r}", "name the problem")
        self.game.check_point(self.x0, "x0")
        validate_graphs(self.game, self.coalition_graphs, self.global_graph)
        self.realism.check(self.game.r, self.options.dt)
        if self.realism.sampled and self.options.solver == "tsit5":
            fail("simulation.solver", "sampled effects (control, communication, sensing) need a "
                 "fixed-step solver, got 'tsit5'", "set simulation.solver = 'heun' (or 'euler')")

    # ------------------------------------------------------------------ verbs
    def build(self, *, loop: LoopOptions | None = None, disturbance=None) -> tuple[ClosedLoop, LoopState]:
        """``(ClosedLoop, LoopState)``: the pure vector field and its initial state at ``x0``
        (``loop``/``disturbance`` override the problem's for this build)."""
        cl = ClosedLoop(self.game, self.plants, self.coalition_graphs, self.global_graph,
                        self.disturbance if disturbance is None else disturbance,
                        self.loop if loop is None else loop, self.realism)
        return cl, cl.initial_state(self.x0)

    def replace(self, **changes) -> Problem:
        """A copy with some fields changed (``problem.replace(t1=10.0, gains=...)``); a
        :class:`LoopOptions` field name (``sign``, ``cost_scale``, ...) changes ``loop``; a dict
        for ``gains`` or ``options`` changes only the fields it names."""
        loop_keys = {f.name for f in dataclasses.fields(LoopOptions)}
        lo = {k: changes.pop(k) for k in list(changes) if k in loop_keys}
        if isinstance(changes.get("gains"), dict):  # a dict replaces some of this problem's gains
            changes["gains"] = as_gains(changes["gains"], self.gains, "problem.gains")
        if isinstance(changes.get("options"), dict):
            changes["options"] = as_options(changes["options"], self.options, "problem.options")
        if lo:
            changes["loop"] = dataclasses.replace(changes.get("loop", self.loop), **lo)
        return dataclasses.replace(self, **changes)

    def with_setting(self, key: str, value) -> Problem:
        """A copy with one dotted setting changed, as ``--set`` names it: ``gains.NAME`` or a
        setting of the loop beyond the ideal model (``communication.dropout``,
        ``actuators.limit``, ``control.period``, ``sensing.noise``, ...:
        :func:`jaxne.dynamics.realism.with_setting`). What a sweep varies."""
        from .dynamics.realism import with_setting

        table, _, field = key.partition(".")
        if table == "gains":
            return self.replace(gains={field: value})
        return fitted_schedule(self.replace(realism=with_setting(self.realism, key, value,
                                                                 r=self.game.r, dt=self.options.dt)),
                               (key,))

    def simulate(self, *, t1: float | None = None, gains: Gains | None = None, x_star=None,
                 progress: bool = True, options: SimulationOptions | None = None,
                 disturbance=None, **loop_changes) -> Trajectory:
        """Simulate this problem (see :func:`jaxne.simulate`); ``loop_changes`` are
        :class:`LoopOptions` fields (``sign="tanh"``, ...) for this run only."""
        pr = self.replace(**loop_changes) if loop_changes else self
        if options is None and "sign" in loop_changes and pr.loop.sign != self.loop.sign:
            options = default_options(pr.loop, pr.options)
        loop, y0 = pr.build(disturbance=disturbance)
        return simulate_loop(loop, y0, as_gains(gains, self.gains), self.t1 if t1 is None else t1,
                             options=as_options(options, pr.options), x_star=x_star,
                             progress=progress)

    # ------------------------------------------------------------- reports
    def simulation_choices(self) -> dict:
        """The numerical and modelling options of this problem, as reported in ``summary.json``."""
        o = self.options
        lo = self.loop.to_dict()
        return {"solver": o.solver, "dt": o.dt, "rtol": o.rtol, "atol": o.atol,
                "save_every": o.save_every, "chunks": o.chunks,
                **({"dt_after": [list(p) for p in o.dt_after]} if o.dt_after else {}), **lo,
                "epsilon": lo["epsilon"] if lo["sign"] == "tanh" else None, "t1": self.t1,
                "realism": self.realism.to_dict()}

    # ----------------------------------------------- the old Scenario's names
    @property
    def raw(self) -> dict:
        """The resolved scenario tables (the old ``Scenario.raw``), ``{}`` when not from TOML."""
        return self.config or {}

    sign = property(lambda self: self.loop.sign, doc="``loop.sign``.")
    epsilon = property(lambda self: self.loop.epsilon, doc="``loop.epsilon``.")
    eta0 = property(lambda self: self.loop.eta0, doc="``loop.eta0``.")
    estimates0 = property(lambda self: self.loop.estimates0, doc="``loop.estimates0``.")
    mu_hat0 = property(lambda self: self.loop.mu_hat0, doc="``loop.mu_hat0``.")
    d_hat0 = property(lambda self: self.loop.d_hat0, doc="``loop.d_hat0``.")
    adaptation_gain = property(lambda self: self.loop.adaptation_gain, doc="``loop.adaptation_gain``.")
    cost_scale = property(lambda self: self.loop.cost_scale, doc="``loop.cost_scale``.")


_LOOP_KEYS = tuple(f.name for f in dataclasses.fields(LoopOptions))

#: Settings that change what a step schedule was chosen for: its step, its solver.
_SCHEDULE_FOR = ("simulation.dt", "simulation.solver")
#: The tables of the sampled effects (:class:`jaxne.Realism`'s control, communication, sensing).
_SAMPLED_TABLES = ("control", "communication", "sensing")


def fitted_schedule(problem: Problem, keys) -> Problem:
    """``problem`` without its step schedule (``options.dt_after``, e.g. the one
    ``usv-monotone`` ships) when the dotted settings ``keys`` (``--set``'s, or
    :meth:`Problem.with_setting`'s) change what it was chosen for: the step or the solver
    (``--set simulation.dt=2.5e-4`` means that step throughout, not the file's coarser steps
    later), or a sampled effect they turn on (``control.period``, whose instants are counted in
    steps of ``dt``). A schedule the settings set themselves (``simulation.dt_after``) is kept,
    and refused with a sampled effect, as in a file that writes both."""
    o = problem.options
    if not o.dt_after or "simulation.dt_after" in keys:
        return problem
    sampled = problem.realism.sampled and any(k.split(".")[0] in _SAMPLED_TABLES for k in keys)
    if not (sampled or any(k in keys for k in _SCHEDULE_FOR)):
        return problem
    config = problem.config
    if config and "simulation" in config:
        config = {**config, "simulation": {k: v for k, v in config["simulation"].items()
                                           if k != "dt_after"}}
    return problem.replace(options=dataclasses.replace(o, dt_after=()), config=config)



#: The keywords of :func:`simulate` besides its own: what a run may change.
_CHANGES = ("disturbance", "loop", "saveat", "xdot0")
#: The first release's positional parts, in order (:func:`simulate`'s second form).
_PARTS = ("plants", "coalition_graphs", "global_graph", "x0", "t1")


def simulate(problem=None, *parts, t1: float | None = None, gains: Gains | None = None,
             options: SimulationOptions | None = None, x_star=None, progress: bool = True,
             **changes) -> Trajectory:
    """Simulate the paper's distributed algorithm.

    Either ``simulate(problem, t1=None, ...)`` with a :class:`jaxne.Problem` (``t1`` may be
    the second positional argument), or the first release's parts:
    ``simulate(game, plants, coalition_graphs, global_graph, x0, t1, ...)`` (each may also be
    given by name, the game as ``game=``).

    **Arguments:** ``t1`` horizon (s; default the problem's); ``gains`` (:class:`jaxne.Gains`,
    or a dict of some gains replacing the problem's or the paper's); ``options``
    (:class:`SimulationOptions`, or a dict of some of its fields replacing the defaults);
    ``x_star`` (``(n, r)``, checked; enables the divergence test on the error); ``progress`` (a
    tqdm bar over chunks). ``changes``, for this run only: ``disturbance`` (``d(t) -> (n, r)``,
    default the problem's, none for the parts; its shape is checked); ``loop``
    (:class:`jaxne.LoopOptions`); ``saveat`` (seconds between saved states, overrides
    ``options.save_every``); ``xdot0``; and :class:`LoopOptions` fields as keywords
    (``sign="tanh"``, ``eta0="x0"``, ...; the first release's way, still accepted).

    **Returns:** a :class:`Trajectory`.
    """
    if "game" in changes:
        if problem is not None:
            fail("game", "given twice (by position and by name)", "pass the game once")
        problem = changes.pop("game")
    if problem is None:
        fail("simulate", "nothing to simulate", "pass a jaxne.Problem, or a game and its parts: "
             "simulate(game, plants, coalition_graphs, global_graph, x0, t1)")
    named = {k: changes.pop(k) for k in _PARTS if k in changes}
    if isinstance(problem, Problem) and set(named) - {"t1"}:
        k = sorted(set(named) - {"t1"})[0]
        fail(k, "is a part of the parts form, not used with a jaxne.Problem",
             f"change it on the problem: simulate(problem.replace({k}=...))")
    form = ("t1",) if isinstance(problem, Problem) else _PARTS
    if len(parts) > len(form):
        fail("simulate", f"takes a problem and t1, or a game and {len(_PARTS)} parts, got "
             f"{1 + len(parts)} positional arguments", "simulate(problem, t1) or simulate(game, "
             "plants, coalition_graphs, global_graph, x0, t1)")
    named.update(zip(form, parts))
    if "t1" in named:
        if t1 is not None:
            fail("t1", "given twice (by position and by name)", "pass t1 once")
        t1 = named.pop("t1")
    run = {"gains": gains, "options": options, "x_star": x_star, "progress": progress,
           **{k: changes.pop(k, None) for k in _CHANGES}}
    _check_changes(run["saveat"], changes)
    if isinstance(problem, Problem):
        return _simulate_problem(problem, t1, run, changes)
    return _simulate_parts(problem, named, t1, run, changes)


def _check_changes(saveat, loop_options: dict) -> None:
    unknown = sorted(set(loop_options) - set(_LOOP_KEYS))
    if unknown:
        own = ["t1", "gains", "options", "x_star", "progress", *_CHANGES]
        fail(unknown[0], "unknown keyword argument",
             f"use one of simulate's {own}, a part of the parts form {list(_PARTS[:4])}, or a "
             f"LoopOptions field {list(_LOOP_KEYS)}")
    if saveat is not None and (isinstance(saveat, bool) or not isinstance(saveat, (int, float))
                               or not (math.isfinite(saveat) and saveat > 0)):
        fail("saveat", f"must be a finite positive number of seconds, got {saveat!r}",
             "pass saveat > 0")


def _simulate_problem(problem: Problem, t1, run: dict, loop_options: dict) -> Trajectory:
    """:func:`simulate` of a problem with the changes ``run`` and ``loop_options``."""
    pr = problem.replace(**loop_options) if loop_options else problem
    if run["loop"] is not None:
        pr = pr.replace(loop=run["loop"])
    opts = _run_options(run, default_options(pr.loop, pr.options) if "sign" in loop_options
                        else pr.options)
    lp, y = pr.build(disturbance=run["disturbance"])
    if run["xdot0"] is not None:
        y = lp.initial_state(pr.x0, run["xdot0"])
    return simulate_loop(lp, y, as_gains(run["gains"], pr.gains), pr.t1 if t1 is None else t1,
                         options=opts, x_star=run["x_star"], progress=run["progress"])


def _simulate_parts(game, parts: dict, t1, run: dict, loop_options: dict) -> Trajectory:
    """:func:`simulate` of the first release's parts (by name in ``parts``)."""
    t1 = check_horizon(t1)
    missing = [k for k in _PARTS[:4] if parts.get(k) is None]
    if missing:
        fail(missing[0], "missing", "pass a jaxne.Problem, or every part: simulate(game, plants, "
             "coalition_graphs, global_graph, x0, t1)")
    lo = dataclasses.replace(run["loop"] or LoopOptions(), **loop_options)
    lp = ClosedLoop(game, parts["plants"], parts["coalition_graphs"], parts["global_graph"],
                    run["disturbance"], lo)
    y = lp.initial_state(parts["x0"], run["xdot0"])
    return simulate_loop(lp, y, as_gains(run["gains"]), t1, options=_run_options(run, default_options(lo)),
                         x_star=run["x_star"], progress=run["progress"])


def _run_options(run: dict, base: SimulationOptions) -> SimulationOptions:
    """The run's ``options`` over ``base`` (a dict replaces some fields), with its ``saveat``."""
    opts = as_options(run["options"], base)
    return opts if run["saveat"] is None else dataclasses.replace(opts, save_every=float(run["saveat"]))
