"""A swept setting in one batched call against the settings run one by one (issue 16).

``python -m benchmarks.realism_sweep``: on usv-monotone, V = 16 values of one setting times S
samples each, for three settings: the dropout probability, the thrust limit and the sensing
noise. Both sides run compiled rollouts of the same loop on the same samples, in one process,
compilation excluded (each program is called once before timing):

- **one by one**: for each value, one call of width S (``jaxne.batch.Batch.rollout``
  with the loop's ``Realism`` at that value: the values are pytree leaves, so every value
  reuses one compiled program), as a competent user sweeping with the API would;
- **batched**: one call of width V x S with the setting vmapped alongside the samples (what
  ``jaxne.montecarlo.sweep`` and ``jaxne montecarlo --sweep`` do).

Both sides shard a batch over the CPU devices (one per core, as ``jaxne montecarlo`` does)
when its width divides among them: a single rollout cannot be split, a batch can. Reported
per sample, for S = 1 (a sweep of single rollouts) and S = 4; the results agree to 1e-10.

Why the settings differ: the NE-seeking dynamics (EstAct, TrackGrad, LagMulti, AuxSys) never
measure the plant, so under ``vmap`` they stay one computation shared by every sample of a
batch, as long as nothing they read is batched. A thrust limit or sensing noise changes only
the plants and controllers; the sweep passes the unswept gains unbatched
(:func:`jaxne.batch._sweep.swept_stack`), so that sharing holds across samples and values. Packet
losses are drawn per sample, so with dropout each sample's NE-seeking dynamics differ and are
computed once per sample on both sides.
Writes ``results.json`` ``realism_sweep`` (``setting``/``rows``: the dropout sweep, as before;
``by_setting``: every setting).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

import jaxne  # noqa: F401  (float64)
from jaxne import solve_ne
from jaxne.batch import Batch, MCConfig, sample_batch
from jaxne.batch._rollout import sample_mesh
from jaxne.batch._sweep import swept_stack
from jaxne.io import atomic_write_json
from jaxne.scenarios import load

from .readme import README, update_readme

HERE = pathlib.Path(__file__).resolve().parent
SWEEPS = {  # 16 values each
    "communication.dropout": tuple(round(0.05 * k, 2) for k in range(16)),  # 0 to 0.75
    "actuators.limit": tuple(float(v) for v in np.geomspace(10.0, 1e5, 16)),  # N (and N m)
    "sensing.noise": tuple(round(0.02 * k, 2) for k in range(16)),  # 0 to 0.3 m (and rad)
}


def compare(setting: str, samples: int, t1: float = 2.0, repeats: int = 3) -> dict:
    """Time V values of ``setting`` x ``samples`` samples one value at a time and as one batch."""
    values = SWEEPS[setting]
    base = load("usv-monotone", {setting: values[0]})
    variants = [base.with_setting(setting, v) for v in values]
    cfg = MCConfig()
    batch = Batch.of(base, t1, cfg, solve_ne(base.game).x)  # saved on the problem's grid
    dists, mus = sample_batch(base, jax.random.PRNGKey(0), range(samples), t1, cfg)
    streams = jnp.arange(samples, dtype=jnp.uint32)
    V = len(values)
    pairs = swept_stack([(p.gains, p.realism) for p in variants])  # what jaxne.sweeps.sweep passes

    def shard(tree, width):
        devices = jax.local_devices()
        if len(devices) > 1 and width % len(devices) == 0:
            return jax.device_put(tree, NamedSharding(sample_mesh(devices), PartitionSpec("samples")))
        return tree

    dists, mus, streams = shard((dists, mus, streams), samples)

    def one(i):
        b = dataclasses.replace(batch, loop=batch.loop.with_realism(variants[i].realism))
        return jax.block_until_ready(b.rollout(base.gains, dists, mus, streams=streams))

    tile = lambda a: jnp.concatenate([a] * V)  # noqa: E731
    big = shard((jax.tree.map(tile, dists), jax.tree.map(tile, mus), tile(streams),
                 jax.tree.map(lambda a: jnp.repeat(a, samples, axis=0), pairs)), V * samples)

    def batched():
        d, m, s, g = big
        return jax.block_until_ready(batch.rollout(base.gains, d, m, streams=s, settings=g))

    one(0), batched()  # compile both
    seq_runs, bat_runs = [], []
    for _ in range(repeats):  # interleaved, so that a burst of load hits both sides
        t = time.perf_counter()
        seq = [one(i) for i in range(V)]
        seq_runs.append(time.perf_counter() - t)
        t = time.perf_counter()
        bat = batched()
        bat_runs.append(time.perf_counter() - t)
    diff = max(float(np.abs(np.asarray(bat["error"][i * samples:(i + 1) * samples])
                            - np.asarray(seq[i]["error"])).max()) for i in range(V))
    t_seq, t_bat = float(np.median(seq_runs)), float(np.median(bat_runs))
    n = V * samples
    return {"setting": setting, "values": V, "samples_per_value": samples, "t1": t1, "one_by_one_s": t_seq,
            "batched_s": t_bat, "one_by_one_runs_s": seq_runs, "batched_runs_s": bat_runs,
            "per_sample_one_by_one_s": t_seq / n, "per_sample_batched_s": t_bat / n,
            "per_sample_ratio": t_seq / t_bat, "max_abs_difference": diff}


def readme_block(entry: dict) -> str:
    """The README's table, from ``results.json`` ``realism_sweep``."""
    rows = [r for b in entry.get("by_setting", [{"rows": entry["rows"]}]) for r in b["rows"]]
    lines = [f"On `{entry['scenario']}` over {rows[0]['t1']:g} s ({entry['devices']} "
             f"{entry['backend']} devices, {entry['date']}):", "",
             "| setting | values x samples | one by one (ms per sample) | batched (ms per sample) "
             "| ratio | max difference |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| `{r.get('setting', entry['setting'])}` | {r['values']} x {r['samples_per_value']} | "
                     f"{r['per_sample_one_by_one_s'] * 1e3:.1f} | {r['per_sample_batched_s'] * 1e3:.1f} | "
                     f"{r['per_sample_ratio']:.1f}x | {r['max_abs_difference']:.0e} |")
    best = max(rows, key=lambda r: r["per_sample_ratio"])
    met = [r for r in rows if r["per_sample_ratio"] >= 5]
    lines += ["", f"Best ratio {best['per_sample_ratio']:.1f}x (`{best.get('setting', entry['setting'])}`, "
              f"{best['values']} x {best['samples_per_value']}); issue 16's goal was 5x: "
              + (f"met in {len(met)} of {len(rows)} rows, " if met else "not met on these devices, and ")
              + "not in the others. A batch of this loop is bound by arithmetic, a "
              "single rollout by kernel launches. The NE-seeking dynamics never see the plant, so "
              "a batch computes them once when nothing they read varies: a thrust limit or sensing "
              "noise swept over single rollouts shares them across every value. With several "
              "samples per value the one-by-one side is itself a batch that shares them among its "
              "samples, and with dropout each sample draws its own packet losses, so its "
              "NE-seeking dynamics are its own on both sides."]
    return "\n".join(lines)


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", action="store_true",
                    help="only write the README table from results.json (no measuring)")
    args = ap.parse_args(argv)
    from jaxne.runtime import use_all_cpu_cores

    use_all_cpu_cores(None)  # one CPU device per core, as jaxne montecarlo
    out = HERE / "results.json"
    data = json.loads(out.read_text()) if out.exists() else {}
    if args.readme:
        update_readme(README, "\n" + readme_block(data["realism_sweep"]) + "\n", mark="realism-sweep")
        return
    by = [{"setting": k, "rows": [compare(k, s) for s in (1, 4)]} for k in SWEEPS]
    rows = [r for b in by for r in b["rows"]]
    data["realism_sweep"] = {"scenario": "usv-monotone", "setting": "communication.dropout",
                             "rows": by[0]["rows"], "by_setting": by,
                             "backend": jax.default_backend(),
                             "devices": len(jax.local_devices()),
                             "date": time.strftime("%Y-%m-%d")}
    atomic_write_json(out, data)
    for r in rows:
        print(f"{r['setting']}: {r['values']} values x {r['samples_per_value']} samples: one by one "
              f"{r['per_sample_one_by_one_s'] * 1e3:.1f} ms/sample, batched "
              f"{r['per_sample_batched_s'] * 1e3:.1f} ms/sample: {r['per_sample_ratio']:.1f}x "
              f"(max difference {r['max_abs_difference']:.1e})")


if __name__ == "__main__":
    main()
