"""What Monte Carlo, sweeps and tuning draw for each sample: a disturbance and the true plant
parameters, from ``jax.random.fold_in(key, sample_index)`` within :class:`MCConfig`'s bounds."""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..disturbances import Sinusoids, SquareWaves
from ..dynamics import stack_plants
from ..errors import fail
from ..plants.base import inertia_defects, stacked_inertias

__all__ = ["MCConfig", "MCDisturbance", "PiecewiseNoise", "check_sampled_plants", "nominal_mu",
           "sample_batch", "sample_inputs"]


class MCConfig(eqx.Module):
    """Bounds of the random inputs (physical units of the plant's frame), checked when made (a
    bad value names its field, ``config.NAME``).

    ``amplitude``: total sinusoid amplitude per channel; ``max_frequency`` (rad/s);
    ``components``: sinusoids per channel; ``square_amplitude``, ``square_max_frequency``;
    ``noise_amplitude`` and ``noise_interval`` (s) of the piecewise-constant noise;
    ``mu_spread``: relative spread of the true plant parameters around the nominal ones.
    """

    amplitude: float = 3.0
    max_frequency: float = 1.0
    components: int = 2
    square_amplitude: float = 0.5
    square_max_frequency: float = 0.5
    noise_amplitude: float = 0.2
    noise_interval: float = 1.0
    mu_spread: float = 0.2

    def __check_init__(self):
        for name in ("amplitude", "max_frequency", "square_amplitude", "square_max_frequency",
                     "noise_amplitude", "noise_interval", "mu_spread"):
            v = getattr(self, name)
            ok = not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))
            ok = ok and math.isfinite(v) and (v > 0 if name == "noise_interval" else v >= 0)
            want = "> 0" if name == "noise_interval" else ">= 0"
            if name == "mu_spread":  # a relative spread of 1 or more allows zero or negative masses
                ok, want = ok and v < 1, "in [0, 1)"
            if not ok:
                fail(f"config.{name}", f"must be a finite number {want}, got {v!r}",
                     f"pass MCConfig({name}=...) {want}")
        c = self.components
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 1:
            fail("config.components", f"must be a positive integer, got {c!r}",
                 "pass MCConfig(components=1) or more")

    def bound(self) -> float:
        """A bound on ``|d|`` per channel: the sum of the three parts' amplitudes."""
        return self.amplitude + self.square_amplitude + self.noise_amplitude



class PiecewiseNoise(eqx.Module):
    """Bounded, discontinuous noise: ``values[floor(t / interval)]``, values ``(K, n, r)``."""

    values: jax.Array
    interval: float = eqx.field(static=True)

    def __call__(self, t):
        k = jnp.clip(jnp.floor(t / self.interval).astype(jnp.int32), 0, self.values.shape[0] - 1)
        return self.values[k]



class MCDisturbance(eqx.Module):
    """Sum of random sinusoids, a square wave and piecewise-constant noise, ``d(t) -> (n, r)``."""

    sinusoids: Sinusoids
    square: SquareWaves
    noise: PiecewiseNoise

    def __call__(self, t):
        return self.sinusoids(t) + self.square(t) + self.noise(t)



def nominal_mu(problem) -> dict:
    """The plants' nominal parameters as a dict of ``(n,)`` arrays (one entry per agent)."""
    return stack_plants(problem.plants, problem.game.n).mu



def sample_inputs(key, index: int, n: int, r: int, nominal_mu: dict, t1: float, cfg: MCConfig,
                  valid=None):
    """The random inputs of sample ``index``: ``(MCDisturbance, mu)`` with ``mu`` like ``nominal_mu``
    (each parameter broadcast to ``(n,)`` and perturbed per agent).

    ``valid(mu) -> (n,) bool`` (the plant's :meth:`jaxne.plants.ELPlant.parameters_valid`):
    an agent whose perturbed parameters are not physical has its perturbation halved until
    they are (at most 20 times; the nominal parameters are valid), deterministically."""
    if isinstance(index, bool) or not 0 <= int(index) < 2**32:  # fold_in would wrap it
        fail("index", f"a sample index must be an integer in [0, 2**32), got {index!r}",
             "number samples from 0")
    K = int(math.ceil(t1 / cfg.noise_interval)) + 1
    k_share, total, freq, phase, sq, noise, deltas = _draws(key, jnp.asarray(index), n, r, K,
                                                            len(nominal_mu), cfg)
    # the amplitude shares outside the compiled draws: compiled inside them, the Dirichlet
    # draw's last bit differs from what earlier versions drew (and resumed runs reuse)
    share = jax.random.dirichlet(k_share, jnp.ones(cfg.components), (n, r))
    sin = Sinusoids(share * total, freq, phase)
    names = sorted(nominal_mu)
    make = lambda dl: {name: jnp.broadcast_to(nominal_mu[name], (n,)) * (1 + dl[i])
                       for i, name in enumerate(names)}
    mu = make(deltas)
    if valid is not None:
        for _ in range(20):
            ok = jnp.asarray(valid(mu))
            if bool(jnp.all(ok)):
                break
            deltas = jnp.where(ok[None, :], deltas, 0.5 * deltas)
            mu = make(deltas)
    return MCDisturbance(sin, sq, noise), mu



@functools.partial(jax.jit, static_argnums=(2, 3, 4, 5, 6))
def _draws(key, index, n: int, r: int, K: int, parameters: int, cfg: MCConfig):
    """The random draws of :func:`sample_inputs`, one compiled program per shape (drawn op by
    op they cost about 0.3 s per sample): the key of the sinusoids' amplitude shares, their
    total amplitude, frequencies and phases; the square waves; the noise; the relative
    parameter perturbations ``(parameters, n)``."""
    ks = jax.random.split(jax.random.fold_in(key, index), 8)
    m = cfg.components
    total = jax.random.uniform(ks[1], (n, r, 1), maxval=cfg.amplitude)
    freq = jax.random.uniform(ks[2], (n, r, m), maxval=cfg.max_frequency)
    phase = jax.random.uniform(ks[3], (n, r, m), maxval=2 * jnp.pi)
    sq = SquareWaves(jax.random.uniform(ks[4], (n, r), minval=-1, maxval=1) * cfg.square_amplitude,
                     jax.random.uniform(ks[5], (n, r), maxval=cfg.square_max_frequency),
                     jax.random.uniform(ks[6], (n, r), maxval=2 * jnp.pi))
    kn, km = jax.random.split(ks[7])
    noise = PiecewiseNoise(jax.random.uniform(kn, (K, n, r), minval=-1, maxval=1) * cfg.noise_amplitude,
                           cfg.noise_interval)
    deltas = jax.random.uniform(km, (parameters, n), minval=-cfg.mu_spread, maxval=cfg.mu_spread)
    return ks[0], total, freq, phase, sq, noise, deltas



def sample_batch(problem, key, indices, t1: float, cfg: MCConfig):
    """:func:`sample_inputs` for every index, stacked on a leading sample axis."""
    mu = nominal_mu(problem)
    valid = stack_plants(problem.plants, problem.game.n).parameters_valid
    pairs = [sample_inputs(key, int(i), problem.game.n, problem.game.r, mu, t1, cfg, valid)
             for i in indices]
    return (jax.tree.map(lambda *a: jnp.stack(a), *[p[0] for p in pairs]),
            jax.tree.map(lambda *a: jnp.stack(a), *[p[1] for p in pairs]))



@eqx.filter_jit
def _sample_inertias(loop, x, mus):
    """``E(x0)`` of every agent's true plant in every sample ``(S, n, r, r)``."""
    return jax.vmap(lambda mu: stacked_inertias(loop.with_plant_parameters(mu).plant, x))(mus)


def check_sampled_plants(loop, x0, mus, indices) -> None:
    """Refuse sampled plant parameters whose inertia matrix is not positive definite at ``x0``
    (the rule of :func:`jaxne.plants.base.inertia_defects`, which ``jaxne run`` applies to the
    nominal plant)."""
    defective, w = inertia_defects(_sample_inertias(loop, x0, mus))  # (S, n)
    bad = np.argwhere(defective)
    if len(bad):
        s, agents = bad[0, 0], sorted({int(a) for i, a in bad if i == bad[0, 0]})
        fail("config.mu_spread", f"sample {indices[s]} draws plant parameters whose inertia matrix "
             f"E is not positive definite at x0 for agents {agents} (smallest eigenvalue "
             f"{w[s].min():.4g})", "lower mu_spread (MCConfig(mu_spread=...)) or check the "
             "plant's nominal parameters")
