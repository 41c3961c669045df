"""Tuning against brute force: ``jaxne.tune`` against a log grid of gains, on two problems.

``python -m benchmarks.tune_vs_grid [--problem usv-monotone|coupled-arms] [--t1 T] [--steps 25]``

- ``usv-monotone`` (the paper's gains near the front): a 3^4 grid of alpha, beta, gamma, kappa
  at 0.5x, 1x and 2x the scenario's (sigma stays 1), peak limit = the scenario gains' held-out
  peak (tune's default), over 30 s. Written as ``tune_vs_grid`` in ``results.json``.
- ``coupled-arms`` (``examples/coupled-arms.toml``: the paper's gains far too small): a 4^4
  grid of alpha, beta, kappa, sigma at ``geomspace(1/3, 30, 4)`` = 0.33x, 1.49x, 6.69x, 30x
  the paper's (gamma stays 3), peak limit 1.4x the paper's gains' held-out peak, over 60 s.
  Written as ``tune_vs_grid_coupled_arms``.

Every grid point is scored on the same held-out samples, with the same references, as the
tuning run's evaluations, and the grid's best point is taken **on the held-out samples**
among those within the peak limit there (the grid's most favourable reading: it selects on
the samples it is scored on; tuning never sees them), one :func:`jaxne.tune.evaluate_gains`
call per point. Then one ``tune`` run with
its defaults (all five gains, the global phase on) under the same limit. Counts are
sample-rollouts: a forward-mode training rollout carries five tangents and costs more than an
evaluation rollout, so wall times are reported beside them. Other sections of ``results.json``
are kept.
"""

from __future__ import annotations

import argparse
import collections
import itertools
import json
import os
import pathlib
import time

import numpy as np

import jaxne
from jaxne.scenarios import load
from jaxne.tune import evaluate_gains, tune

HERE = pathlib.Path(__file__).resolve().parent
FACTORS = (0.5, 1.0, 2.0)
PROBLEMS = {
    "usv-monotone": {"scenario": "usv-monotone", "names": ("alpha", "beta", "gamma", "kappa"),
                     "factors": FACTORS, "peak_factor": None, "t1": 30.0,
                     "key": "tune_vs_grid"},
    "coupled-arms": {"scenario": str(HERE.parent / "examples" / "coupled-arms.toml"),
                     "names": ("alpha", "beta", "kappa", "sigma"),
                     "factors": tuple(float(f) for f in np.geomspace(1 / 3, 30, 4)),
                     "peak_factor": 1.4, "t1": 60.0, "key": "tune_vs_grid_coupled_arms"},
}


def grid(sc, *, names, factors, t1: float, heldout: int, seed: int, refs: dict) -> dict:
    """Every grid point's held-out evaluation; the best within the peak limit."""
    g0 = sc.gains.to_dict()
    points = []
    start = time.perf_counter()
    for fs in itertools.product(factors, repeat=len(names)):
        vals = g0 | {k: g0[k] * f for k, f in zip(names, fs)}
        ev, _ = evaluate_gains(sc, jaxne.Gains(**vals), t1=t1, samples=heldout, key=seed, refs=refs)
        points.append({"factors": fs, "gains": vals, "heldout_loss": ev["heldout_loss"],
                       "peak_control": ev["peak_control"], "within": ev["within_peak_limit"]})
    wall = time.perf_counter() - start
    ok = [p for p in points if p["within"] and p["heldout_loss"] is not None]
    best = min(ok, key=lambda p: p["heldout_loss"]) if ok else None
    return {"points": points, "best": best, "wall_s": wall, "rollouts": len(points) * heldout,
            "feasible": len(ok), "non_finite": sum(p["heldout_loss"] is None for p in points)}


def _steps_summary(steps: list) -> dict:
    """How many proposals each phase made and how each was judged."""
    out = {}
    for phase in ("global", "gradient"):
        rows = [s for s in steps if s["phase"] == phase]
        out[phase] = {"proposals": len(rows), "accepted": sum(s["accepted"] for s in rows),
                      "verdicts": dict(collections.Counter(s["verdict"] for s in rows))}
    return out


def _saved(path, limit):
    """A saved ``tuned_gains.json`` (same problem, horizon, samples, seed and limit: the run
    this benchmark would make) as a result, and its tuning wall time (its ``machine.json``,
    else its provenance's phase times)."""
    path = pathlib.Path(path)
    doc = json.loads(path.read_text())
    if limit is not None and abs(doc["peak_limit"] - limit) > 1e-9 * limit:
        raise SystemExit(f"{path} was tuned under the limit {doc['peak_limit']}, not {limit}")
    machine = path.with_name("machine.json")
    wall = (json.loads(machine.read_text())["wall_s"] if machine.exists()
            else sum(v for k, v in doc["provenance"].items() if k.endswith("_s")))
    res = argparse.Namespace(evaluation=doc["evaluation"], peak_limit=doc["peak_limit"],
                             gains=None if doc["gains"] is None else jaxne.Gains(**doc["gains"]),
                             rollouts_used=doc["rollouts_used"], steps=doc.get("steps", []),
                             settings=doc["settings"])
    return res, wall


def compare(problem: str = "usv-monotone", t1: float | None = None, steps: int = 25,
            heldout: int = 4, seed: int = 0, global_budget: int | None = None,
            tuned_file=None) -> dict:
    spec = PROBLEMS[problem]
    t1 = spec["t1"] if t1 is None else t1
    sc = load(spec["scenario"])
    paper, refs = evaluate_gains(sc, sc.gains, t1=t1, samples=heldout, key=seed)
    limit = None if spec["peak_factor"] is None else spec["peak_factor"] * paper["peak_control"]
    if limit is not None:
        paper, refs = evaluate_gains(sc, sc.gains, t1=t1, samples=heldout, key=seed, peak_limit=limit)
    g = grid(sc, names=spec["names"], factors=spec["factors"], t1=t1, heldout=heldout, seed=seed,
             refs=refs)
    if tuned_file is None:
        extra = {} if global_budget is None else {"global_budget": global_budget}
        start = time.perf_counter()
        res = tune(sc, steps=steps, t1=t1, heldout=heldout, key=seed, progress=True,
                   peak_limit=limit, **extra)
        wall = time.perf_counter() - start
    else:
        res, wall = _saved(tuned_file, limit)
    tuned, best = res.evaluation["tuned"], g["best"]
    return {"problem": problem, "scenario": sc.name, "t1": t1, "heldout_samples": heldout,
            "seed": seed, "peak_limit": res.peak_limit,
            "peak_limit_rule": ("the paper's gains' held-out peak + 0.1 %" if limit is None
                                else f"{spec['peak_factor']:g}x the paper's gains' held-out peak"),
            "paper_loss": paper["heldout_loss"], "paper_peak_control": paper["peak_control"],
            "tuned_loss": tuned["heldout_loss"], "tuned_peak_control": tuned["peak_control"],
            "tuned_gains": None if res.gains is None else res.gains.to_dict(),
            "grid_best_loss": None if best is None else best["heldout_loss"],
            "grid_best_gains": None if best is None else best["gains"],
            "grid_best_peak_control": None if best is None else best["peak_control"],
            "ratio_tuned_to_grid": (None if best is None or tuned["heldout_loss"] is None
                                    else tuned["heldout_loss"] / best["heldout_loss"]),
            "ratio_paper_to_tuned": (None if not tuned["heldout_loss"]
                                     else paper["heldout_loss"] / tuned["heldout_loss"]),
            "tuned_rollouts": res.rollouts_used["total"], "tuned_rollouts_by_phase": res.rollouts_used,
            "tuned_steps": _steps_summary(res.steps), "global_budget": res.settings["global_budget"],
            "tuned_from": None if tuned_file is None else str(tuned_file),
            "grid_rollouts": g["rollouts"], "grid_points": len(g["points"]),
            "grid_feasible_points": g["feasible"], "grid_non_finite_points": g["non_finite"],
            "tuned_wall_s": wall, "grid_wall_s": g["wall_s"], "grid_names": spec["names"],
            "grid_factors": spec["factors"], "load_average_at_end": os.getloadavg(),
            "cpu_count": os.cpu_count(), "grid": g["points"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", "--scenario", dest="problem", default="usv-monotone",
                    choices=sorted(PROBLEMS))
    ap.add_argument("--t1", type=float, default=None, help="horizon (default: the problem's)")
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--global-budget", type=int, default=None, help="(default: tune's)")
    ap.add_argument("--tuned", default=None, metavar="TUNED_GAINS_JSON",
                    help="take the tuning run from this file (the same run, made by "
                    "docs/make_tuning.py coupled) instead of running it again")
    ap.add_argument("--out", default=str(HERE / "results.json"))
    args = ap.parse_args(argv)
    r = compare(args.problem, args.t1, args.steps, global_budget=args.global_budget,
                tuned_file=args.tuned)
    path = pathlib.Path(args.out)
    doc = json.loads(path.read_text()) if path.exists() else {}
    doc[PROBLEMS[args.problem]["key"]] = r
    from jaxne.io import atomic_write_json

    atomic_write_json(path, doc)
    print(json.dumps({k: v for k, v in r.items() if k != "grid"}, indent=1, default=str))


if __name__ == "__main__":
    main()
