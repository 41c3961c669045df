"""What a batched study fixes before its first chunk, and one chunk of it: the shared part of
Monte Carlo and sweeps (and every check they make), so that their chunk loops cannot drift.

:func:`prepare` checks the sample count, the chunk width, the key, the horizon, the solver
against the sign, and that the saved results fit in memory; it solves the reference NE once and
builds the loop with a template disturbance of the sampled kind. :meth:`Study.inputs` draws a
chunk's samples (each from ``fold_in(key, index)``, so a sample does not depend on chunking,
sharding or the number of processes) and refuses non-physical sampled plants.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from .._memory import check_fits
from .._options import check_horizon
from ..errors import fail
from ._chunks import FIELDS, as_key, config_hash
from ._draws import MCConfig, check_sampled_plants, config_of, sample_batch
from ._options import StudyOptions, count
from ._rollout import Batch, batch_rollout, sample_mesh

if TYPE_CHECKING:
    from .._problem import Problem
    from ..dynamics import ClosedLoop, Gains, LoopState

__all__ = ["Study", "prepare"]


@dataclasses.dataclass(frozen=True)
class Study:
    """A checked, set-up batched study of ``problem``: ``n_samples`` in chunks of ``chunk``
    (``width`` with the padding that makes a chunk divisible by the ``devices``), drawn from
    ``key`` within ``cfg``, with ``gains``, on ``batch`` (a :class:`jaxne.batch.Batch`: the
    loop, ``y0``, ``x_star`` and the save times ``ts`` over ``[0, t1]``). ``seed`` and
    ``key_words`` are the key as the chunk files record it."""

    problem: Problem
    key: jax.Array
    seed: int | None
    key_words: list
    n_samples: int
    chunk: int
    width: int
    cfg: MCConfig
    gains: Gains
    devices: list
    batch: Batch

    @property
    def t1(self) -> float:
        """The horizon."""
        return self.batch.t1

    @property
    def ts(self) -> jax.Array:
        """The save times."""
        return self.batch.ts

    @property
    def loop(self) -> ClosedLoop:
        """The batch's closed loop (with the template disturbance)."""
        return self.batch.loop

    @property
    def y0(self) -> LoopState:
        """The batch's initial state."""
        return self.batch.y0

    @property
    def n_chunks(self) -> int:
        """Chunks of ``chunk`` samples covering ``n_samples``."""
        return -(-self.n_samples // self.chunk)

    def meta(self) -> dict:
        """What every chunk file of this study records (its configuration hash included)."""
        return {"seed": self.seed, "key": self.key_words, "n_samples": self.n_samples,
                "chunk": self.chunk, "t1": self.t1,
                "config": config_hash(self.problem, self.n_samples, self.key_words, self.t1,
                                      self.chunk, self.cfg, self.gains)}

    def span(self, k: int) -> tuple[int, int]:
        """The sample indices ``[lo, hi)`` of chunk ``k``."""
        return k * self.chunk, min((k + 1) * self.chunk, self.n_samples)

    def inputs(self, indices) -> tuple:
        """``(dists, mus, streams)`` of the samples ``indices``, the sampled plants checked."""
        dists, mus = sample_batch(self.problem, self.key, indices, self.t1, self.cfg)
        check_sampled_plants(self.loop, self.y0.x, mus, indices)
        return dists, mus, jnp.asarray(indices, jnp.uint32)

    def run(self, k: int) -> dict:
        """Chunk ``k`` as one vmapped rollout, padded to ``width`` by repeating its last sample
        and sharded over the devices: each of :data:`FIELDS` with the chunk's samples first."""
        lo, hi = self.span(k)
        idx = list(range(lo, hi)) + [hi - 1] * (self.width - (hi - lo))
        sharding = NamedSharding(sample_mesh(self.devices), PartitionSpec("samples"))
        dists, mus, streams = jax.device_put(self.inputs(idx), sharding)
        res = batch_rollout(self.batch, self.gains, dists, mus, streams=streams)
        return {f: np.asarray(res[f])[: hi - lo] for f in FIELDS}


def prepare(problem, n_samples: int, key, options: StudyOptions, *, values: int = 1,
            check=None) -> Study:
    """Check and set up a batched study of ``problem`` (what :func:`jaxne.montecarlo.montecarlo`
    and :func:`jaxne.sweeps.sweep` share) run with ``options`` (:class:`StudyOptions`);
    ``values``: how many values of a swept setting run on every sample (the memory check counts
    them all); ``check``: a verb's own check (its output folder), called after the arguments
    are checked and before the reference NE is solved.

    A chunk wider than the study is cut to ``n_samples``: it would only compute padding.
    """
    from ..equilibrium._oracle import solve_ne

    n_samples = count(n_samples, "n_samples", "pass --samples N >= 1")
    chunk = min(count(options.chunk, "chunk", "pass --chunk C >= 1"), n_samples)
    key, seed, key_words = as_key(key)
    t1 = check_horizon(problem.t1 if options.t1 is None else options.t1, "t1", "pass --t1 T > 0")
    if problem.options.solver == "tsit5" and problem.loop.sign == "exact":
        fail("simulation.solver", "adaptive steps collapse on the exact sgn (see jaxne.rollout)",
             "use solver = 'heun' with sign = 'exact', or sign = 'tanh'")
    cfg = config_of(problem, options.config)
    devices = list(options.devices or jax.local_devices())
    width = -(-chunk // len(devices)) * len(devices)  # padded chunk width, divisible by the devices
    every = float(problem.options.save_every)
    check_memory(problem, values * n_samples, values * width, t1, every, cfg)
    if check is not None:
        check()
    batch = Batch.of(problem, t1, cfg, solve_ne(problem.game).x)
    return Study(problem, key, seed, key_words, n_samples, chunk, width, cfg,
                 options.gains or problem.gains, devices, batch)


def check_memory(problem, n_samples, width, t1, every, cfg) -> None:
    """Refuse a study whose results cannot fit in memory: every sample's saved series (kept per
    chunk, joined, and written: three copies) and one chunk's inputs and outputs."""
    n, r = problem.game.n, problem.game.r
    T = t1 / every + 2
    per_sample = 2 * T + 2 * n + 2  # error, effort, peak_u, d_hat, mu_error, finite
    noise = (t1 / cfg.noise_interval + 2) * n * r  # the piecewise-constant noise of one sample
    chunk = width * (noise + 3 * T + n * n * r + 6 * n * r)
    check_fits(8.0 * (3 * n_samples * per_sample + chunk), "n_samples / t1",
               f"{n_samples} samples over {t1:g} s saved every {every:g} s",
               "run fewer samples per --out folder (--samples), a shorter --t1, or save less often "
               "(a larger save_every)")
