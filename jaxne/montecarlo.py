"""Batched Monte Carlo over disturbances and plant uncertainty, sharded across devices.

Each sample draws, from ``jax.random.fold_in(key, sample_index)`` (so a sample's inputs do not
depend on chunking, sharding or the number of processes):

- a disturbance: random sinusoids (amplitude, frequency, phase per channel), a discontinuous
  square wave, and bounded piecewise-constant noise, all within ``MCConfig``'s bounds;
- the true plant parameters ``mu = mu_nominal (1 + delta)``, ``delta ~ U(-mu_spread, mu_spread)``
  per parameter and agent (the controller never sees them: ``mu_hat`` starts at 0, or at the
  nominal ``mu`` when the problem says ``mu_hat0 = "plant"``).

A chunk of samples is one ``vmap``-ed, jitted :func:`jaxne.rollout` on the problem's own
solver (fixed-step Heun for the exact sgn; its solver and tolerances for tanh), whose sample
axis is sharded over every local device (``jax.sharding.NamedSharding`` on a 1-D mesh). Several
processes (``jax.distributed.initialize``) split the chunks between them, chunk ``k`` going to
process ``k mod process_count``. Every chunk is written to ``out/chunks/chunk_KKKKK.npz`` with
its key, index and configuration hash as soon as it is done, so an interrupted run resumes
where it stopped (``resume=True``) and ends with files identical to an uninterrupted one; a
resume with anything that changes the results (problem, gains, options, sampling bounds, key,
samples, chunk, horizon) is refused. While a run writes into a folder it holds its lock
(:mod:`jaxne.lock`); a run whose saved results cannot fit in memory is refused before it starts
(:mod:`jaxne.memory`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .chunks import FIELDS, as_key, config_hash, load_chunk, save_chunk
from .disturbances import Sinusoids, SquareWaves
from .dynamics import stack_plants
from .errors import fail
from .files import atomic_path, atomic_write_json, output_folder
from .integrate import rollout
from .lock import folder_lock
from .memory import check_fits
from .metrics import effort_rate, norm, peak_control, relative_error, time_to
from .progress import progress_bar
from .provenance import Phases, provenance
from .results import montecarlo_dataset
from .simulate import check_horizon, save_grid, stepping

__all__ = ["MCConfig", "MCDisturbance", "MCResult", "aggregate", "batch_rollout",
           "check_sampled_plants", "montecarlo", "nominal_mu", "sample_batch", "sample_inputs",
           "sample_mesh", "sample_rollout", "setup", "statistics"]

@dataclasses.dataclass(frozen=True)
class MCConfig:
    """Bounds of the random inputs (physical units of the plant's frame).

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

    def __post_init__(self):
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


@dataclasses.dataclass(frozen=True)
class MCResult:
    """Per-sample results (numpy, sample axis first) and their statistics.

    ``ts`` ``(T,)`` save times; ``error`` ``(S, T)`` relative error ``||x - x*|| / ||x(0) - x*||``;
    ``effort`` ``(S, T)`` integrated control effort ``int sum_a ||u_a||^2 dt``; ``peak_u``
    ``(S,)`` the largest ``||u_a||`` over agents and save times; ``d_hat`` ``(S, n)`` final
    disturbance-bound estimates; ``mu_error`` ``(S, n)`` final ``||mu_hat - mu||``;
    ``finite`` ``(S,)``; ``stats``: quantiles and shares (see :func:`statistics`).
    """

    ts: np.ndarray
    error: np.ndarray
    effort: np.ndarray
    peak_u: np.ndarray
    d_hat: np.ndarray
    mu_error: np.ndarray
    finite: np.ndarray
    stats: dict


def statistics(ts, error, effort, peak_u, d_hat, mu_error, finite) -> dict:
    """Quantiles of the final error, time-to-1e-3 (and the share that never got there),
    peak and integrated control effort, final ``d_hat`` and ``||mu_hat - mu||``."""
    q = [0.05, 0.25, 0.5, 0.75, 0.95]

    def quant(v):
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        return {f"q{int(100 * p):02d}": (float(np.quantile(v, p)) if v.size else None) for p in q}

    t3 = time_to(ts, error, 1e-3)
    return {
        "samples": int(len(error)),
        "non_finite": int((~finite).sum()),
        "final_relative_error": quant(error[:, -1]),
        "time_to_1e-3": quant(t3),
        "never_below_1e-3_share": float(np.mean(~np.isfinite(t3))),
        "peak_control": quant(peak_u),
        "integrated_control_effort": quant(effort[:, -1]),
        "d_hat_final": quant(d_hat.max(axis=1)),
        "mu_error_final": quant(mu_error.max(axis=1)),
    }


def setup(problem, t1: float, cfg: MCConfig, x_star):
    """``(loop, y0, x_star)`` for sampled rollouts of ``problem``: the loop carries a template
    disturbance of the sampled kind (each sample swaps in its own, and its own plant ``mu``)."""
    game = problem.game
    template, _ = sample_inputs(jax.random.PRNGKey(0), 0, game.n, game.r, nominal_mu(problem), t1, cfg)
    loop, y0 = problem.build(disturbance=template)
    return loop, y0, jnp.asarray(x_star)


def sample_rollout(loop, y0, x_star, gains, dist, mu, ts, t1: float, options, *, adjoint=None,
                   stream=None, realism=None) -> dict:
    """One sample on the problem's own solver (:func:`jaxne.simulate.stepping`): the loop with
    disturbance ``dist`` and true parameters ``mu``, the integrated effort accumulated along it.
    ``stream``: the sample's index, mixed into the random draws of the loop's sampled effects
    (dropouts, sensing noise: :class:`jaxne.Realism`); ``realism``: other values of the
    loop's :class:`jaxne.Realism` (a swept setting, :func:`sweep`).

    **Returns:** ``error`` ``(T,)`` relative error at ``ts``, ``effort`` ``(T,)``, ``peak_u``,
    ``d_hat`` ``(n,)`` and ``mu_error`` ``(n,)`` at ``t1``, and ``finite`` (every output finite
    and the solve successful). ``adjoint`` defaults to diffrax's checkpointed reverse mode;
    tuning passes ``ForwardMode``.
    """
    lp = loop.with_plant_parameters(mu).with_disturbance(dist)
    if realism is not None:
        lp = lp.with_realism(realism)
    if stream is not None:
        lp = lp.with_realism(eqx.tree_at(lambda R: R.stream, lp.realism,
                                         jnp.asarray(stream, jnp.uint32)))

    def save(t, z, args):
        y, eff = z
        return relative_error(y.x, x_star, y0.x), eff, peak_control(lp.outputs(t, y, args).u)

    solver, controller, dt0, max_steps = stepping(options, t1)
    sol = rollout(lp, y0, gains, t1=t1, dt=dt0, solver=solver, stepsize_controller=controller,
                  saveat=diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts, fn=save),
                                              diffrax.SubSaveAt(t1=True)]),
                  adjoint=adjoint, max_steps=max_steps, running_cost=effort_rate)
    (err, eff, peak), (yT, _) = sol.ys
    yT = jax.tree.map(lambda a: a[-1], yT)
    mu_true = jax.vmap(lambda p: p.mu_vector())(lp.plant)
    finite = (jnp.all(jnp.isfinite(err)) & jnp.all(jnp.isfinite(eff)) & jnp.all(jnp.isfinite(peak))
              & jnp.all(jnp.isfinite(yT.d_hat)) & jnp.all(jnp.isfinite(yT.mu_hat))
              & (sol.result == diffrax.RESULTS.successful))
    return dict(error=err, effort=eff, peak_u=jnp.max(peak), d_hat=yT.d_hat,
                mu_error=norm(yT.mu_hat - mu_true, axis=-1), finite=finite)


@eqx.filter_jit
def batch_rollout(loop, y0, x_star, gains, dists, mus, ts, t1: float, options, *, adjoint=None,
                  streams=None, settings=None):
    """:func:`sample_rollout` vmapped over a leading sample axis of ``dists`` and ``mus`` (and
    of ``streams``, the samples' indices, and ``settings``, a ``(gains, realism)`` pair with a
    leading axis, when given: a swept setting). Either half of ``settings`` may be ``None``:
    not swept, ``gains`` and the loop's own realism apply to every sample unbatched. That
    matters for speed: what does not vary stays one computation for the whole batch (the
    NE-seeking dynamics never see the plant, so with the gains unbatched and no per-sample
    packet losses ``vmap`` computes them once)."""
    if settings is None:
        f = lambda d, m, s: sample_rollout(loop, y0, x_star, gains, d, m, ts, t1, options,
                                           adjoint=adjoint, stream=s)
        return jax.vmap(f)(dists, mus, streams)
    g_swept, r_swept = settings
    f = lambda d, m, s, g, r: sample_rollout(loop, y0, x_star, gains if g is None else g, d, m, ts,
                                             t1, options, adjoint=adjoint, stream=s, realism=r)
    axes = (0, 0, 0, None if g_swept is None else 0, None if r_swept is None else 0)
    return jax.vmap(f, in_axes=axes)(dists, mus, streams, g_swept, r_swept)


def sample_mesh(devices):
    """A 1-D mesh named ``samples`` over ``devices`` (auto axis types: diffrax needs them)."""
    try:
        from jax.sharding import AxisType
        return Mesh(np.array(devices), ("samples",), axis_types=(AxisType.Auto,))
    except (ImportError, TypeError):  # older jax: Auto is the default
        return Mesh(np.array(devices), ("samples",))


@eqx.filter_jit
def _sample_inertias(loop, x, mus):
    """``E(x0)`` of every agent's true plant in every sample ``(S, n, r, r)``."""
    def one(mu):
        return jax.vmap(lambda p, xa: p.inertia(xa, p.mu))(loop.with_plant_parameters(mu).plant, x)
    return jax.vmap(one)(mus)


def check_sampled_plants(loop, x0, mus, indices) -> None:
    """Refuse sampled plant parameters whose inertia matrix is not positive definite at ``x0``
    (the check ``jaxne run`` makes of the nominal plant)."""
    E = np.asarray(_sample_inertias(loop, x0, mus))
    w = np.linalg.eigvalsh(0.5 * (E + np.swapaxes(E, -1, -2))).min(axis=-1)  # (S, n)
    bad = np.argwhere(w <= 0)
    if len(bad):
        s, agents = bad[0, 0], sorted({int(a) for i, a in bad if i == bad[0, 0]})
        fail("config.mu_spread", f"sample {indices[s]} draws plant parameters whose inertia matrix "
             f"E is not positive definite at x0 for agents {agents} (smallest eigenvalue "
             f"{w[s].min():.4g})", "lower mu_spread (MCConfig(mu_spread=...)) or check the "
             "plant's nominal parameters")


def montecarlo(problem, n_samples: int, key, *, chunk: int = 64, t1: float | None = None,
               out=None, resume: bool = False, config: MCConfig | None = None, gains=None,
               devices=None, progress: bool = True, process_index: int | None = None,
               process_count: int | None = None, on_chunk=None,
               overrides: dict | None = None) -> MCResult | None:
    """Run ``n_samples`` closed-loop rollouts of ``problem`` over random disturbances and plants.

    **Arguments:** ``problem`` (a :class:`jaxne.Problem`, e.g. from :func:`jaxne.scenarios.load`;
    it runs on its own solver and options); ``n_samples``; ``key``
    (a ``jax.random`` key, used whole, or an integer seed of up to 64 bits); ``chunk`` samples
    per vmapped rollout (at most ``n_samples``: a wider chunk is cut to it);
    ``t1`` horizon (default the problem's); ``out`` folder for per-chunk files and the
    aggregate (none: keep in memory); ``resume`` (reuse finished chunk files); ``config``
    (:class:`MCConfig`); ``gains``; ``devices`` (default every local device: the sample axis
    is sharded over them); ``progress`` (a bar over chunks with samples per second);
    ``process_index``/``process_count`` (default from ``jax.process_index()`` /
    ``jax.process_count()``: with several processes each runs its own chunks); ``on_chunk``
    (called as ``on_chunk(index, arrays)`` after each chunk this process computes, once its
    file is written: progress reports, or a test that stops a run half-way); ``overrides``
    (the ``--set`` values ``problem`` was loaded with: recorded in the files' provenance, as
    are the start and end time and the wall time of each phase).

    **Returns:** an :class:`MCResult` once every chunk exists (``None`` on a process whose
    peers have not finished yet: aggregate later with ``resume=True``).
    """
    from .oracle import solve_ne

    phases = Phases()
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        fail("n_samples", f"must be a positive integer, got {n_samples!r}", "pass --samples N >= 1")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        fail("chunk", f"must be a positive integer, got {chunk!r}", "pass --chunk C >= 1")
    n_samples = int(n_samples)
    chunk = min(int(chunk), n_samples)  # a chunk wider than the run would only compute padding
    key, seed, key_words = as_key(key)
    t1 = check_horizon(problem.t1 if t1 is None else t1, "t1", "pass --t1 T > 0")
    if problem.options.solver == "tsit5" and problem.sign == "exact":
        fail("simulation.solver", "adaptive steps collapse on the exact sgn (see jaxne.rollout)",
             "use solver = 'heun' with sign = 'exact', or sign = 'tanh'")
    cfg = config or problem.sampling or MCConfig()
    gains = gains or problem.gains
    options = problem.options
    devices = list(devices or jax.local_devices())
    per_dev = -(-chunk // len(devices))
    width = per_dev * len(devices)  # padded chunk width, divisible by the devices
    _check_memory(problem, n_samples, width, t1, float(options.save_every), cfg)
    out = None if out is None else output_folder(out, "out", create=False)
    ts = jnp.asarray(save_grid(t1, float(options.save_every)))
    with phases("oracle and set-up"):
        x_star = solve_ne(problem.game).x
        loop, y0, xs = setup(problem, t1, cfg, x_star)
    sharding = NamedSharding(sample_mesh(devices), PartitionSpec("samples"))
    n_chunks = -(-n_samples // chunk)
    pi = jax.process_index() if process_index is None else process_index
    pc = jax.process_count() if process_count is None else process_count
    meta_common = {"seed": seed, "key": key_words, "n_samples": n_samples, "chunk": chunk, "t1": t1,
                   "config": config_hash(problem, n_samples, key_words, t1, chunk, cfg, gains)}
    expect = {k: v for k, v in meta_common.items() if k != "seed"}  # an int seed or its key: one run
    if out is None:
        return _run_chunks(problem, key, loop, y0, xs, gains, ts, t1, options, cfg, sharding, width,
                           range(n_chunks), n_samples, chunk, None, expect, meta_common, pi,
                           progress, on_chunk)
    output_folder(out, "out")
    with folder_lock(out, config=meta_common["config"], process_index=pi, process_count=pc) as peers:
        cdir = out / "chunks"
        try:
            cdir.mkdir(exist_ok=True)
        except OSError as exc:
            fail("out", f"cannot create {cdir} ({exc.strerror})", "pass a folder you can write to")
        existing = sorted(cdir.glob("chunk_*.npz"))
        if existing and not resume and not peers:  # a peer process of this run may write first
            fail("out", f"{out} already holds {len(existing)} chunk files",
                 "pass --resume to continue that run, or choose another --out")
        with phases.compiling("samples", "compilation"):
            results = _run_chunks(problem, key, loop, y0, xs, gains, ts, t1, options, cfg, sharding,
                                  width, range(pi, n_chunks, pc), n_samples, chunk, cdir, expect,
                                  meta_common, pi, progress, on_chunk)
        for k in range(n_chunks):
            if k not in results:
                path = cdir / f"chunk_{k:05d}.npz"
                if not path.exists():
                    return None  # another process has not written it yet
                results[k] = load_chunk(path, {**expect, "chunk_index": k})
        with phases("aggregate"):
            result = aggregate(results, n_chunks, ts)
            save_chunk(out / "montecarlo.npz", {"ts": result.ts, **{f: getattr(result, f) for f in FIELDS}},
                       meta_common)
        prov = provenance(problem, phases=phases, overrides=overrides)
        with atomic_path(out / "montecarlo.nc") as tmp:  # the per-sample series, for xarray
            montecarlo_dataset(result, names=problem.game.names,
                               attrs={"scenario": problem.name, "provenance": prov}).to_netcdf(tmp)
        atomic_write_json(out / "montecarlo_summary.json",
                          {"scenario": problem.name, **meta_common, "mc_config": dataclasses.asdict(cfg),
                           "gains": gains.to_dict(), "stats": result.stats, "provenance": prov})
    return result


def _check_memory(problem, n_samples, width, t1, every, cfg) -> None:
    """Refuse a run whose results cannot fit in memory: every sample's saved series (kept per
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


def _run_chunks(problem, key, loop, y0, xs, gains, ts, t1, options, cfg, sharding, width, mine,
                n_samples, chunk, cdir, expect, meta_common, pi, progress, on_chunk) -> dict:
    """Compute (or, with a chunk folder, load when written) the chunks ``mine``."""
    results: dict[int, dict] = {}
    bar = progress_bar(len(mine), "Monte Carlo", "chunk", progress)
    start, done_samples = time.perf_counter(), 0
    for k in mine:
        path = None if cdir is None else cdir / f"chunk_{k:05d}.npz"
        lo, hi = k * chunk, min((k + 1) * chunk, n_samples)
        if path is not None and path.exists():
            results[k] = load_chunk(path, {**expect, "chunk_index": k})
            bar.update(1)
            continue
        idx = list(range(lo, hi)) + [hi - 1] * (width - (hi - lo))  # pad by repeating the last
        dists, mus = sample_batch(problem, key, idx, t1, cfg)
        check_sampled_plants(loop, y0.x, mus, idx)
        streams = jnp.asarray(idx, jnp.uint32)
        dists, mus, streams = jax.device_put((dists, mus, streams), sharding)
        res = batch_rollout(loop, y0, xs, gains, dists, mus, ts, t1, options, streams=streams)
        arrays = {f: np.asarray(res[f])[: hi - lo] for f in FIELDS}
        results[k] = arrays
        if path is not None:
            save_chunk(path, arrays, {**meta_common, "chunk_index": k,
                                       "samples": [lo, hi], "process": pi})
        if on_chunk is not None:
            on_chunk(k, arrays)
        done_samples += hi - lo
        bar.update(1)
        bar.set_postfix(samples_per_s=f"{done_samples / (time.perf_counter() - start):.2f}")
    bar.close()
    if cdir is None:
        return aggregate(results, len(mine), ts)
    return results


def aggregate(results: dict, n_chunks: int, ts) -> MCResult:
    """The :class:`MCResult` of chunks ``0 .. n_chunks - 1`` (``results[k]``: chunk ``k``'s
    per-sample arrays), joined in order, with their statistics."""
    arrays = {f: np.concatenate([results[k][f] for k in range(n_chunks)]) for f in FIELDS}
    tsn = np.asarray(ts)
    arrays["finite"] = arrays["finite"].astype(bool)
    stats = statistics(tsn, arrays["error"], arrays["effort"], arrays["peak_u"].reshape(-1),
                       arrays["d_hat"], arrays["mu_error"], arrays["finite"])
    return MCResult(ts=tsn, stats=stats, **arrays)

