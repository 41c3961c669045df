"""``python -m benchmarks [--quick]``: run the measured comparisons, write benchmarks/results.json.

Every number is measured side by side in this one run on this machine (no timed assertions in
the tests). Sections so far: ``batch`` (a Monte Carlo chunk against sequential rollouts) and
``sign_solvers`` (fixed against adaptive steps on the exact sgn). The scipy baseline and
scaling sections follow with the benchmark issue.
"""

from __future__ import annotations

import argparse
import pathlib
import platform
import time

import jax

import jaxne  # noqa: F401  (float64)

from .batch import batch_vs_sequential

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
    b = batch_vs_sequential(samples, t1)
    results["batch"] = {**b, f"per_sample_ratio_{samples}": b["per_sample_ratio"]}
    from jaxne._io import atomic_write_json

    atomic_write_json(args.out, results)
    lines = ["| benchmark | value |", "|---|---|",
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
