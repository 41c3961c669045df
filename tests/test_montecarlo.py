"""Monte Carlo: sharded = unsharded, resume after a kill, two processes on jax.distributed."""

import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import jaxne
from jaxne.montecarlo import MCConfig, montecarlo, sample_inputs
from jaxne.scenarios import load

WORKER = str(pathlib.Path(__file__).with_name("mc_worker.py"))
ROOT = str(pathlib.Path(__file__).resolve().parents[1])


def _env(**extra):
    env = dict(os.environ)
    env.update(extra)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return env


def test_sample_inputs_bounded_and_deterministic():
    import jax

    sc = load("usv-monotone")
    cfg = MCConfig()
    d1, mu1 = sample_inputs(jax.random.PRNGKey(1), 5, 12, 3, sc.plants.mu, 10.0, cfg)
    d2, mu2 = sample_inputs(jax.random.PRNGKey(1), 5, 12, 3, sc.plants.mu, 10.0, cfg)
    ts = np.linspace(0, 10, 201)
    vals = np.stack([np.asarray(d1(t)) for t in ts])
    assert np.allclose(vals, np.stack([np.asarray(d2(t)) for t in ts]))
    assert np.abs(vals).max() <= cfg.bound() + 1e-12
    assert len(np.unique(np.sign(np.diff(vals[:, 0, 0])))) > 1  # it varies
    for k, v in sc.plants.mu.items():
        nominal = float(v)
        assert np.all(np.abs(np.asarray(mu1[k]) - nominal) <= cfg.mu_spread * abs(nominal) + 1e-15)


def test_sharded_equals_unsharded():
    proc = subprocess.run([sys.executable, WORKER, "sharded", "-"], capture_output=True, text=True,
                          env=_env(XLA_FLAGS="--xla_force_host_platform_device_count=4"), timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["devices"] == 4 and out["diff"] <= 1e-10


def _files_equal(a: pathlib.Path, b: pathlib.Path):
    with np.load(a / "montecarlo.npz") as za, np.load(b / "montecarlo.npz") as zb:
        assert sorted(za.files) == sorted(zb.files)
        for k in za.files:
            assert np.array_equal(za[k], zb[k]), k
    assert (a / "montecarlo_summary.json").read_text() == (b / "montecarlo_summary.json").read_text()


def test_kill_after_first_chunk_then_resume(tmp_path):
    full, cut = tmp_path / "full", tmp_path / "cut"
    sc = load("usv-monotone")
    montecarlo(sc, 6, 7, chunk=2, t1=0.5, out=full, progress=False)
    proc = subprocess.Popen([sys.executable, WORKER, "slow-chunks", str(cut)], env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = cut / "chunks" / "chunk_00000.npz"
    deadline = time.time() + 300
    while not first.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first.exists()
    assert not (cut / "montecarlo.npz").exists()  # killed before the end: no aggregate yet
    with pytest.raises(jaxne.JaxneError, match="--resume"):
        montecarlo(sc, 6, 7, chunk=2, t1=0.5, out=cut, progress=False)
    res = montecarlo(sc, 6, 7, chunk=2, t1=0.5, out=cut, progress=False, resume=True)
    assert res.error.shape[0] == 6
    _files_equal(full, cut)
    with pytest.raises(jaxne.JaxneError, match="different run"):
        montecarlo(sc, 6, 8, chunk=2, t1=0.5, out=cut, progress=False, resume=True)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_split_the_samples_and_agree(tmp_path):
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
    assert [p.name for p in names] == ["chunk_00000.npz", "chunk_00001.npz"]
    sc = load("usv-monotone")
    merged = montecarlo(sc, 4, 5, chunk=2, t1=0.5, out=out, progress=False, resume=True,
                        process_index=0, process_count=1)
    single = montecarlo(sc, 4, 5, chunk=2, t1=0.5, progress=False)
    for f in ("error", "effort", "peak_u", "d_hat", "mu_error"):
        assert np.abs(getattr(merged, f) - getattr(single, f)).max() <= 1e-10


def test_cli_montecarlo_writes_statistics_and_figures(tmp_path):
    from jaxne.cli import main

    rc = main(["montecarlo", "usv-monotone", "--samples", "3", "--chunk", "2", "--t1", "0.5",
               "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    summary = json.loads((tmp_path / "montecarlo_summary.json").read_text())
    st = summary["stats"]
    assert st["samples"] == 3 and "never_below_1e-3_share" in st
    for key in ("final_relative_error", "time_to_1e-3", "peak_control", "integrated_control_effort",
                "d_hat_final", "mu_error_final"):
        assert key in st
    for f in ("mc_fan_chart.png", "mc_histograms.png"):
        assert (tmp_path / f).stat().st_size > 1000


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
