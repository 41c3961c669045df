"""Why tuning cannot cut the loss 3x on usv-monotone: how far each gain set runs at dt = 1e-3.

``python -m benchmarks.alpha_limit [--t1 30] [--transient]`` simulates ``usv-monotone`` (exact sgn, Heun at
the scenario's dt) for each gain set and prints its status, the tracking part of the default
tuning loss over the horizon, and the peak control; ``--transient`` shows when and where the
paper's gains reach their peak control. README, "Tuning the gains", quotes both.
"""

from __future__ import annotations

import argparse

import numpy as np

import jaxne
from jaxne.scenarios import load

GAIN_SETS = [(3, 13, 3, 19), (2.5, 13, 3, 19), (2, 13, 3, 19), (2, 13, 10, 19), (2, 30, 3, 40),
             (2, 13, 1, 19), (2, 13, 30, 19), (1.5, 13, 3, 19), (1, 13, 3, 19)]


def run(t1: float = 30.0, gain_sets=GAIN_SETS, dt: float | None = None) -> list[dict]:
    """One row per gain set: status, fault time and agents, tracking loss, peak control."""
    sc = load("usv-monotone")
    x_star = jaxne.solve_ne(sc.game).x
    opts = jaxne.SimulationOptions(dt=dt or sc.options.dt, save_every=0.5, chunks=4)
    rows = []
    for g in gain_sets:
        tr = sc.simulate(t1=t1, gains=jaxne.Gains(*g), x_star=x_star, progress=False, options=opts)
        ts, e = np.asarray(tr.ts), np.asarray(tr.error_to(x_star))
        ok = tr.status == "ok"
        u, _ = tr.controls()
        peak = float(np.linalg.norm(np.asarray(u), axis=-1).max()) if ok else None
        rows.append({"gains": g, "status": tr.status, "t_fault": tr.t_fault,
                     "agents": tr.fault_agents, "peak_control": peak,
                     "loss": float(np.trapezoid(ts / t1 * e**2, ts) / t1) if ok else None})
    return rows


def transient(t1: float = 30.0, dt: float = 5e-4, gammas=(3.0, 1.0, 0.5)) -> list[dict]:
    """Where the paper's peak control comes from: its time, agent and the fastest ship's speed,
    for the paper's alpha, beta, kappa and several gamma (the feedback gain on the tracking error)."""
    sc = load("usv-monotone")
    x_star = jaxne.solve_ne(sc.game).x
    opts = jaxne.SimulationOptions(dt=dt, save_every=0.05, chunks=4)
    rows = []
    for gamma in gammas:
        tr = sc.simulate(t1=t1, gains=jaxne.Gains(3.0, 13.0, gamma, 19.0), x_star=x_star,
                         progress=False, options=opts)
        ts = np.asarray(tr.ts)
        un = np.linalg.norm(np.asarray(tr.controls()[0]), axis=-1)  # (T, n)
        speed = np.linalg.norm(np.asarray(tr.states.xdot)[..., :2], axis=-1)
        k = int(un.max(1).argmax())
        rows.append({"gamma": gamma, "status": tr.status, "peak_control": float(un.max()),
                     "t_peak": float(ts[k]), "agent": int(un[k].argmax()),
                     "max_speed": float(speed.max()), "t_max_speed": float(ts[speed.max(1).argmax()])})
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t1", type=float, default=30.0)
    ap.add_argument("--dt", type=float, default=None)
    ap.add_argument("--transient", action="store_true",
                    help="where the paper's peak control comes from (dt = 5e-4, several gamma)")
    args = ap.parse_args()
    if args.transient:
        print("| gamma | peak control | at t | agent | fastest ship | at t |\n|---|---|---|---|---|---|")
        for r in transient(args.t1):
            print(f"| {r['gamma']} | {r['peak_control']:.4g} | {r['t_peak']:.2f} s | {r['agent']} | "
                  f"{r['max_speed']:.1f} m/s | {r['t_max_speed']:.2f} s |")
        raise SystemExit(0)
    print("| alpha, beta, gamma, kappa | status | tracking loss | peak control |\n|---|---|---|---|")
    for r in run(args.t1, dt=args.dt):
        status = r["status"] if r["status"] == "ok" else (
            f"{r['status']} at t = {r['t_fault']} s, agents {r['agents']}")
        fmt = lambda v: "-" if v is None else f"{v:.4g}"
        gains = ", ".join(map(str, r["gains"]))
        print(f"| {gains} | {status} | {fmt(r['loss'])} | {fmt(r['peak_control'])} |")
