"""GPU numbers (issue 18, item 3): scaling from 12 to 3,072 agents and batches of up to 4,096
samples, on whatever accelerator jax sees, within a time budget.

``python -m benchmarks --gpu`` (or ``benchmarks/gpu.sh``, which installs the CUDA jax wheel
first) runs :func:`run` and writes ``results.json`` ``gpu``, with the device named; the other
sections are kept. The same measurements as the CPU sections, on the accelerator:

- ``batch``: :func:`benchmarks.batch.batch_sweep` on usv-monotone (samples per second at each
  batch width, per-sample ratio to width 1), widths 1 to 4,096;
- ``scaling``: :func:`benchmarks.scaling.measure` for 12 to 3,072 agents (time per evaluation in
  a compiled loop, per simulated second, memory, FLOPs against a matmul peak measured in the
  same run).

The budget (default 420 s, so that the script with its installs stays under 8 minutes) is
checked before each size and width: what does not fit is listed under ``skipped`` with the
reason, never guessed. ``results.json`` is written after every measurement, so a run cut short
keeps what it measured.
"""

from __future__ import annotations

import json
import pathlib
import time

import jax

from jaxne.io import atomic_write_json

from .batch import batch_sweep
from .scaling import matmul_peak, measure, summarise

SIZES = (12, 48, 192, 768, 3072)
WIDTHS = (1, 16, 256, 1024, 4096)
BUDGET_S = 420.0


def device_name() -> str:
    """The first device in words, e.g. ``NVIDIA H100 80GB HBM3 (gpu, 1 device)``."""
    d = jax.devices()[0]
    return f"{getattr(d, 'device_kind', str(d))} ({jax.default_backend()}, {len(jax.devices())} device" \
           f"{'s' if len(jax.devices()) > 1 else ''})"


def run(out: pathlib.Path, *, budget_s: float = BUDGET_S, sizes=SIZES, widths=WIDTHS, t1: float = 2.0,
        allow_cpu: bool = False) -> dict:
    """Measure, writing ``out``'s ``gpu`` entry after every step; return the entry."""
    if jax.default_backend() == "cpu" and not allow_cpu:
        raise SystemExit("benchmarks --gpu: jax sees no accelerator (backend cpu). Install the CUDA "
                         "wheel (benchmarks/gpu.sh does) or pass --allow-cpu for a smoke run.")
    start = time.perf_counter()
    data = json.loads(out.read_text()) if out.exists() else {}
    entry = {"device": device_name(), "backend": jax.default_backend(), "jax": jax.__version__,
             "date": time.strftime("%Y-%m-%d"), "budget_s": budget_s, "skipped": [],
             "batch": {"t1": t1, "rows": []}, "scaling": {"rows": []}}

    def save():
        entry["wall_s"] = time.perf_counter() - start
        data["gpu"] = entry
        atomic_write_json(out, data)

    def left() -> float:
        return budget_s - (time.perf_counter() - start)

    def attempt(what: str, growth: float, last: float, measure_it):
        """``measure_it()``, unless the budget left is under ``growth`` times the last
        measurement's time (plus 20 s), or it fails (out of memory): then recorded under
        ``skipped`` with the reason. Returns ``(result or None, seconds it took)``."""
        if left() < growth * last + 20:
            entry["skipped"].append({"what": what, "why": f"{left():.0f} s of the budget left"})
            return None, last
        t = time.perf_counter()
        try:
            return measure_it(), time.perf_counter() - t
        except Exception as e:  # noqa: BLE001  (out of memory: record it and go on)
            entry["skipped"].append({"what": what, "why": f"{type(e).__name__}: {e}"[:300]})
            return None, last
        finally:
            save()

    # batches: one compiled program per width; the widest first to fail is the memory limit
    last = 0.0
    for w in widths:
        res, last = attempt(f"batch width {w}", 2, last,
                            lambda w=w: batch_sweep((1, w) if w > 1 else (1,), t1, single_calls=4))
        if res is not None:
            row = res["rows"][-1]
            row["per_sample_ratio"] = res["rows"][0]["per_sample_s"] / row["per_sample_s"]
            entry["batch"]["rows"].append(row)
            entry["batch"]["flops_per_eval"] = res["flops_per_eval"]
            save()

    # scaling in the number of agents
    peak = matmul_peak(4096 if jax.default_backend() != "cpu" else 512)
    rows, last = [], 0.0
    for n in sizes:
        row, last = attempt(f"{n} agents", 3, last,
                            lambda n=n: measure(n, 0.2 if n <= 192 else 0.05, max(10, 20000 // n)))
        if row is not None:
            rows.append(row)
            entry["scaling"] = summarise(rows, peak)
            save()
    save()
    return entry


def readme_block(results: dict) -> str:
    """The README's GPU paragraph, from ``results.json`` (``gpu`` when measured)."""
    g = results.get("gpu")
    what = (f"`benchmarks/gpu.sh` on one GPU machine installs the CUDA jax wheel, then runs the "
            f"batch sweep on usv-monotone at widths {', '.join(f'{w:,}' for w in WIDTHS)} and the "
            f"scaling from {SIZES[0]:,} to {SIZES[-1]:,} agents within {BUDGET_S / 60:.0f} minutes "
            "of measuring (the script, installs included, stays under 8), writing `results.json` "
            "`gpu` with the device named.")
    if not g:
        return what + (" No GPU has been measured yet: until the script has run on a GPU machine, "
                       "this README quotes no GPU figure.")
    lines = [what, "", f"On {g['device']}, jax {g['jax']}, {g['date']} (`benchmarks/gpu.sh`, "
             f"{g['wall_s']:.0f} s):", "", "| measurement | value |", "|---|---|"]
    for r in g["batch"]["rows"]:
        lines.append(f"| usv-monotone, batch width {r['width']} (t1 = {g['batch']['t1']:g} s): samples "
                     f"per second, per-sample ratio to width 1 | {r['samples_per_s']:.1f}/s, "
                     f"{r['per_sample_ratio']:.1f}x |")
    for r in g["scaling"]["rows"]:
        lines.append(f"| {r['n']} agents: per evaluation, per simulated second, memory, share of "
                     f"matmul peak | {r['per_eval_s'] * 1e3:.3g} ms, {r['per_sim_second_s']:.3g} s, "
                     f"{r['memory_bytes'] / 2**20:.3g} MiB, {100 * r['fraction_of_peak']:.2g} % |")
    for s in g["skipped"]:
        lines.append(f"| {s['what']} | not measured: {s['why']} |")
    return "\n".join(lines)
