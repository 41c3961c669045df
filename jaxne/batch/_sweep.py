"""One setting at several values on the same samples, batched: the shared part of
:func:`jaxne.sweeps.sweep` and its tasks (:class:`jaxne.batch._tasks.SweepTask`).

:func:`variants` gives the problem at every value and its swept ``(gains, realism)`` stacked
on a leading axis; :func:`sweep_chunk` runs one chunk of samples at every value in one vmapped
rollout (values x samples wide), so one compiled program serves the whole study.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from ..errors import fail
from ._chunks import FIELDS
from ._rollout import batch_rollout, sample_mesh

__all__ = ["sweep_chunk", "swept_stack", "variants"]


def swept_stack(pairs):
    """``(gains, realism)`` pairs, one per value, stacked on a leading axis; a half that is the
    same at every value is ``None`` instead (:func:`jaxne.batch._rollout.batch_rollout` then keeps it
    unbatched, one computation for the whole batch)."""
    def stack(parts):
        leaves = [jax.tree.leaves(p) for p in parts]
        if all(all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(leaves[0], other))
               for other in leaves[1:]):
            return None
        return jax.tree.map(lambda *a: jnp.stack([jnp.asarray(x, float) for x in a]), *parts)

    return stack([p[0] for p in pairs]), stack([p[1] for p in pairs])


def variants(problem, setting: str, values: list) -> tuple[list, tuple]:
    """``problem`` at each of ``values`` of ``setting``, and their stacked ``(gains, realism)``;
    a setting that changes the compiled program is refused (its values cannot share a batch)."""
    if not values:
        fail("values", "the sweep has no values", f"give {setting} at least one value")
    probs = [problem.with_setting(setting, v) for v in values]
    pairs = [(p.gains, p.realism) for p in probs]
    if len({jax.tree.structure(pr) for pr in pairs}) > 1:
        fail(setting, "changes the compiled program (which effects are on, a mode, the delay or a "
             "seed), so its values cannot share one batch", "sweep a numeric setting, or run "
             "each value on its own with --set")
    return probs, swept_stack(pairs)


def sweep_chunk(study, k: int, stacked, V: int) -> list[dict]:
    """Chunk ``k`` of ``study`` at each of the ``V`` values of ``stacked`` in one vmapped
    rollout, value-major (value ``v``, sample ``s`` at ``v W + s``): one dict per value."""
    lo, hi = study.span(k)
    idx = list(range(lo, hi))
    dists, mus, streams = study.inputs(idx)
    W = len(idx)
    tile = lambda a: jnp.concatenate([a] * V)
    dists_t, mus_t, streams = jax.tree.map(tile, dists), jax.tree.map(tile, mus), tile(streams)
    settings = jax.tree.map(lambda a: jnp.repeat(a, W, axis=0), stacked)  # None stays
    devices = jax.local_devices()
    if len(devices) > 1 and (V * W) % len(devices) == 0:  # shard as montecarlo does
        spec = NamedSharding(sample_mesh(devices), PartitionSpec("samples"))
        dists_t, mus_t, streams, settings = jax.device_put((dists_t, mus_t, streams, settings), spec)
    base = study.problem
    res = batch_rollout(study.batch, base.gains, dists_t, mus_t, streams=streams, settings=settings)
    return [{f: np.asarray(res[f])[v * W:(v + 1) * W] for f in FIELDS} for v in range(V)]
