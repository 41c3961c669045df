"""Tune the gains by gradient through the simulator (optax), then compare on held-out seeds.

Run:  python examples/tune_gains.py [--scenario usv-monotone] [--steps 10] [--batch 2] [--t1 20]
Each step draws fresh random disturbances, rolls the closed loop out with the smooth sign
tanh(e/eps), and differentiates the loss in forward mode; the paper's, Theorem 1's and the
tuned gains are then evaluated with the exact sgn on seeds never used in training.
"""

import argparse
import pathlib

import jax.numpy as jnp

import jaxne
from jaxne.figures import tuning_figures
from jaxne.io import atomic_write_json
from jaxne.tune import TuneOptions, tune


def fast_and_gentle(out, ts):
    """A user loss: mean squared relative error over the horizon plus a little control effort."""
    return jnp.trapezoid(out["error"] ** 2, ts) / ts[-1] + 1e-8 * out["effort"][-1]


def main(steps: int, batch: int, t1: float, out: pathlib.Path, custom_loss: bool = False,
         scenario: str = "usv-monotone"):
    sc = jaxne.scenarios.load(scenario)  # a shipped name or any scenario file
    options = TuneOptions(steps=steps, batch=batch, t1=t1, learning_rate=0.1, heldout=2)
    res = tune(sc, options, loss=fast_and_gentle if custom_loss else None)
    print("| gains | held-out loss | time to 1e-3 (s) | peak control |\n|---|---|---|---|")
    for name, ev in res.evaluation.items():
        print(f"| {name} | {ev['heldout_loss']} | {ev['time_to_1e-3']} | {ev['peak_control']} |")
    if res.gains is None:
        print("no tuned gains:", res.evaluation["tuned"]["note"])
        return res
    print("tuned gains:", res.gains.to_dict())
    skipped = [h["step"] for h in res.history if h.get("skipped")]
    print(f"{len(skipped)} of {steps} steps skipped (non-finite loss or gradient): {skipped}")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "tuned_gains.json", {"gains": res.gains.to_dict(), "evaluation": res.evaluation})
    figures = tuning_figures(res.history, out, name=sc.name)
    print(f"wrote {out / 'tuned_gains.json'} (use: jaxne run {scenario} --gains ...) and {figures}")
    return res


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--t1", type=float, default=20.0)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/tune_gains"))
    ap.add_argument("--custom-loss", action="store_true", help="use fast_and_gentle instead")
    ap.add_argument("--scenario", default="usv-monotone", help="a scenario name or .toml file")
    args = ap.parse_args()
    main(args.steps, args.batch, args.t1, args.out, args.custom_loss, args.scenario)
