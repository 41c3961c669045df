"""``python -m benchmarks [--quick]``: run the measured comparisons, write benchmarks/results.json.

Every number is measured side by side in this one run on this machine (no timed assertions in
the tests). Sections so far: ``usv12`` (jaxne against the numpy + scipy baseline on the
12-USV scenario: adaptive with the smooth sign, fixed-step with the exact sgn, compile time) and
``batch`` (a Monte Carlo chunk against sequential rollouts). ``python -m benchmarks.sign_solvers``
measures fixed against adaptive steps on the exact sgn. Scaling in agents follows with the
benchmark issue.
"""

from __future__ import annotations

import argparse
import pathlib
import platform
import time

import jax

import jaxne  # noqa: F401  (float64)

from .batch import batch_vs_sequential
from .usv12 import adaptive, fixed_step

HERE = pathlib.Path(__file__).resolve().parent


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    ap.add_argument("--out", default=str(HERE / "results.json"))
    args = ap.parse_args(argv)
    from jaxne.cli import _use_all_cpu_cores

    _use_all_cpu_cores(None)  # the batch is sharded over one CPU device per core
    samples, t1 = (8, 0.2) if args.quick else (256, 2.0)
    results = {"machine": {"platform": platform.platform(), "processor": platform.processor(),
                           "cpus": __import__("os").cpu_count(), "jax": jax.__version__,
                           "backend": jax.default_backend()},
               "quick": args.quick, "date": time.strftime("%Y-%m-%d")}
    ad = adaptive(0.05 if args.quick else 1.0)
    fx = fixed_step(200, 10) if args.quick else fixed_step()
    results["usv12"] = {**ad, **fx}
    b = batch_vs_sequential(samples, t1)
    results["batch"] = {**b, f"per_sample_ratio_{samples}": b["per_sample_ratio"]}
    from jaxne._io import atomic_write_json

    atomic_write_json(args.out, results)
    u = results["usv12"]
    lines = ["| benchmark | value |", "|---|---|",
             f"| 12 USVs, adaptive (tanh), jaxne Tsit5 vs scipy RK45 over {u['t1']} s, after "
             f"compilation | {u['speedup_vs_scipy']:.0f}x ({u['jaxne_s']:.3f} s vs {u['scipy_s']:.1f} s; "
             f"final states differ by {u['final_state_max_rel_difference']:.1e} relative) |",
             f"| 12 USVs, exact sgn, Heun steps per second, jaxne vs numpy loop | "
             f"{u['speedup_fixed_step']:.0f}x ({u['jaxne_steps_per_s']:.0f} vs "
             f"{u['numpy_steps_per_s']:.1f}) |",
             f"| compile time (12 USVs, Tsit5) | {u['compile_s']:.1f} s |",
             f"| batch of {samples} vs {samples} single rollouts (t1 = {t1} s), per-sample ratio | "
             f"{b['per_sample_ratio']:.2f}x |",
             f"| per-sample time, batch / sequential | {b['per_sample_batch_s'] * 1e3:.1f} ms / "
             f"{b['per_sample_sequential_s'] * 1e3:.1f} ms |"]
    table = "\n".join(lines)
    (pathlib.Path(args.out).with_suffix(".md")).write_text(table + "\n")
    print(table)
    print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
