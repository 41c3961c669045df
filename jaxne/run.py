"""``jaxne run``: analyse a problem, simulate it, summarise, write figures and summary.json.

The verb as two steps, the same from Python and from the command line: :func:`compute` (on any
:class:`jaxne.Problem`: :func:`analyse` the reference NE and its certificate, Assumptions 1-4
and Theorem 1's bounds before any simulation; simulate; :func:`summarise` what the run did)
returns a :class:`RunResult`, and :func:`write` puts its trajectory, figures and
``summary.json`` into a folder. :func:`run_scenario` does both and prints :func:`report`.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import time
from typing import TYPE_CHECKING

import jax
import numpy as np

from . import metrics
from ._options import check_fixed_step, check_horizon, check_saved_size
from ._simulate import simulate_loop
from .equilibrium import _theory as theory
from .equilibrium._assumptions import check_assumptions, slater_margins
from .equilibrium._certificate import certify
from .equilibrium._oracle import solve_ne
from .errors import JaxneError
from .io._files import RUN_MARKER, atomic_write_json, check_replaceable, output_folder, staged_folder
from .io._provenance import Phases, provenance
from .plants import ELPlant

if TYPE_CHECKING:
    from ._problem import Problem
    from ._trajectory import Trajectory

__all__ = ["RunResult", "compute", "write"]


TRAJECTORY_FILE = "trajectory.nc"


def time_to(ts, err, threshold: float) -> float | None:
    """:func:`jaxne.metrics.time_to` of one curve as a float, ``None`` when never reached."""
    v = float(metrics.time_to(ts, err, threshold))
    return None if np.isnan(v) else v


#: the verdicts :func:`classify` returns (README "Verdicts" defines each)
VERDICTS = ("settled at the NE", "settled", "converging", "drifting", "oscillating", "diverged",
            "diverged (non-finite)", "stopped (max_steps)", "too short to judge")


def classify(ts, err=None, *, x=None, xdot=None, status: str = "ok") -> str:
    """The verdict on a run from measured quantities over its tail: the last fifth of its saved
    points (at least 3).

    With a reference NE the measure ``q(t)`` is the relative error ``err``; without one, the
    speed ``||xdot(t)||``. In order: a solver fault gives ``"diverged"`` (or ``"diverged
    (non-finite)"``, ``"stopped (max_steps)"``); fewer than 4 saved points, ``"too short to
    judge"``; ``"settled at the NE"`` when ``err < 1e-2`` over the whole tail (no NE:
    ``"settled"`` when ``x`` moved less than 1e-3 of its size over it); ``"diverged"`` when the
    error ends above 10 and more than doubled over the tail; ``"oscillating"`` when ``q`` turns
    (its increments change sign) at least 4 times in the tail and its envelope did not fall by
    10 %; ``"converging"`` when ``q`` fell over the tail (by more than 0.1 %); else
    ``"drifting"`` (flat or rising without settling).
    """
    if status != "ok":
        return {"diverged": "diverged", "non-finite": "diverged (non-finite)",
                "max_steps": "stopped (max_steps)"}.get(status, status)
    ts = np.asarray(ts, dtype=float)
    if len(ts) < 4:
        return "too short to judge"
    start = len(ts) - max(len(ts) // 5, 3)
    if err is not None:
        q = np.asarray(err, dtype=float)[start:]
        if np.all(q < 1e-2):
            return "settled at the NE"
        if q[-1] > 10.0 and q[-1] > 2.0 * q[0]:
            return "diverged"
    else:
        xs = np.asarray(x, dtype=float).reshape(len(ts), -1)
        tail = xs[start:]
        if np.abs(tail - tail[-1]).max() <= 1e-3 * max(np.abs(xs).max(), 1e-300):
            return "settled"
        q = np.linalg.norm(np.asarray(xdot, dtype=float).reshape(len(ts), -1)[start:], axis=1)
    d = np.diff(q)
    d = d[np.abs(d) > 1e-12 * max(np.abs(q).max(), 1e-300)]
    turns = int(np.sum(np.sign(d[1:]) != np.sign(d[:-1])))
    third = max(len(q) // 3, 1)
    fell = q[-third:].max() < 0.9 * q[:third].max()  # the envelope, first vs last third
    if turns >= 4 and not fell:
        return "oscillating"
    if q[-1] < (1 - 1e-3) * q[0]:
        return "converging"
    return "drifting"


def verdict(traj, err=None) -> str:
    """:func:`classify` of a :class:`jaxne.Trajectory` (``err``: its relative error to
    the reference NE, ``None`` when there is none)."""
    return classify(traj.ts, err, x=traj.x, xdot=traj.states.xdot, status=traj.status)


def _assumption_lines(assump, bounds, gains) -> list[str]:
    lines = []
    a1 = assump["assumption_1_strong_monotonicity"]
    # the certificate's qualifier (summary.json's "exact"): proved for a quadratic game, else
    # measured near the reference point only
    scope = (" (exact: the game is quadratic, so it holds everywhere)" if a1.get("exact") else
             " (a local estimate: the game is not quadratic, so this is the margin near the "
             "reference point, not a proof on the whole set)")
    if not a1["holds"]:
        conv = ", ".join(f"{c:+.4g}" for c in a1["coalition_convexity"])
        lines.append(f"Assumption 1 FAILS: the pseudo-gradient is not strongly monotone (margin "
                     f"lambda_min(sym dF/dx) = {a1['monotonicity_margin']:+.4g}; own-action "
                     f"convexity per coalition: {conv}){scope}")
    else:
        verb = "holds" if a1.get("exact") else "holds locally"
        lines.append(f"Assumption 1 {verb}: strong-monotonicity margin "
                     f"{a1['monotonicity_margin']:+.4g}{scope}")
    a2 = assump["assumption_2_lipschitz"]
    lines.append(f"Assumption 2 holds: Lipschitz {'constant' if a2.get('exact') else 'estimate (local)'} "
                 f"{a2['lipschitz']:.4g}")
    a3 = assump["assumption_3_slater"]
    lines.append(f"Assumption 3 {'holds' if a3['holds'] else 'FAILS'}: Slater margins "
                 + ", ".join(f"{m:.4g}" for m in a3["margins"]))
    a4 = assump.get("assumption_4_graphs")
    if a4:
        lines.append(f"Assumption 4 {'holds' if a4['holds'] else 'FAILS'}: coalition graphs "
                     f"connected {a4['coalition_graphs_connected']}, global digraph strongly "
                     f"connected {a4['global_graph_strongly_connected']} (weight-balanced: "
                     f"{a4['global_graph_weight_balanced']})")
    g = gains.to_dict()
    for k in ("alpha", "beta", "kappa"):
        b = bounds[k]
        if b is None:
            lines.append(f"Theorem 1 bound on {k}: none ({bounds['reasons'][k]})")
        elif g[k] <= b:
            lines.append(f"Theorem 1 bound on {k} NOT met: {k} = {g[k]:g} <= {b:.4g}")
    if g["gamma"] <= 0.25:
        lines.append(f"Theorem 1 needs gamma > 1/4; gamma = {g['gamma']:g}")
    return lines


@dataclasses.dataclass(frozen=True)
class Analysis:
    """What is known before simulating: the oracle's NE (``x_star``, or ``None`` with
    ``reference_unavailable`` saying why), its certificate, Assumptions 1-4, Theorem 1's
    bounds, the report ``lines`` and the ``warnings``."""

    x_star: np.ndarray | None
    reference: dict | None
    reference_unavailable: str | None
    assumptions: dict
    bounds: dict
    lines: list
    warnings: list


def analyse(problem, gains=None) -> Analysis:
    """Solve and certify the reference NE, check Assumptions 1-4 and Theorem 1's bounds."""
    gains = gains or problem.gains
    game = problem.game
    warnings: list[str] = []
    x_star, ref_cert, ref_reason = None, None, None
    slater_margins(game, require_strict=False)  # infeasible constraints: nothing to simulate
    try:
        ne = solve_ne(game)
        x_star, ref_cert = np.asarray(ne.x), ne.certificate.to_dict()
    except JaxneError as exc:
        ref_reason = str(exc)
        warnings.append(f"no reference NE: {exc}")
    assump = check_assumptions(game, problem.x0 if x_star is None else x_star,
                               problem.coalition_graphs, problem.global_graph)
    bounds = theory.gain_bounds(game, problem.coalition_graphs, problem.global_graph)
    lines = _assumption_lines(assump, bounds, gains)
    warnings += [line for line in lines if "FAILS" in line or "NOT met" in line or ": none (" in line]
    changed = problem.loop.changed_from_printed()
    changed.pop("sign", None)
    printed = (problem.source or {}).get("kind") == "usv-confrontation"  # the paper's set-up
    if changed and printed:
        warnings.append("numerical options differ from the printed set-up (same equations, same "
                        f"NE): {changed}")
    if not problem.realism.ideal:
        warnings.append("beyond the ideal model (Theorem 1 assumes the ideal loop): "
                        f"{problem.realism.to_dict()}")
    return Analysis(x_star=x_star, reference=ref_cert, reference_unavailable=ref_reason,
                    assumptions=assump, bounds=bounds, lines=lines, warnings=warnings)


def summarise(problem, traj, analysis: Analysis, *, gains=None, wall: float | None = None) -> dict:
    """The JSON-ready summary of a run of ``problem`` (``traj``) after ``analysis``."""
    gains = gains or problem.gains
    x_star = analysis.x_star
    ts = np.asarray(traj.ts)
    err = None if x_star is None else np.asarray(traj.error_to(x_star))
    x_final = np.asarray(traj.x[-1])
    warnings = list(analysis.warnings)
    try:
        final_cert = certify(problem.game, x_final).to_dict()
    except JaxneError as exc:  # the run is kept: its files are written, the failure recorded
        final_cert = {"failed": str(exc)}
        warnings.append(f"no certificate of the final state: {exc}")
    u, _ = traj.controls()
    u = np.asarray(u)
    dhat = np.asarray(traj.states.d_hat)
    rho_sum = np.asarray(traj.states.rho).sum(axis=1)
    zeta_sum = np.asarray(traj.states.zeta).sum(axis=1)
    if traj.status != "ok":
        warnings.append(traj.message)
    mid = dhat[len(ts) // 2].mean() if len(ts) > 2 else 0.0
    if len(ts) > 2 and dhat[-1].mean() - mid > max(0.05 * abs(mid), 1e-9):  # not rounding noise
        rate = (dhat[-1].mean() - mid) / (ts[-1] - ts[len(ts) // 2])
        warnings.append(f"d_hat keeps growing ({rate:.3g} per second over the second half, mean "
                        f"{dhat[-1].mean():.3g} at the end): the discrete-time chattering of the "
                        "exact sgn feeds the adaptive law (EL_controller c); it grows with dt")
    choices = problem.simulation_choices()
    return {
        "scenario": problem.name,
        "description": problem.description,
        "status": traj.status,
        "message": traj.message,
        "verdict": verdict(traj, err),
        "final_relative_error": None if err is None else float(err[-1]),
        "time_to_1e-2": None if err is None else time_to(ts, err, 1e-2),
        "time_to_1e-3": None if err is None else time_to(ts, err, 1e-3),
        "simulated_time_s": float(ts[-1]),
        "wall_time_s": traj.wall_time if wall is None else wall,
        "certificate": {"reference_ne": analysis.reference,
                        "reference_ne_unavailable": analysis.reference_unavailable,
                        "final_state": final_cert},
        "assumptions": {**analysis.assumptions, "theorem_1": analysis.bounds,
                        "report": analysis.lines},
        "warnings": warnings,
        "gains": gains.to_dict(),
        "simulation": choices,
        "reference_ne": None if x_star is None else np.asarray(x_star).tolist(),
        "final_state": x_final.tolist(),
        "peak_speed": float(np.abs(np.asarray(traj.states.xdot)).max()),
        "peak_control": float(metrics.peak_control(u)),
        "d_hat_final": dhat[-1].tolist(),
        "invariants": {"max_drift_sum_rho": _drift(rho_sum),  # None: no coupling constraint
                       "max_drift_sum_zeta": _drift(zeta_sum),
                       "final_eta_minus_x": float(np.abs(np.asarray(traj.eta[-1]) - x_final).max()),
                       "final_estimates_minus_eta": float(np.abs(
                           np.asarray(traj.estimates[-1]) - np.asarray(traj.eta[-1])[None]).max())},
        "jax_backend": jax.default_backend(),
        "scene": None if problem.scene is None else {
            f.name: getattr(problem.scene, f.name) for f in dataclasses.fields(problem.scene)},
    }


def _drift(sums) -> float | None:
    """The largest drift of a conserved sum from its start (``None`` when there is nothing to
    sum: a game without coupling constraints has no ``rho``)."""
    sums = np.asarray(sums)
    return None if sums[0].size == 0 else float(np.abs(sums - sums[0]).max())


def saved_floats(problem) -> int:
    """Numbers a run of ``problem`` keeps per saved time, counted before the loop is built: the
    state (``x, xdot, eta, theta``: ``n r`` each; ``mu_hat``: ``n v``; ``d_hat``: ``n``;
    ``omega``: ``n q``; ``lam, rho``: ``n p``; ``xi, zeta``: ``n m r``; ``s``: ``n^2 r``) twice
    (the chunks, then joined) and the controls ``u, e`` (what :func:`jaxne.simulate` counts from
    the built state, less the sampled effects' held values)."""
    g = problem.game
    n, r, m = g.n, g.r, max(len(c) for c in g.coalitions)
    plants = problem.plants
    v = (plants if isinstance(plants, ELPlant) else list(plants)[0]).num_params
    state = n * (4 * r + v + 1 + g.q + 2 * g.p + 2 * m * r) + n * n * r
    return 2 * state + 2 * n * r


@dataclasses.dataclass(frozen=True)
class RunResult:
    """What :func:`compute` found: the ``problem``, its :class:`Analysis`, the ``trajectory``
    (a :class:`jaxne.Trajectory`), the JSON-ready ``summary`` (with its provenance) and the
    wall-time ``phases``. :func:`write` puts it on disk."""

    problem: Problem
    analysis: Analysis
    trajectory: Trajectory
    summary: dict
    phases: Phases


def check_before_work(problem, t1=None) -> float | None:
    """What :func:`compute` checks before any work, for callers that check several problems
    first: ``t1`` (``None``: the problem's own horizon; returned as a float), the size of the
    saved trajectory, and a fixed step no longer than the save interval and the horizon."""
    t1 = None if t1 is None else check_horizon(t1)
    check_saved_size(t1 or float(problem.t1), float(problem.options.save_every), saved_floats(problem))
    check_fixed_step(problem.options, t1 or float(problem.t1))
    return t1


def compute(problem, *, t1: float | None = None, gains=None, progress: bool = True, echo=None,
            overrides=None, argv=None) -> RunResult:
    """Analyse ``problem`` (:func:`analyse`), simulate it and summarise (:func:`summarise`).

    ``t1`` overrides the problem's horizon; ``gains`` its gains; ``echo`` (a ``print``-like
    function, default none) receives the assumption report before the simulation starts;
    ``overrides`` (the ``--set`` values the problem was loaded with) and ``argv`` (the command
    line) go into the summary's ``provenance``. ``t1`` and the size of the saved trajectory are
    checked before any work. Writes nothing.
    """
    gains = gains or problem.gains
    t1 = check_before_work(problem, t1)
    phases = Phases()
    with phases("oracle and assumption checks"):
        analysis = analyse(problem, gains)
    if echo is not None:
        for line in [f"== {problem.name}: assumption checks =="] + ["  " + x for x in analysis.lines]:
            echo(line)
    start = time.perf_counter()
    with phases.compiling("simulation", "compilation"):
        loop, y0 = problem.build()
        traj = simulate_loop(loop, y0, gains, problem.t1 if t1 is None else t1,
                             options=problem.options, x_star=analysis.x_star, progress=progress)
    wall = time.perf_counter() - start
    with phases("summary"):
        summary = summarise(problem, traj, analysis, gains=gains, wall=wall)
    if t1 is not None:
        summary["simulation"]["t1"] = float(t1)
    summary["provenance"] = provenance(problem, overrides=overrides, argv=argv)
    summary["provenance"]["t1_override"] = None if t1 is None else float(t1)  # --t1, else the problem's
    return RunResult(problem, analysis, traj, summary, phases)


def write(result: RunResult, out) -> list[str]:
    """Write ``trajectory.nc`` (with the summary's provenance), the figures and ``summary.json``
    (with the file names) of ``result`` into the folder ``out``, and return the file names.

    The files go into a temporary folder beside ``out`` that replaces ``out`` whole at the end
    (:func:`jaxne.io._files.staged_folder`): an interrupted write leaves ``out`` as it was. An
    existing ``out`` is replaced only when it is a jaxne run folder that no jaxne process holds
    locked and that holds nothing jaxne did not write (:func:`jaxne.io._files.check_replaceable`,
    checked before the files are written and again just before the swap); the new folder holds
    the marker ``.jaxne-run`` that says so."""
    from .figures._plots import plot_all

    problem, traj, analysis, summary = result.problem, result.trajectory, result.analysis, result.summary
    phases = result.phases
    output_folder(out, "out", create=False)  # a file is never replaced by the run's folder
    check_replaceable(out, "out")  # nor a folder a run did not write, nor a locked one
    with staged_folder(out, check=lambda: check_replaceable(out, "out")) as staged:
        with phases("trajectory file"):
            traj.save(staged / TRAJECTORY_FILE, problem.game, x_star=analysis.x_star,
                      attrs={"scenario": problem.name, "provenance": summary.get("provenance")},
                      coalition_names=None if problem.scene is None else problem.scene.coalition_names)
        summary["trajectory_file"] = TRAJECTORY_FILE
        with phases("figures"):
            summary["figures"] = plot_all(traj, problem.game, staged, x_star=analysis.x_star,
                                          scene=problem.scene, name=problem.name,
                                          cost_scale=float(problem.loop.cost_scale),
                                          labels=None if traj.loop is None else traj.loop.plant.labels())
        if "provenance" in summary:
            summary["provenance"].update(phases.to_dict())
        atomic_write_json(staged / "summary.json", summary)
        atomic_write_json(staged / RUN_MARKER, {"written_by": "jaxne run", "scenario": problem.name,
                                                "jaxne_version": (summary.get("provenance") or {})
                                                .get("jaxne_version")})
    return ["summary.json", TRAJECTORY_FILE, *summary["figures"]]


def report(result: RunResult, out) -> list[str]:
    """The console lines that end a run: its verdict, error and times, what the run itself
    warned of, and the files written into ``out``."""
    summary, traj = result.summary, result.trajectory
    lines = [f"== {result.problem.name}: {summary['verdict']} ({traj.message}); simulated "
             f"{summary['simulated_time_s']:.4g} s in {summary['wall_time_s']:.1f} s wall =="]
    if result.analysis.x_star is not None:
        lines.append(f"  final relative error to the NE {summary['final_relative_error']:.3e}; time "
                     f"to 1e-2: {summary['time_to_1e-2']}; time to 1e-3: {summary['time_to_1e-3']}")
    lines += ["  warning: " + w for w in summary["warnings"][len(result.analysis.warnings):]]
    lines.append(f"  wrote {pathlib.Path(out) / 'summary.json'}, {TRAJECTORY_FILE} and "
                 f"{len(summary['figures'])} figures")
    return lines


def run_scenario(problem, *, t1: float | None = None, out: str | os.PathLike = "results", gains=None,
                 progress: bool = True, echo=print, overrides=None, argv=None) -> dict:
    """Run one problem end to end: :func:`compute`, :func:`write` into ``out``, and ``echo`` the
    report (what ``jaxne run`` does). A final state that cannot be certified is recorded
    (``certificate.final_state.failed``), not fatal.

    **Returns:** the summary dict (also written to ``out/summary.json``).
    """
    output_folder(out, "out", create=False)  # checked before any work
    check_replaceable(out, "out")
    result = compute(problem, t1=t1, gains=gains, progress=progress, echo=echo,
                     overrides=overrides, argv=argv)
    write(result, out)
    for line in report(result, out):
        echo(line)
    return result.summary
