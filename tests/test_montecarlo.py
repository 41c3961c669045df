"""Monte Carlo: sharded = unsharded, resume after a kill, two processes on jax.distributed."""

import json
import os
import pathlib
import signal
import socket
import subprocess
import sys

import jax
import numpy as np
import pytest

import jaxne
from jaxne.batch._draws import MCConfig, sample_inputs
from jaxne.montecarlo import montecarlo
from jaxne.scenarios import load

WORKER = str(pathlib.Path(__file__).with_name("mc_worker.py"))
ROOT = str(pathlib.Path(__file__).resolve().parents[1])


def _env(**extra):
    """This process's environment with ``extra``; ``XLA_FLAGS`` are added to the suite's own
    (tests/conftest.py's optimisation level), not put in their place."""
    env = dict(os.environ)
    if "XLA_FLAGS" in extra:
        extra["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + extra["XLA_FLAGS"]).strip()
    env.update(extra)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return env


TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"


def test_sample_inputs_bounded_and_reproducible():
    import jax

    sc = load("usv-monotone")
    cfg = MCConfig()
    d1, mu1 = sample_inputs(jax.random.PRNGKey(1), 5, 12, 3, sc.plants.mu, 10.0, cfg)
    d2, mu2 = sample_inputs(jax.random.PRNGKey(1), 5, 12, 3, sc.plants.mu, 10.0, cfg)
    d3, _ = sample_inputs(jax.random.PRNGKey(1), 6, 12, 3, sc.plants.mu, 10.0, cfg)
    import equinox as eqx

    ts = np.linspace(0, 10, 201)
    curve = eqx.filter_jit(lambda d, t: jax.vmap(d)(t))  # d(t) at every t, one compilation
    vals = np.asarray(curve(d1, ts))
    assert np.array_equal(vals, np.asarray(curve(d2, ts)))
    assert not np.allclose(vals, np.asarray(curve(d3, ts)))  # another sample
    assert np.abs(vals).max() <= cfg.bound() + 1e-12
    assert len(np.unique(np.sign(np.diff(vals[:, 0, 0])))) > 1  # it varies
    for k, v in sc.plants.mu.items():
        nominal = float(v)
        assert np.all(np.abs(np.asarray(mu1[k]) - nominal) <= cfg.mu_spread * abs(nominal) + 1e-15)


def test_results_do_not_depend_on_the_chunking():
    """A sample's inputs come from fold_in(key, index): 6 samples in chunks of 2 or of 4 (the
    second padded) give the same per-sample results."""
    sc = load(TINY)
    runs = [montecarlo(sc, 6, 11, chunk=c, t1=0.3, progress=False) for c in (2, 4)]
    for r in runs[1:]:
        for f in ("error", "effort", "peak_u", "d_hat", "mu_error"):
            assert np.abs(getattr(r, f) - getattr(runs[0], f)).max() <= 1e-9 * (
                1 + np.abs(getattr(runs[0], f)).max()), f
    assert np.abs(runs[0].error[0] - runs[0].error[1]).max() > 1e-6  # the samples differ


def test_sharded_equals_unsharded(tmp_path):
    """8 samples sharded over 4 CPU devices (a fresh process) equal the same samples computed
    here on one device in chunks of 2."""
    path = tmp_path / "sharded.npz"
    proc = subprocess.run([sys.executable, WORKER, "sharded", str(path)], capture_output=True, text=True,
                          env=_env(XLA_FLAGS="--xla_force_host_platform_device_count=4"), timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1])["devices"] == 4
    one = montecarlo(load(TINY), 8, 3, chunk=2, t1=0.3, progress=False)
    with np.load(path) as z:
        for f in ("error", "effort", "peak_u", "d_hat", "mu_error", "finite"):
            a, b = z[f].astype(float), getattr(one, f).astype(float)
            assert a.shape == b.shape and np.nanmax(np.abs(a - b)) <= 1e-10, f


@pytest.mark.slow  # two more compiled programs, one in a fresh process
def test_sharded_equals_unsharded_with_dropouts_and_noise(tmp_path):
    """The same with lossy communication and noisy sensing: their draws follow the sample
    index, not the shard (issue 16's seeds check)."""
    from mc_worker import REALISM

    path = tmp_path / "sharded.npz"
    proc = subprocess.run([sys.executable, WORKER, "sharded-realism", str(path)], capture_output=True,
                          text=True, env=_env(XLA_FLAGS="--xla_force_host_platform_device_count=4"),
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    one = montecarlo(load(TINY), 8, 3, chunk=2, t1=0.3, progress=False)
    lossy = montecarlo(load(TINY, REALISM), 8, 3, chunk=2, t1=0.3, progress=False)
    with np.load(path) as z:
        for f in ("error", "effort", "peak_u", "d_hat", "mu_error", "finite"):
            a, b = z[f].astype(float), getattr(lossy, f).astype(float)
            assert a.shape == b.shape and np.nanmax(np.abs(a - b)) <= 1e-10, f
    assert not np.allclose(one.error, lossy.error)  # the realism run is a different run


def _files_equal(a: pathlib.Path, b: pathlib.Path):
    with np.load(a / "montecarlo.npz") as za, np.load(b / "montecarlo.npz") as zb:
        assert sorted(za.files) == sorted(zb.files)
        for k in za.files:
            assert np.array_equal(za[k], zb[k]), k
    # the summaries equal in everything but when each run happened and how long its phases took
    when = ("start_time", "end_time", "wall_time_s_per_phase")
    sa, sb = (json.loads((d / "montecarlo_summary.json").read_text()) for d in (a, b))
    assert all(k in s["provenance"] for s in (sa, sb) for k in when)
    for s in (sa, sb):
        for k in when:
            del s["provenance"][k]
    assert json.dumps(sa, sort_keys=True) == json.dumps(sb, sort_keys=True)


def test_kill_after_first_chunk_then_resume(tmp_path):
    """A worker SIGKILLs itself right after its first chunk is written; the resumed run keeps
    that file untouched, computes only the rest, and ends identical to an uninterrupted run."""
    full, cut = tmp_path / "full", tmp_path / "cut"
    sc = load(TINY)
    montecarlo(sc, 6, 7, chunk=2, t1=0.3, out=full, progress=False)
    proc = subprocess.run([sys.executable, WORKER, "die-after-first-chunk", str(cut)], env=_env(),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-3000:]
    first = cut / "chunks" / "chunk_00000.npz"
    assert sorted(p.name for p in (cut / "chunks").glob("chunk_*.npz")) == [first.name]
    assert not (cut / "montecarlo.npz").exists()  # killed before the end: no aggregate yet
    before = first.stat()
    with pytest.raises(jaxne.JaxneError, match="--resume"):
        montecarlo(sc, 6, 7, chunk=2, t1=0.3, out=cut, progress=False)
    computed = []
    res = montecarlo(sc, 6, 7, chunk=2, t1=0.3, out=cut, progress=False, resume=True,
                     on_chunk=lambda k, arrays: computed.append(k))
    assert computed == [1, 2] and res.error.shape[0] == 6
    after = first.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    _files_equal(full, cut)
    with pytest.raises(jaxne.JaxneError, match="different run"):
        montecarlo(sc, 6, 8, chunk=2, t1=0.3, out=cut, progress=False, resume=True)
    with pytest.raises(jaxne.JaxneError, match="different run"):
        montecarlo(sc, 6, 7, chunk=2, t1=0.3, out=cut, progress=False, resume=True,
                   gains=jaxne.Gains(alpha=2.0))


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _writer(path):
    with np.load(path) as z:
        return json.loads(str(z["meta"]))["process"]


def test_processes_split_the_chunks_k_mod_p(tmp_path):
    """Process I of P computes exactly the chunks k with k mod P = I (each file records its
    writer), returns None until its peers are done, and a final resume aggregates the same
    result as one process."""
    sc = load(TINY)
    out = tmp_path / "split"
    mine = {0: [], 1: []}
    for i in (1, 0):  # one after the other here; at once on two machines (resume: the folder is shared)
        res = montecarlo(sc, 6, 5, chunk=2, t1=0.3, out=out, progress=False, process_index=i,
                         process_count=2, resume=i == 0,
                         on_chunk=lambda k, arrays, i=i: mine[i].append(k))
        assert (res is None) == (i == 1)  # process 1 finishes first: chunks 0 and 2 are missing
    assert mine == {0: [0, 2], 1: [1]}
    names = sorted((out / "chunks").glob("chunk_*.npz"))
    assert [_writer(p) for p in names] == [0, 1, 0]
    merged = montecarlo(sc, 6, 5, chunk=2, t1=0.3, out=out, progress=False, resume=True,
                        process_index=0, process_count=1)
    single = montecarlo(sc, 6, 5, chunk=2, t1=0.3, progress=False)
    for f in ("error", "effort", "peak_u", "d_hat", "mu_error"):
        assert np.array_equal(getattr(merged, f), getattr(single, f))


@pytest.mark.slow
def test_two_processes_on_jax_distributed_split_the_samples_and_agree(tmp_path):
    """Two real processes on jax.distributed (127.0.0.1): process I writes exactly the chunks k
    with k mod 2 = I, and the merged result equals one process's."""
    out = tmp_path / "dist"
    port = str(_free_port())
    procs = [subprocess.Popen([sys.executable, WORKER, "distributed", str(out), str(i), port],
                              env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(2)]
    outs = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        assert p.returncode == 0, stderr[-3000:]
        outs.append(json.loads(stdout.strip().splitlines()[-1]))
    assert {o["process"] for o in outs} == {0, 1} and all(o["count"] == 2 for o in outs)
    names = sorted((out / "chunks").glob("chunk_*.npz"))
    assert [p.name for p in names] == [f"chunk_{k:05d}.npz" for k in range(4)]
    assert [_writer(p) for p in names] == [0, 1, 0, 1]
    sc = load(TINY)
    merged = montecarlo(sc, 4, 5, chunk=1, t1=0.3, out=out, progress=False, resume=True,
                        process_index=0, process_count=1)
    single = montecarlo(sc, 4, 5, chunk=2, t1=0.3, progress=False)
    for f in ("error", "effort", "peak_u", "d_hat", "mu_error"):
        assert np.abs(getattr(merged, f) - getattr(single, f)).max() <= 1e-10


def test_cli_montecarlo_writes_statistics_and_figures(tmp_path):
    """The summary's statistics are those of the per-sample arrays it writes, recomputed here."""
    from jaxne.cli import main

    rc = main(["montecarlo", str(TINY), "--samples", "3", "--chunk", "2", "--t1", "0.3",
               "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    st = json.loads((tmp_path / "montecarlo_summary.json").read_text())["stats"]
    with np.load(tmp_path / "montecarlo.npz") as z:
        err, peak, ts, eff = z["error"], z["peak_u"].reshape(-1), z["ts"], z["effort"]
    assert st["samples"] == 3 == len(err) and st["non_finite"] == 0
    assert np.isclose(st["final_relative_error"]["q50"], np.median(err[:, -1]), rtol=1e-12)
    assert np.isclose(st["peak_control"]["q95"], np.quantile(peak, 0.95), rtol=1e-12)
    assert np.isclose(st["integrated_control_effort"]["q05"], np.quantile(eff[:, -1], 0.05), rtol=1e-12)
    never = np.mean(~(err[:, -1] < 1e-3))
    assert st["never_below_1e-3_share"] == never and ts[-1] == 0.3
    for f in ("mc_fan_chart.png", "mc_histograms.png"):
        assert (tmp_path / f).stat().st_size > 1000
    import xarray as xr  # the per-sample series as netCDF, with a sample dimension

    with xr.open_dataset(tmp_path / "montecarlo.nc") as ds:
        assert ds["error"].dims == ("sample", "time") and ds["d_hat"].dims == ("sample", "agent")
        assert np.array_equal(ds["error"].values, err) and np.array_equal(ds["time"].values, ts)
    summary = json.loads((tmp_path / "montecarlo_summary.json").read_text())
    assert summary["provenance"]["jaxne_version"] == jaxne.__version__


@pytest.mark.slow
def test_acceptance_256_samples_on_4_devices(tmp_path):
    """Issue acceptance: 256 samples of usv-monotone, --t1 20, 4 forced CPU devices."""
    proc = subprocess.run([sys.executable, "-m", "jaxne.cli", "montecarlo", "usv-monotone", "--samples",
                           "256", "--t1", "20", "--out", str(tmp_path), "--quiet"],
                          capture_output=True, text=True,
                          env=_env(XLA_FLAGS="--xla_force_host_platform_device_count=4"), timeout=3600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    st = json.loads((tmp_path / "montecarlo_summary.json").read_text())["stats"]
    assert st["samples"] == 256
    with np.load(tmp_path / "montecarlo.npz") as z:
        assert z["error"].shape[0] == 256


def test_norm_keeps_nan_and_has_a_finite_gradient_at_zero():
    import jax
    import jax.numpy as jnp

    from jaxne.metrics import norm as _norm

    assert np.isnan(float(_norm(jnp.array([np.nan, 1.0]))))
    assert np.isinf(float(_norm(jnp.array([np.inf, 1.0]))))
    assert float(_norm(jnp.zeros(3))) == 0.0
    assert np.all(np.isfinite(np.asarray(jax.jacfwd(_norm)(jnp.zeros(3)))))
    assert np.isclose(float(_norm(jnp.array([3.0, 4.0]))), 5.0)


def test_resume_refuses_other_problems_gains_and_keys(tmp_path, capsys):
    """Everything that changes the results is in each chunk's configuration hash: a resume with
    another x0, other sampling bounds, other gains from --set, or another key is refused; an int
    seed and its key are one run; the whole key counts (PRNGKey(2**32) is not seed 0)."""
    import jax

    from jaxne.cli import main

    sc = load(TINY)
    out = tmp_path / "mc"
    first = montecarlo(sc, 2, 5, chunk=2, t1=0.3, out=out, progress=False)
    moved = sc.replace(x0=np.asarray(sc.x0) + 0.1)
    # the API's gains= (the problem's tables unchanged: only the gains entry of the hash differs)
    for kw in (dict(problem=moved), dict(config=MCConfig(amplitude=2.0)), dict(key=jax.random.PRNGKey(2**32 + 5)),
               dict(gains=jaxne.Gains(alpha=6.0)), dict(gains=jaxne.Gains(sigma=2.0))):
        args = {"problem": sc, "key": 5, **kw}
        with pytest.raises(jaxne.JaxneError, match="different run"):
            montecarlo(args.pop("problem"), 2, args.pop("key"), chunk=2, t1=0.3, out=out,
                       progress=False, resume=True, **args)
    again = montecarlo(sc, 2, jax.random.PRNGKey(5), chunk=2, t1=0.3, out=out, progress=False, resume=True)
    assert np.array_equal(again.error, first.error)  # the key of seed 5 is seed 5's run
    rc = main(["montecarlo", str(TINY), "--samples", "2", "--chunk", "2", "--t1", "0.3", "--seed", "5",
               "--out", str(out), "--resume", "--quiet", "--set", "gains.alpha=2.5"])
    err = capsys.readouterr().err
    assert rc == 2 and "different run" in err and err.count("\n") == 1
    high, zero = (montecarlo(sc, 2, k, chunk=2, t1=0.3, progress=False)
                  for k in (jax.random.PRNGKey(2**32), 0))
    assert not np.array_equal(high.error, zero.error)
    with pytest.raises(jaxne.JaxneError, match="seed: 9223372036854775808 does not fit in 64 bits"):
        montecarlo(sc, 2, 2**63, chunk=2, t1=0.3, progress=False)
    assert json.loads((out / "montecarlo_summary.json").read_text())["key"] == [0, 5]


def test_damaged_chunk_is_named_with_the_fix(tmp_path, capsys):
    from jaxne.cli import main

    out = tmp_path / "mc"
    argv = ["montecarlo", str(TINY), "--samples", "4", "--chunk", "2", "--t1", "0.3", "--out", str(out),
            "--quiet"]
    assert main(argv) == 0
    capsys.readouterr()
    chunk = out / "chunks" / "chunk_00001.npz"
    good = chunk.read_bytes()
    for damage in (good[: len(good) // 2], b"garbage" * 10):
        chunk.write_bytes(damage)
        assert main([*argv, "--resume"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "chunk_00001.npz: is damaged" in err and "delete it and resume" in err
    chunk.unlink()  # the fix works: the chunk is recomputed
    assert main([*argv, "--resume"]) == 0


def test_second_run_into_a_locked_folder_is_refused(tmp_path):
    """A live run's lock refuses a second run (naming its pid); a lock whose process is dead is
    stale and taken over; the lock is gone after the run."""
    import socket

    sc = load(TINY)
    out = tmp_path / "mc"
    out.mkdir()
    lock = out / ".jaxne-lock.0"
    lock.write_text(json.dumps({"pid": os.getppid(), "host": socket.gethostname(), "process_index": 0,
                                "process_count": 1, "config": "other"}))
    with pytest.raises(jaxne.JaxneError, match=rf"locked by another jaxne montecarlo \(pid {os.getppid()}"):
        montecarlo(sc, 2, 0, chunk=2, t1=0.3, out=out, progress=False)
    assert not (out / "chunks").exists() or not list((out / "chunks").iterdir())
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock.write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(), "process_index": 0,
                                "process_count": 1, "config": "other"}))
    res = montecarlo(sc, 2, 0, chunk=2, t1=0.3, out=out, progress=False)
    assert res.error.shape[0] == 2 and not lock.exists()


def test_all_samples_non_finite_and_interrupted_cli(tmp_path, capsys, monkeypatch):
    """Every sample non-finite: the CLI reports n/a instead of crashing; Ctrl-C after the first
    chunk: one line pointing at --resume, the finished chunk kept."""
    from jaxne.batch import _study as mc
    from jaxne.cli import main

    argv = ["montecarlo", str(TINY), "--samples", "2", "--chunk", "2", "--t1", "0.3", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "hot"), "--set", "gains.alpha=1e8"]) == 0
    out = capsys.readouterr().out
    assert "2 samples, 2 non-finite" in out and "median n/a" in out and "every sample turned non-finite" in out
    real, calls = mc.sample_batch, []

    def interrupt_second(*a, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(mc, "sample_batch", interrupt_second)
    argv[3] = "4"
    assert main([*argv, "--out", str(tmp_path / "cut")]) == 130
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "interrupted" in err and "--resume" in err
    assert [p.name for p in (tmp_path / "cut" / "chunks").glob("chunk_*")] == ["chunk_00000.npz"]
    assert not list((tmp_path / "cut").glob(".jaxne-lock*"))


def test_sampled_plants_get_the_inertia_check():
    """A spread of the true parameters that makes E(x0) indefinite for some sample is refused
    naming the sample (jaxne run checks the nominal plant the same way)."""
    from jaxne.plants import ELPlant, TwoLinkArm
    from jaxne.random_games import random_quadratic_game

    class LooseArm(TwoLinkArm):
        """A two-link arm that does not say which parameters are physical (a user's plant
        without parameters_valid): Monte Carlo's sampling cannot avoid bad draws, the check must
        refuse them (TwoLinkArm's own rule makes sampling halve such a draw instead)."""

        def parameters_valid(self, mu):
            return ELPlant.parameters_valid(self, mu)

    game = random_quadratic_game(0, 2, 2, 1, box=False, coupling=False)
    arm = LooseArm(dict(p1=2.0, p2=1.0, p3=0.9, p4=1.0, p5=1.0))  # det E(q2 = 0) = 0.19 > 0
    g = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    gg = jaxne.Graph.from_edges(2, [(0, 1), (1, 0)], directed=True)
    pr = jaxne.Problem(game, arm, [g], gg, np.zeros((2, 2)), t1=0.3)
    with pytest.raises(jaxne.JaxneError, match=r"config.mu_spread: sample \d+ draws plant parameters "
                                               r"whose inertia matrix E is not positive definite"):
        montecarlo(pr, 8, 0, chunk=8, t1=0.3, config=MCConfig(mu_spread=0.5), progress=False)
    # the arm's own rule: the same draws are halved until physical, and nothing is refused
    tight = pr.replace(plants=TwoLinkArm(dict(p1=2.0, p2=1.0, p3=0.9, p4=1.0, p5=1.0)))
    import jax

    from jaxne.batch._draws import sample_batch

    _, mus = sample_batch(tight, jax.random.PRNGKey(0), range(8), 0.3, MCConfig(mu_spread=0.5))
    mu = {k: np.asarray(v) for k, v in mus.items()}
    assert np.all(mu["p1"] * mu["p2"] - mu["p2"] ** 2 - mu["p3"] ** 2 > 0)
    for bad in (dict(mu_spread=1.0), dict(noise_interval=0.0), dict(amplitude=float("nan")), dict(components=0)):
        with pytest.raises(jaxne.JaxneError, match="config." + next(iter(bad))):
            MCConfig(**bad)


def test_chunk_wider_than_the_samples_is_cut(tmp_path, monkeypatch):
    """--chunk 64 with 2 samples rolls out 2 samples, not 64 (62 of them padding), and records
    the chunk it used."""
    import jax

    from jaxne.batch import _study as mc

    widths, real = [], mc.batch_rollout

    def counted(batch, gains, dists, *args, **kw):
        widths.append(jax.tree.leaves(dists)[0].shape[0])
        return real(batch, gains, dists, *args, **kw)

    monkeypatch.setattr(mc, "batch_rollout", counted)
    res = montecarlo(load(TINY), 2, 0, chunk=64, t1=0.3, out=tmp_path, progress=False)
    assert widths == [2] and res.error.shape[0] == 2
    assert json.loads((tmp_path / "montecarlo_summary.json").read_text())["chunk"] == 2


def test_sample_index_out_of_range_is_refused_not_wrapped():
    sc = load(TINY)
    mu = jaxne.batch._draws.nominal_mu(sc)
    for bad in (-1, 2**32 + 5):
        with pytest.raises(jaxne.errors.ValidationError, match="index"):
            sample_inputs(jax.random.PRNGKey(0), bad, sc.game.n, sc.game.r, mu, 0.3, MCConfig())


def test_study_options_name_the_field_the_value_and_the_fix():
    """montecarlo and sweep read StudyOptions or its fields as keywords; a bad field is refused
    before any work, naming it, its value and the fix; an unknown keyword names itself."""
    from jaxne.batch import StudyOptions
    from jaxne.errors import ValidationError
    from jaxne.sweeps import sweep

    sc = load("usv-monotone")
    with pytest.raises(ValidationError, match=r"chunk: must be a positive integer, got 0.*--chunk"):
        montecarlo(sc, 4, 0, chunk=0)
    with pytest.raises(ValidationError, match=r"montecarlo\.chunks: unknown setting.*StudyOptions"):
        montecarlo(sc, 4, 0, chunks=2)
    with pytest.raises(ValidationError, match=r"t1: .*got -1"):
        sweep(sc, "gains.alpha", [1.0], 4, 0, StudyOptions(chunk=2), t1=-1.0)
    with pytest.raises(ValidationError, match=r"montecarlo\.options: expected a jaxne\.batch\.StudyOptions"):
        montecarlo(sc, 4, 0, {"chunk": 2})
    assert StudyOptions(t1=2).t1 == 2.0 and isinstance(StudyOptions(t1=2).t1, float)
