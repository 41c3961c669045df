"""What Monte Carlo, sweeps and tuning draw for each sample: a disturbance and the true plant
parameters, from ``jax.random.fold_in(key, sample_index)`` within :class:`MCConfig`'s bounds,
and those bounds sized to the problem's plant (:func:`sized_config`, :func:`plant_draws`).

**The plant's default draws** (the fields of an :class:`MCConfig` left out):

- *disturbance*: the USV defaults (sinusoids 3, square wave 0.5, noise 0.2: ``|d| <= 3.7`` per
  channel) times ``lambda_max(E(x0)) / lambda_max(M_TableI)``, the plant's largest inertia
  eigenvalue at ``x0`` (the smallest over the agents) over the Table-I ship's (33.84 kg), to
  three significant figures: every plant gets the acceleration the USV defaults give the ship
  (about 0.11 m/s^2 per unit of its heaviest direction). USV: 3, 0.5, 0.2 (ratio 1); the
  default two-link arm at ``q = 0`` (``lambda_max = 0.524 kg m^2``): 0.0465, 0.00774, 0.0031 N m;
  a 2.5 kg point mass: 0.222, 0.0369, 0.0148 N.
- *parameter spread*: the largest of 20 %, 10 %, 5 %, 2 %, 1 % (else 0) at which every corner
  of the box ``mu (1 +- spread)`` over the parameters ``E`` depends on keeps each agent's
  smallest inertia eigenvalue at ``x0`` at half the nominal's or more, and the plant's
  :meth:`~jaxne.plants.ELPlant.parameters_valid`. ``E`` is affine in ``mu`` (Lemma 2(3)), so its
  smallest eigenvalue is concave in ``mu`` and the worst draw is a corner: no draw inside the box
  is nearer singular. USV: 20 % (the corners keep 93 %); the default arm: 5 % (at 10 % a corner
  keeps 43 %, at 20 % ``E`` turns singular).
"""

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
from ..scenarios.settings import PLANT_SIZED, SAMPLING_FIELDS, MCConfig

__all__ = ["MCConfig", "MCDisturbance", "PiecewiseNoise", "check_sampled_plants", "nominal_mu",
           "plant_draws", "sample_batch", "sample_inputs", "sized_config"]

#: The spreads the plant's default ``mu_spread`` is chosen from, largest first.
SPREADS = (0.2, 0.1, 0.05, 0.02, 0.01)
#: What every corner of the spread box keeps of the nominal smallest inertia eigenvalue.
KEEP = 0.5
#: The most parameters whose corners are enumerated (2**12 corners); beyond, 4096 random corners.
MAX_CORNER_PARAMETERS = 12
_SIZES: dict = {}  # content key -> plant_draws(...) (a problem's plant and x0)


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
    (each parameter broadcast to ``(n,)`` and perturbed per agent), within ``cfg``'s numbers as
    they stand (:func:`sample_batch` sizes a config's plant-sized fields to the problem first;
    this function has no plant to size them to).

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



def sample_batch(problem, key, indices, t1: float, cfg: MCConfig | None = None):
    """``(dists, mus)``: :func:`sample_inputs` for every sample index in ``indices`` (drawn
    from the PRNG ``key`` over ``[0, t1]``), stacked on a leading sample axis, with ``cfg``'s
    plant-sized fields sized to ``problem``'s plant first (:func:`sized_config`; default
    ``cfg``: the problem's own ``sampling``, else :class:`MCConfig`'s defaults)."""
    cfg = sized_config(problem, cfg)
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


def _sig(v: float, digits: int = 3) -> float:
    return 0.0 if v == 0 else float(f"{v:.{digits}g}")


def _reference_scale() -> float:
    """``lambda_max`` of the Table-I ship's mass matrix ``M`` (kg): what the USV defaults are for."""
    if "reference" not in _SIZES:
        from ..plants.usv import TABLE_I, USV3DOF

        ship = USV3DOF()
        M = np.asarray(ship.mass_matrix({k: np.float64(v) for k, v in TABLE_I.items()}))
        _SIZES["reference"] = float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())
    return _SIZES["reference"]


@eqx.filter_jit
def _corner_inertias(plant, x, mus):
    """``E(x_a)`` of every agent for each of the stacked parameter sets ``mus`` ``(V, n)``."""
    return jax.vmap(lambda mu: stacked_inertias(eqx.tree_at(lambda p: p.mu, plant, mu), x))(mus)


def _content(problem):
    plant = stack_plants(problem.plants, problem.game.n)
    leaves = [np.asarray(a) for a in jax.tree.leaves(plant)] + [np.asarray(problem.x0, float)]
    return plant, (str(jax.tree.structure(plant)), tuple((a.shape, a.tobytes()) for a in leaves))


def plant_draws(problem) -> dict:
    """The plant's default draws (module docstring): ``{"amplitude", "square_amplitude",
    "noise_amplitude", "mu_spread"}`` and how they were found: ``inertia_scale`` (the smallest
    over the agents of ``lambda_max(E(x0))``), ``reference_scale`` (the Table-I ship's),
    ``ratio``, ``corners_keep`` (the smallest share of the nominal smallest inertia eigenvalue a
    corner of the chosen spread keeps, ``None`` for no spread) and ``mu_spread_reason``.
    Remembered per plant and ``x0``."""
    plant, key = _content(problem)
    if key in _SIZES:
        return _SIZES[key]
    x0 = jnp.asarray(problem.x0, dtype=float)
    E0 = np.asarray(stacked_inertias(plant, x0))
    sym = 0.5 * (E0 + np.swapaxes(E0, -1, -2))
    eig = np.linalg.eigvalsh(sym)
    scale, low = float(eig[:, -1].min()), eig[:, 0]
    ratio = scale / _reference_scale()
    out = {k: _sig(SAMPLING_FIELDS[k][1] * ratio) for k in ("amplitude", "square_amplitude",
                                                             "noise_amplitude")}
    out.update(inertia_scale=scale, reference_scale=_reference_scale(), ratio=ratio)
    out.update(_spread(plant, x0, low))
    _SIZES[key] = out
    return out


def _spread(plant, x0, low) -> dict:
    """The default ``mu_spread`` (module docstring) and why: one compiled call over the corners
    of every candidate spread."""
    names = sorted(plant.mu)
    nominal = {k: jnp.asarray(plant.mu[k], dtype=float) for k in names}
    if not np.all(low > 0):
        return {"mu_spread": 0.0, "corners_keep": None, "mu_spread_reason": "the nominal inertia is "
                "not positive definite at x0, so no spread is drawn"}
    used = [k for k in names if np.any(np.asarray(nominal[k]) != 0)]  # a relative spread keeps 0
    if len(used) <= MAX_CORNER_PARAMETERS:
        signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * len(used), indexing="ij")).reshape(len(used), -1).T
    else:
        signs = np.random.default_rng(0).choice([-1.0, 1.0], size=(4096, len(used)))
    V, S = len(signs), len(SPREADS)
    rel = (np.asarray(SPREADS)[:, None, None] * signs[None]).reshape(S * V, len(used))
    mus = {k: jnp.broadcast_to(nominal[k], (S * V,) + nominal[k].shape) for k in names}
    for j, k in enumerate(used):
        mus[k] = nominal[k][None] * (1 + jnp.asarray(rel[:, j]).reshape((-1,) + (1,) * nominal[k].ndim))
    E = np.asarray(_corner_inertias(plant, x0, mus))
    keeps = (np.linalg.eigvalsh(0.5 * (E + np.swapaxes(E, -1, -2)))[..., 0] / low).reshape(S, -1)
    valid = np.asarray(plant.parameters_valid(mus)).reshape(S, -1)
    for i, s in enumerate(SPREADS):
        keep = float(keeps[i].min())
        if keep >= KEEP and valid[i].all():
            return {"mu_spread": s, "corners_keep": keep, "mu_spread_reason": f"the largest spread "
                    f"whose {V} corners keep {keep:.0%} >= {KEEP:.0%} of the nominal smallest "
                    "inertia eigenvalue at x0"}
    return {"mu_spread": 0.0, "corners_keep": None, "mu_spread_reason": f"even at {SPREADS[-1]:.0%}, "
            f"a corner's inertia falls below {KEEP:.0%} of the nominal's (or the plant's "
            "parameters_valid refuses it)"}


def config_of(problem, cfg: MCConfig | None = None) -> MCConfig:
    """The bounds a study of ``problem`` draws within: ``cfg`` when given, else the problem's
    own ``sampling``, else :class:`MCConfig`'s defaults."""
    return cfg if cfg is not None else (problem.sampling or MCConfig())


def sized_config(problem, cfg: MCConfig | None = None) -> MCConfig:
    """``cfg`` (default: the problem's ``sampling``, else ``MCConfig()``) with each field it
    leaves to the plant (``cfg.plant_sized``) replaced by :func:`plant_draws`'s value for
    ``problem``; the fields given stay as given. On the Table-I USV the sized values are the
    defaults, so ``sized_config`` changes nothing there."""
    cfg = config_of(problem, cfg)
    if not cfg.plant_sized:
        return cfg
    sizes = plant_draws(problem)
    values = {k: getattr(cfg, k) for k in SAMPLING_FIELDS}
    values.update({k: sizes[k] for k in cfg.plant_sized})
    return MCConfig(**values, plant_sized=tuple(k for k in PLANT_SIZED if k in cfg.plant_sized))
