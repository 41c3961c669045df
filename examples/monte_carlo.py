"""A batched Monte Carlo study: random disturbances and plant-parameter errors, statistics, plots.

Run:  python examples/monte_carlo.py [--scenario usv-monotone] [--samples 64] [--chunk 32] [--t1 20]
Every chunk of samples is one vmapped, jitted rollout, sharded over all visible devices (force
several CPU devices with XLA_FLAGS=--xla_force_host_platform_device_count=4). Chunks are written
as they finish: rerun with --resume after an interruption and nothing is lost. Across machines,
see examples/montecarlo_two_processes.sh (jax.distributed).
"""

import argparse
import json
import pathlib

import jaxne
from jaxne.figures import montecarlo_figures
from jaxne.montecarlo import MCConfig, montecarlo


def main(samples: int, chunk: int, t1: float, out: pathlib.Path, resume: bool = False,
         scenario: str = "usv-monotone"):
    sc = jaxne.scenarios.load(scenario)  # a shipped name or any scenario file
    # disturbance bounds per channel and the spread of the true parameters around Table I
    cfg = MCConfig(amplitude=3.0, max_frequency=1.0, square_amplitude=0.5, noise_amplitude=0.2,
                   mu_spread=0.2)
    res = montecarlo(sc, samples, 0, chunk=chunk, t1=t1, config=cfg, out=out, resume=resume)
    s = res.stats
    print(f"{s['samples']} samples, {s['non_finite']} non-finite; final relative error "
          f"median {s['final_relative_error']['q50']:.3g} (5-95 %: "
          f"{s['final_relative_error']['q05']:.3g} to {s['final_relative_error']['q95']:.3g})")
    print(f"never below 1e-3 within {t1:g} s: {100 * s['never_below_1e-3_share']:.0f} %; peak control "
          f"median {s['peak_control']['q50']:.4g}; final d_hat max median {s['d_hat_final']['q50']:.3g}")
    figures = montecarlo_figures(res, out, name=sc.name)
    print(json.dumps(s["final_relative_error"]), "\nwrote", [str(out / f) for f in figures])
    return res


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--chunk", type=int, default=32)
    ap.add_argument("--t1", type=float, default=20.0)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/monte_carlo"))
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--scenario", default="usv-monotone", help="a scenario name or .toml file")
    args = ap.parse_args()
    main(args.samples, args.chunk, args.t1, args.out, args.resume, args.scenario)
