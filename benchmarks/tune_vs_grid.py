"""Gradients against brute force: ``jaxne.tune`` against a 3^4 grid of the paper's four gains.

``python -m benchmarks.tune_vs_grid [--t1 30] [--steps 25] [--scenario usv-monotone]`` scores
every point of a log-spaced grid, each of alpha, beta, gamma, kappa at 0.5x, 1x and 2x the
scenario's value (sigma stays 1: the grid is the paper's four gains), on the same held-out
samples and with the same references as the tuning run, and takes the grid's best point
**on the held-out samples** among those within the peak limit there (the grid's most
favourable reading: it selects on the samples it is scored on, tuning never sees them). Then
one default ``tune`` run (all five gains, peak limit = the scenario gains' held-out peak).
Counts are sample-rollouts: a forward-mode training rollout carries five tangents and costs
more than an evaluation rollout, so wall times are reported beside them. Writes
``tune_vs_grid`` into ``benchmarks/results.json`` (other sections kept).
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib
import time

import jaxne
from jaxne.scenarios import load
from jaxne.tune import evaluate_gains, tune

HERE = pathlib.Path(__file__).resolve().parent
FACTORS = (0.5, 1.0, 2.0)


def grid(sc, *, t1: float, heldout: int, seed: int, refs: dict) -> dict:
    """Every grid point's held-out evaluation; the best within the peak limit."""
    g0 = sc.gains.to_dict()
    points = []
    start = time.perf_counter()
    for fs in itertools.product(FACTORS, repeat=4):
        vals = {k: g0[k] * f for k, f in zip(("alpha", "beta", "gamma", "kappa"), fs)}
        ev, _ = evaluate_gains(sc, jaxne.Gains(**vals), t1=t1, samples=heldout, key=seed, refs=refs)
        points.append({"factors": fs, "gains": vals, "heldout_loss": ev["heldout_loss"],
                       "peak_control": ev["peak_control"], "within": ev["within_peak_limit"]})
    wall = time.perf_counter() - start
    ok = [p for p in points if p["within"] and p["heldout_loss"] is not None]
    best = min(ok, key=lambda p: p["heldout_loss"]) if ok else None
    return {"points": points, "best": best, "wall_s": wall, "rollouts": len(points) * heldout,
            "feasible": len(ok), "non_finite": sum(p["heldout_loss"] is None for p in points)}


def compare(scenario: str = "usv-monotone", t1: float = 30.0, steps: int = 25, heldout: int = 4,
            seed: int = 0) -> dict:
    sc = load(scenario)
    paper, refs = evaluate_gains(sc, sc.gains, t1=t1, samples=heldout, key=seed)
    g = grid(sc, t1=t1, heldout=heldout, seed=seed, refs=refs)
    start = time.perf_counter()
    res = tune(sc, steps=steps, t1=t1, heldout=heldout, key=seed, progress=True)
    wall = time.perf_counter() - start
    tuned = res.evaluation["tuned"]
    best = g["best"]
    return {"scenario": scenario, "t1": t1, "heldout_samples": heldout, "seed": seed,
            "peak_limit": res.peak_limit, "paper_loss": paper["heldout_loss"],
            "tuned_loss": tuned["heldout_loss"], "tuned_peak_control": tuned["peak_control"],
            "tuned_gains": None if res.gains is None else res.gains.to_dict(),
            "grid_best_loss": None if best is None else best["heldout_loss"],
            "grid_best_gains": None if best is None else best["gains"],
            "grid_best_peak_control": None if best is None else best["peak_control"],
            "ratio_tuned_to_grid": (None if best is None or tuned["heldout_loss"] is None
                                    else tuned["heldout_loss"] / best["heldout_loss"]),
            "tuned_rollouts": res.rollouts_used["total"], "tuned_rollouts_by_phase": res.rollouts_used,
            "grid_rollouts": g["rollouts"], "grid_feasible_points": g["feasible"],
            "grid_non_finite_points": g["non_finite"], "tuned_wall_s": wall, "grid_wall_s": g["wall_s"],
            "grid_factors": FACTORS, "grid": g["points"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="usv-monotone")
    ap.add_argument("--t1", type=float, default=30.0)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--out", default=str(HERE / "results.json"))
    args = ap.parse_args(argv)
    r = compare(args.scenario, args.t1, args.steps)
    path = pathlib.Path(args.out)
    doc = json.loads(path.read_text()) if path.exists() else {}
    doc["tune_vs_grid"] = r
    from jaxne.io import atomic_write_json

    atomic_write_json(path, doc)
    print(json.dumps({k: v for k, v in r.items() if k != "grid"}, indent=1, default=str))


if __name__ == "__main__":
    main()
