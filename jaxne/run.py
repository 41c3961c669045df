"""``jaxne run``: simulate a scenario, certify against the oracle, write figures and summary.json."""

from __future__ import annotations

import pathlib
import time

import jax
import numpy as np

from . import theory
from ._io import atomic_write_json
from .assumptions import check_assumptions
from .certificate import certify
from .errors import JaxneError
from .oracle import solve_ne

__all__ = ["run_scenario", "time_to", "verdict"]


def time_to(ts, err, threshold: float) -> float | None:
    """First time after which ``err`` stays below ``threshold`` to the end (``None`` if never)."""
    err = np.asarray(err)
    if len(err) == 0 or not err[-1] < threshold:
        return None
    above = np.flatnonzero(~(err < threshold))
    return float(ts[0] if len(above) == 0 else ts[min(above[-1] + 1, len(ts) - 1)])


def verdict(traj, err=None) -> str:
    """``"diverged"``, ``"non-finite"``, ``"settled at the NE"``, ``"settled"`` or ``"oscillated"``."""
    if traj.status != "ok":
        return traj.status if traj.status != "max_steps" else "stopped (max_steps)"
    x = np.asarray(traj.x).reshape(len(traj.ts), -1)
    tail = x[int(0.8 * len(x)):]
    spread = np.abs(tail - tail[-1]).max() / max(np.abs(x).max(), 1e-300)
    if spread < 1e-3:
        if err is not None and np.asarray(err)[-1] < 1e-2:
            return "settled at the NE"
        return "settled"
    return "oscillated"


def _assumption_lines(assump, bounds, gains) -> list[str]:
    lines = []
    a1 = assump["assumption_1_strong_monotonicity"]
    if not a1["holds"]:
        conv = ", ".join(f"{c:+.4g}" for c in a1["coalition_convexity"])
        lines.append(f"Assumption 1 FAILS: the pseudo-gradient is not strongly monotone (margin "
                     f"lambda_min(sym dF/dx) = {a1['monotonicity_margin']:+.4g}; own-action "
                     f"convexity per coalition: {conv})")
    else:
        lines.append(f"Assumption 1 holds: strong-monotonicity margin {a1['monotonicity_margin']:+.4g}")
    a2 = assump["assumption_2_lipschitz"]
    lines.append(f"Assumption 2 holds: Lipschitz constant {a2['lipschitz']:.4g}")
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


def run_scenario(scenario, *, t1: float | None = None, out="results", gains=None,
                 progress: bool = True, echo=print) -> dict:
    """Run one scenario end to end and write its figures and ``summary.json`` to ``out``.

    **Returns:** the summary dict (also written to ``out/summary.json``).
    """
    from .plots import plot_all

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    gains = gains or scenario.gains
    game = scenario.game
    warnings: list[str] = []
    x_star, ref_cert, ref_reason = None, None, None
    try:
        ne = solve_ne(game)
        x_star, ref_cert = ne.x, ne.certificate.to_dict()
    except JaxneError as exc:
        ref_reason = str(exc)
        warnings.append(f"no reference NE: {exc}")
    assump = check_assumptions(game, scenario.x0 if x_star is None else x_star,
                               scenario.coalition_graphs, scenario.global_graph)
    bounds = theory.gain_bounds(game, scenario.coalition_graphs, scenario.global_graph)
    lines = _assumption_lines(assump, bounds, gains)
    echo(f"== {scenario.name}: assumption checks ==")
    for line in lines:
        echo("  " + line)
    warnings += [line for line in lines if "FAILS" in line or "NOT met" in line or ": none (" in line]
    choices = scenario.simulation_choices()
    if t1 is not None:
        choices["t1"] = float(t1)
    printed = {"eta0": "zero", "estimates0": "zero", "cost_scale": 1.0, "adaptation_gain": 1.0,
               "mu_hat0": "zero", "d_hat0": 0.0}
    changed = {k: choices[k] for k, v in printed.items() if choices[k] != v}
    if changed:
        warnings.append("numerical options differ from the printed set-up (same equations, same "
                        f"NE): {changed}")
    start = time.perf_counter()
    traj = scenario.simulate(t1=t1, gains=gains, x_star=x_star, progress=progress)
    wall = time.perf_counter() - start
    ts = np.asarray(traj.ts)
    err = None if x_star is None else np.asarray(traj.error_to(x_star))
    what = verdict(traj, err)
    x_final = np.asarray(traj.x[-1])
    final_cert = certify(game, x_final).to_dict()
    u, e = traj.controls()
    u = np.asarray(u)
    dhat = np.asarray(traj.states.d_hat)
    rho_sum = np.asarray(traj.states.rho).sum(axis=1)
    zeta_sum = np.asarray(traj.states.zeta).sum(axis=1)
    if traj.status != "ok":
        warnings.append(traj.message)
    if len(ts) > 2 and dhat[-1].mean() > dhat[len(ts) // 2].mean() * 1.05:
        rate = (dhat[-1].mean() - dhat[len(ts) // 2].mean()) / (ts[-1] - ts[len(ts) // 2])
        warnings.append(f"d_hat keeps growing ({rate:.3g} per second over the second half, mean "
                        f"{dhat[-1].mean():.3g} at the end): the discrete-time chattering of the "
                        "exact sgn feeds the adaptive law (EL_controller c); it grows with dt")
    summary = {
        "scenario": scenario.name,
        "description": scenario.description,
        "status": traj.status,
        "message": traj.message,
        "verdict": what,
        "final_relative_error": None if err is None else float(err[-1]),
        "time_to_1e-2": None if err is None else time_to(ts, err, 1e-2),
        "time_to_1e-3": None if err is None else time_to(ts, err, 1e-3),
        "simulated_time_s": float(ts[-1]),
        "wall_time_s": wall,
        "certificate": {"reference_ne": ref_cert, "reference_ne_unavailable": ref_reason,
                        "final_state": final_cert},
        "assumptions": {**assump, "theorem_1": bounds, "report": lines},
        "warnings": warnings,
        "gains": gains.to_dict(),
        "simulation": choices,
        "reference_ne": None if x_star is None else np.asarray(x_star).tolist(),
        "final_state": x_final.tolist(),
        "peak_speed": float(np.abs(np.asarray(traj.states.xdot)).max()),
        "peak_control": float(np.linalg.norm(u, axis=-1).max()),
        "d_hat_final": dhat[-1].tolist(),
        "invariants": {"max_drift_sum_rho": float(np.abs(rho_sum - rho_sum[0]).max()),
                       "max_drift_sum_zeta": float(np.abs(zeta_sum - zeta_sum[0]).max()),
                       "final_eta_minus_x": float(np.abs(np.asarray(traj.eta[-1]) - x_final).max()),
                       "final_estimates_minus_eta": float(np.abs(
                           np.asarray(traj.estimates[-1]) - np.asarray(traj.eta[-1])[None]).max())},
        "jax_backend": jax.default_backend(),
    }
    raw = scenario.raw
    bf = raw.get("battlefield", {})
    box = tuple(bf[k] for k in ("x_min", "x_max", "y_min", "y_max")) if bf else None
    centres = [raw["red"]["command_centre"], raw["blue"]["command_centre"]] if "red" in raw else None
    supply = None
    if "red" in raw:
        supply = [(bf["x_line_red"], bf["x_line_red"] + float(np.mean(raw["red"]["g_tilde"]))),
                  (bf["x_line_blue"], bf["x_line_blue"] - float(np.mean(raw["blue"]["g_tilde"])))]
    summary["figures"] = plot_all(traj, game, out, x_star=x_star, box=box, centres=centres,
                                  supply=supply, name=scenario.name)
    atomic_write_json(out / "summary.json", summary)
    echo(f"== {scenario.name}: the run {what} ({traj.message}); simulated {ts[-1]:.4g} s in "
         f"{wall:.1f} s wall ==")
    if err is not None:
        echo(f"  final relative error to the NE {err[-1]:.3e}; time to 1e-2: "
             f"{summary['time_to_1e-2']}; time to 1e-3: {summary['time_to_1e-3']}")
    echo(f"  wrote {out / 'summary.json'} and {len(summary['figures'])} figures")
    return summary
