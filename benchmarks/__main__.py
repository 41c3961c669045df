"""``python -m benchmarks [--quick]``: run the measured comparisons, write benchmarks/results.json.

Every number is measured side by side in this one run on this machine (no timed assertions in
the tests). Sections: ``usv12`` (jaxne against the numpy + scipy baseline on the 12-USV
scenario: adaptive with the smooth sign, fixed-step with the exact sgn, compile time),
``rollout`` (``simulate`` per fixed step against a hand-written ``lax.scan`` Heun loop),
``batch`` (a 256-sample Monte Carlo chunk against 256 single rollouts, and samples per second
at batch widths 1 to 1024), ``scaling`` (12 to 768 agents: time per evaluation and per
simulated second, memory, FLOPs against a matmul peak; ``scaling.png``), ``profile`` (the
12-USV field block by block), ``trig`` (float64 sin/cos, ``jnp`` against ``jaxne.trig``) and
``oracle`` (``solve_ne`` with its certificate against NashOpt, :mod:`benchmarks.oracle`). The
``usv12`` and ``batch`` sections also time the numba loop of :mod:`benchmarks.numba_loop` (one
thread) in the same run: ``per_step_ratio_vs_numba`` and ``per_sample_step_ratio_vs_numba``.
``python -m benchmarks.sign_solvers`` measures fixed against adaptive steps on the exact sgn.
``python -m benchmarks --gpu`` (``benchmarks/gpu.sh``) measures the batch and scaling sections on
an accelerator instead and writes ``results.json`` ``gpu`` (:mod:`benchmarks.gpu`).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import time

import jax

import jaxne  # noqa: F401  (float64)

from .batch import batch_sweep, batch_vs_sequential
from .cluster import engine_overhead
from .numba_loop import batch_versus_numba
from .oracle import run as oracle_vs_nashopt
from .profile_field import profile
from .readme import update_readme
from .rollout import per_step
from .scaling import plot, scaling
from .schedule import full_horizon, to_1e3
from .trig import batch_effect
from .trig import compare as compare_trig
from .usv12 import adaptive, adaptive_full_horizon, fixed_step, versus_numba

HERE = pathlib.Path(__file__).resolve().parent


SECTIONS = ("usv12", "rollout", "batch", "scaling", "profile", "trig", "oracle", "cluster")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    ap.add_argument("--out", default=str(HERE / "results.json"))
    ap.add_argument("--only", default=None,
                    help=f"comma-separated sections to rerun (of {', '.join(SECTIONS)}); the others "
                         "are kept from --out and the table is written from all of them")
    ap.add_argument("--readme", action="store_true",
                    help="also write the table into README.md between its <!-- results.md --> marks")
    ap.add_argument("--gpu", action="store_true",
                    help="only the GPU measurements (benchmarks/gpu.py), into results.json 'gpu'")
    ap.add_argument("--budget", type=float, default=420.0,
                    help="with --gpu: seconds to spend measuring (default 420)")
    ap.add_argument("--allow-cpu", action="store_true",
                    help="with --gpu: run on the CPU backend (a smoke test of the script)")
    args = ap.parse_args(argv)
    if args.gpu:
        from .gpu import readme_block
        from .gpu import run as gpu_run

        entry = gpu_run(pathlib.Path(args.out), budget_s=args.budget, allow_cpu=args.allow_cpu,
                        **({"sizes": (12, 24), "widths": (1, 4), "t1": 0.2} if args.quick else {}))
        if args.readme:
            update_readme(HERE.parent / "README.md", readme_block({"gpu": entry}), mark="gpu")
        print(readme_block({"gpu": entry}))
        return entry
    from jaxne.runtime import use_all_cpu_cores

    use_all_cpu_cores(None)  # the batch is sharded over one CPU device per core
    only = SECTIONS if args.only is None else tuple(x.strip() for x in args.only.split(","))
    unknown = [x for x in only if x not in SECTIONS]
    if unknown:
        ap.error(f"unknown section {unknown[0]!r}: use some of {', '.join(SECTIONS)}")
    out = pathlib.Path(args.out)
    results = {}
    if args.only is not None:
        results = json.loads(out.read_text())
        if results.get("quick") != args.quick:
            ap.error(f"{out} was written {'with' if results.get('quick') else 'without'} --quick: "
                     "rerun every section, or match it")
    samples, t1 = (8, 0.2) if args.quick else (256, 2.0)
    today = time.strftime("%Y-%m-%d")
    dates = {k: results.get("dates", {}).get(k, results.get("date")) for k in SECTIONS}
    results["dates"] = {**dates, **{k: today for k in only}}
    results.update({"machine": {"platform": platform.platform(), "processor": _cpu_model(),
                                "cpus": os.cpu_count(), "jax": jax.__version__,
                                "backend": jax.default_backend(), "devices": len(jax.local_devices())},
                    "quick": args.quick, "date": today})
    if "usv12" in only:
        ad = adaptive(0.05 if args.quick else 1.0)
        fx = fixed_step(200, 10) if args.quick else fixed_step()
        # issue 18: to relative error 1e-3 against the hand-written scan, and the full horizon
        sch = to_1e3(1, t_full=20.0, schedule=((10.0, 2.5e-3),)) if args.quick else to_1e3()
        fh = full_horizon(2.0, 10, 1) if args.quick else full_horizon()
        fa = adaptive_full_horizon(0.1) if args.quick else adaptive_full_horizon()
        # issue 29: per Heun step against the numba loop a strong user writes (None without numba)
        nb = versus_numba(0.2, repeats=2) if args.quick else versus_numba()
        results["usv12"] = {**ad, **fx, "wall_to_1e-3_s": sch["wall_to_1e-3_s"],
                            "wall_to_1e-3_ratio_vs_scan": sch["wall_to_1e-3_ratio_vs_scan"],
                            "speedup_per_heun_step": fh["speedup_per_heun_step"],
                            "per_step_ratio_vs_numba": nb["per_step_ratio_vs_numba"],
                            "to_1e-3": sch, "full_horizon": {**fh, "adaptive": fa}, "numba": nb}
    if "rollout" in only:
        results["rollout"] = per_step(2.0 if args.quick else 20.0)
    if "batch" in only:
        b = batch_vs_sequential(samples, t1)
        results["batch"] = {**b, f"per_sample_ratio_{samples}": b["per_sample_ratio"],
                            **batch_versus_numba(b, steps=200 if args.quick else 20_000)}
        widths = (1, 8) if args.quick else (1, 4, 16, 64, 256, 1024)
        sweep = batch_sweep(widths, t1, single_calls=2 if args.quick else 16)
        results["batch"]["sweep"] = sweep
        for w, ratio in sweep["per_sample_ratio"].items():  # the 256 entry stays the side-by-side one
            results["batch"].setdefault(f"per_sample_ratio_{w}", ratio)
    if "scaling" in only:
        sizes = (12, 24) if args.quick else (12, 48, 192, 768)
        results["scaling"] = scaling(sizes, sim_seconds=0.01 if args.quick else None,
                                     evals=3 if args.quick else None)
        plot(results["scaling"], out.with_name("scaling.png"))
    if "profile" in only:
        results["profile"] = profile(iterations=100, repeats=1) if args.quick else profile()
    if "trig" in only:
        results["trig"] = compare_trig(10_000, 2) if args.quick else compare_trig()
        # the A/B recompiles the rollouts (about 40 s even at --quick sizes): full runs only
        results["trig"]["batch"] = None if args.quick else batch_effect(samples, t1, 8,
                                                                       reference=results["batch"])
    if "oracle" in only:
        results["oracle"] = oracle_vs_nashopt((12, 24), 1) if args.quick else oracle_vs_nashopt()
    if "cluster" in only:  # issue 34: what a task engine costs against one process
        results["cluster"] = engine_overhead(8, 0.2, 2) if args.quick else engine_overhead()
    from jaxne.io import atomic_write_json

    atomic_write_json(args.out, results)
    table = results_table(results)
    (out.with_suffix(".md")).write_text(table + "\n")
    if args.readme:
        update_readme(HERE.parent / "README.md", table)
        from .gpu import readme_block

        update_readme(HERE.parent / "README.md", readme_block(results), mark="gpu")
        if "oracle" in only:  # its own table, from the same run
            from .oracle import table as oracle_table

            update_readme(HERE.parent / "README.md", oracle_table(results["oracle"]), mark="oracle")
    print(table)
    print(f"wrote {args.out}")
    return results


def results_table(results: dict) -> str:
    """The README's benchmark table, from a results.json's contents."""
    u, ro, b, sc = results["usv12"], results["rollout"], results["batch"], results["scaling"]
    sweep, samples, t1 = b["sweep"], b["samples"], b["t1"]
    m = results["machine"]
    lines = [f"Measured on {results['date']} on {m['processor']}, {m['cpus']} cores, {m['platform']}, "
             f"jax {m['jax']} on {m['backend'].upper()} ({m['devices']} devices for the batches), "
             "float64" + (" (--quick sizes: a smoke test, not a measurement)" if results["quick"] else "")
             + ":", ""]
    older = {k: d for k, d in results.get("dates", {}).items() if d != results["date"]}
    if older:
        lines += ["Sections kept from earlier runs on this machine (`python -m benchmarks --only`): "
                  + ", ".join(f"{k} ({d})" for k, d in older.items()) + ".", ""]
    lines += ["| benchmark | value |", "|---|---|",
             f"| 12 USVs, adaptive (tanh), jaxne Tsit5 vs scipy RK45 over {u['t1']} s, after "
             f"compilation | {u['speedup_vs_scipy']:.0f}x ({u['jaxne_s']:.3f} s vs {u['scipy_s']:.3f} s; "
             f"final states differ by {u['final_state_max_rel_difference']:.1e} relative) |",
             f"| 12 USVs, exact sgn, Heun steps per second, jaxne vs numpy loop | "
             f"{u['speedup_fixed_step']:.1f}x ({u['jaxne_steps_per_s']:.0f} vs "
             f"{u['numpy_steps_per_s']:.1f}) |",
             f"| compile time (12 USVs, Tsit5) | {u['compile_s']:.1f} s |"]
    if "to_1e-3" in u:
        s, f = u["to_1e-3"], u["full_horizon"]
        a = f["adaptive"]
        sched = ", ".join(f"{h:g} s from {t:g} s" for t, h in s["dt_after"])
        lines += [
            f"| 12 USVs, exact sgn, to relative error {s['threshold']:g}: `simulate` (Heun, dt "
            f"{s['dt']:g} s, then {sched}) vs a hand-written lax.scan Heun loop at dt "
            f"{s['dt_scan']:g} s | {s['wall_to_1e-3_ratio_vs_scan']:.2f}x ({s['wall_to_1e-3_s']:.1f} s "
            f"vs {s['wall_to_1e-3_scan_s']:.1f} s; {s['steps_to_1e-3']} vs {s['steps_to_1e-3_scan']} "
            f"steps; reached at t = {s['time_to_1e-3_s']:g} s vs {s['time_to_1e-3_scan_s']:g} s; "
            f"error at {s['t_full']:g} s {s['error_at_t_full']:.3g} vs {s['error_at_t_full_scan']:.3g}; "
            f"`simulate` at dt {s['dt']:g} s throughout: {s['wall_to_1e-3_ratio_vs_scan_plain_dt']:.2f}x) |",
            f"| 12 USVs, exact sgn, Heun at dt {f['dt']:g} s over {f['t1']:g} s: per step, jaxne vs "
            f"numpy loop | {f['speedup_per_heun_step']:.1f}x ({f['jaxne_us_per_heun_step']:.1f} us vs "
            f"{f['numpy_us_per_heun_step']:.0f} us; jaxne's fixed cost per call "
            f"{1e3 * f['jaxne_fixed_cost_per_call_s']:.1f} ms apart; whole horizon "
            f"{f['jaxne_full_horizon_s']:.1f} s vs {f['numpy_full_horizon_estimate_s']:.0f} s "
            f"(numpy extrapolated from {f['numpy_steps']} steps), "
            f"{f['speedup_full_horizon']:.1f}x) |",
            f"| 12 USVs, adaptive (tanh) over {a['t1']:g} s, jaxne Tsit5 vs scipy RK45 | "
            f"{a['speedup_vs_scipy']:.1f}x ({a['jaxne_s']:.1f} s vs {a['scipy_s']:.1f} s; jaxne's fixed "
            f"cost per call {1e3 * a['jaxne_fixed_cost_per_call_s']:.0f} ms apart; "
            f"{a['jaxne_steps']} Tsit5 steps vs {a['scipy_rhs_evaluations']} RK45 evaluations; final "
            f"states differ by {a['final_state_max_rel_difference']:.1e} relative) |"]
    nb = u.get("numba") or {}
    if nb.get("per_step_ratio_vs_numba") is not None:  # rows from issue 29 on: absent before
        lines.append(f"| 12 USVs, exact sgn, Heun at dt {nb['dt']:g} s over {nb['t1']:g} s: per step, "
                     f"jaxne `simulate` vs a numba loop (one thread) | {nb['per_step_ratio_vs_numba']:.1f}x "
                     f"numba's time ({nb['jaxne_us_per_step']:.1f} us vs {nb['numba_us_per_step']:.1f} us) |")
    lines += [f"| 12 USVs, exact sgn, Heun: `simulate` vs a hand-written lax.scan loop, per step "
              f"({ro['t1']:g} s) | {ro['per_step_ratio_vs_scan']:.2f}x ({ro['simulate_us_per_step']:.1f} us "
              f"vs {ro['scan_us_per_step']:.1f} us; fixed cost per call "
              f"{1e3 * ro['fixed_cost_per_call_s']:.1f} ms) |",
              f"| batch of {samples} vs {samples} single rollouts (t1 = {t1} s), per-sample ratio | "
              f"{b['per_sample_ratio']:.2f}x |",
              f"| per-sample time, batch / sequential | {b['per_sample_batch_s'] * 1e3:.1f} ms / "
              f"{b['per_sample_sequential_s'] * 1e3:.1f} ms |"]
    if b.get("per_sample_step_ratio_vs_numba") is not None:
        lines.append(f"| batch of {samples}, per sample and Heun step, vs the numba loop's step (one "
                     f"thread) | {b['per_sample_step_ratio_vs_numba']:.2f}x numba's time "
                     f"({1e6 * b['per_sample_step_s']:.2f} us vs {1e6 * b['numba_s_per_step']:.2f} us) |")
    for r in sweep["rows"]:
        share = r["flops_per_s"] / sc["matmul_peak_flops_per_s"]
        lines.append(f"| batch width {r['width']} (t1 = {t1} s): samples per second, per-sample ratio to "
                     f"width 1, share of matmul peak | {r['samples_per_s']:.1f}/s, "
                     f"{r['per_sample_ratio']:.2f}x, {100 * share:.2g} % |")
    for r in sc["rows"]:
        lines.append(f"| {r['n']} agents: per evaluation, per simulated second, memory, FLOPs, share "
                     f"of matmul peak | {r['per_eval_s'] * 1e3:.3g} ms, {r['per_sim_second_s']:.3g} s, "
                     f"{r['memory_bytes'] / 2**20:.3g} MiB, {r['flops_per_eval']:.3g}, "
                     f"{100 * r['fraction_of_peak']:.2g} % |")
    lines.append(f"| scaling exponents: per evaluation, per simulated second, memory, FLOPs | "
                 f"{sc['exponent']:.2f}, {sc['exponent_per_sim_second']:.2f}, "
                 f"{sc['exponent_memory']:.2f}, {sc['exponent_flops']:.2f} |")
    lines.append(f"| float64 matmul peak (XLA, this machine) | "
                 f"{sc['matmul_peak_flops_per_s'] / 1e9:.1f} GFLOP/s |")
    pr = results["profile"]
    lines += [f"| 12 USVs, one evaluation in a compiled loop: {k} | {v:.1f} us |"
              for k, v in pr["microseconds"].items()]
    lines.append(f"| 12 USVs, numpy right-hand side of the baseline, per evaluation | "
                 f"{pr['numpy_rhs_ms']:.2f} ms ({pr['numpy_over_jaxne_per_eval']:.0f}x) |")
    for k in ("sin", "cos"):
        r = results["trig"][k]
        lines.append(f"| float64 {k}, jaxne.trig vs jnp, ns per element | {r['speedup']:.1f}x "
                     f"({r['jaxne_ns']:.2f} vs {r['jnp_ns']:.2f}; largest difference "
                     f"{r['max_abs_difference']:.1e}) |")
    tb = results["trig"]["batch"]
    if tb:
        lines.append(f"| {samples}-sample batch and single rollouts, jnp.sin/cos vs jaxne.trig, ms per "
                     f"sample | batch {tb['jnp']['per_sample_batch_s'] * 1e3:.1f} vs "
                     f"{tb['jaxne_trig']['per_sample_batch_s'] * 1e3:.1f}, single "
                     f"{tb['jnp']['per_sample_single_s'] * 1e3:.1f} vs "
                     f"{tb['jaxne_trig']['per_sample_single_s'] * 1e3:.1f} (ratio "
                     f"{tb['jnp']['per_sample_ratio']:.1f}x vs "
                     f"{tb['jaxne_trig']['per_sample_ratio']:.1f}x) |")
    for r in results["oracle"]["rows"]:
        against = (f"{r['speedup_vs_nashopt']:.2g}x NashOpt's fastest ({r['nashopt_fastest']}, "
                   f"{r['nashopt_fastest_s']:.3f} s; answers agree to {r['max_rel_difference']:.0e})"
                   if "speedup_vs_nashopt" in r else "NashOpt not installed")
        lines.append(f"| oracle, {r['n']} agents: `solve_ne` with its certificate, against NashOpt | "
                     f"{r['jaxne_s']:.3f} s; {against} |")
    cl = results.get("cluster") or {}
    if "warm_ratio" in cl:  # rows from issue 34 on: absent before
        lines.append(f"| {cl['samples']} samples of {cl['scenario']} over {cl['t1']:g} s: a Dask "
                     f"LocalCluster of {cl['cluster_workers']} worker processes (one task per "
                     f"{cl['chunk']}-sample chunk) "
                     f"vs this process on {cl['in_process_devices']} devices | {cl['cold_ratio']:.2f}x the "
                     f"time with the workers' set-up ({cl['cluster_cold_s']:.1f} s vs "
                     f"{cl['in_process_s']:.1f} s),"
                     f" {cl['warm_ratio']:.2f}x on warm workers ({cl['cluster_warm_s']:.1f} s vs "
                     f"{cl['in_process_compiled_s']:.1f} s); results identical: {cl['identical']} |")
    return "\n".join(lines)


def _cpu_model() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


if __name__ == "__main__":
    main()
