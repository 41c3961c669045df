"""Issue 30, the third hardening round, second half: a resume keyed on the code as well as the
numbers, chunk files checked against the run's shapes, complex numbers and NaN parameters
refused, plants whose integer fields would be stacked, ``--cpu-devices`` capped, sweeps too
large for memory, a start at the NE, a state too large for any horizon, and ``animate`` on
non-finite positions. Every case is one line (``error: ...``) with exit status 2, or a run
that ends as it should."""

import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import textwrap

import jax.numpy as jnp
import numpy as np
import pytest

import jaxne
from jaxne.cli import main
from jaxne.errors import JaxneError, ValidationError
from jaxne.scenarios import load

DATA = pathlib.Path(__file__).with_name("data")
TINY = DATA / "tiny.toml"
ROOT = str(pathlib.Path(__file__).resolve().parents[1])


class Reached(Exception):
    """Every check passed: the verb would start its real work here."""


def _reached(*args, **kwargs):
    raise Reached


def _one_line(capsys, *patterns) -> str:
    """The one ``error: ... Fix: ...`` line on stderr, matching every pattern."""
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: ") and "Fix:" in err, err
    for p in patterns:
        assert re.search(p, err), (p, err)
    return err


# ---------------------------------------------------------------- item 3: resume keys on code
# tiny.py's problem, on a USV whose damping law lives in a module the build file imports
PLANT_PY = '''
from jaxne.plants import USV3DOF

FACTOR = {factor}


class DampedUSV(USV3DOF):
    """Table I's USV with (FACTOR - 1) xd more damping (the law the test edits), in the
    acceleration the closed loop integrates."""

    def acceleration(self, x, xd, u, d, frame=None):
        return USV3DOF.acceleration(self, x, xd, u, d, frame) - (FACTOR - 1.0) * xd
'''

BUILD_PY = '''
import numpy as np

import jaxne
from hardening3b_plant import DampedUSV
from jaxne.disturbances import paper_disturbance
from jaxne.random_games import random_quadratic_game


def build():
    game = random_quadratic_game(3, 4, 3, 2, margin=1.0)
    pair = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    ring = jaxne.Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0)], directed=True)
    x0 = np.random.default_rng(0).normal(size=(4, 3))
    return jaxne.Problem(game, DampedUSV(), [pair, pair], ring, x0, disturbance=paper_disturbance(4),
                         loop=jaxne.LoopOptions(eta0="x0", estimates0="eta0"),
                         options=jaxne.SimulationOptions(save_every=0.1), name="damped", t1=1.0)
'''


def _damped(folder: pathlib.Path, factor: float) -> pathlib.Path:
    """The scenario file of the damped problem with the plant module at ``factor``, loaded
    afresh (the plant module and the build module dropped from ``sys.modules``: a new process
    would import them anew)."""
    (folder / "hardening3b_plant.py").write_text(PLANT_PY.format(factor=factor))
    (folder / "damped.py").write_text(BUILD_PY)
    (folder / "damped.toml").write_text('[scenario]\nkind = "python"\nbuild = "damped.py:build"\n')
    for name in [m for m in sys.modules if m == "hardening3b_plant" or m.startswith("jaxne_user_damped_")]:
        del sys.modules[name]
    return folder / "damped.toml"


def _rewrite(path, **changes):
    """Rewrite the chunk file ``path`` with some arrays (or its ``meta``) replaced."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(str(z["meta"]))
    meta = changes.pop("meta", meta)
    arrays.update(changes)
    np.savez(path, **arrays, meta=json.dumps(meta, sort_keys=True))


def test_resume_refuses_chunks_of_other_code_and_of_other_shapes(tmp_path, capsys):
    """Item 3. A chunk whose metadata matches but whose arrays hold one sample fewer, or a
    save time fewer, is refused with the fix (before: '3 samples' of a 4-sample run, exit 0);
    the fix works. After the plant's damping law changed in a module the build file imports,
    the configuration hash is unchanged (problem, plant parameters and tree, build file's
    bytes) but the code hash is not, and the resume is refused (before: a study whose first
    samples came from the old plant). A chunk written before the code hash existed still
    resumes (its code cannot be checked)."""
    from jaxne.batch._chunks import code_hash
    from jaxne.batch._options import StudyOptions
    from jaxne.batch._study import prepare
    from jaxne.montecarlo import montecarlo

    src, out = tmp_path / "src", tmp_path / "mc"
    src.mkdir()
    toml = _damped(src, 1.0)
    sc = load(toml)
    full = montecarlo(sc, 4, 0, chunk=2, t1=0.3, out=out, progress=False)
    argv = ["montecarlo", str(toml), "--samples", "4", "--chunk", "2", "--t1", "0.3", "--seed", "0",
            "--out", str(out), "--resume", "--quiet"]
    chunk = out / "chunks" / "chunk_00001.npz"
    good = chunk.read_bytes()
    with np.load(chunk) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
    short = {k: v[:1] for k, v in arrays.items()}  # one sample fewer
    assert main(argv) == 0 and "4 samples" in capsys.readouterr().out  # all there: as before
    for damage, shape in ((short, r"\(1, 4\)"), ({"error": arrays["error"][:, :3]}, r"\(2, 3\)"),
                          ({"d_hat": arrays["d_hat"].astype(str)}, r"\(2, 4\) \(<U")):
        chunk.write_bytes(good)
        _rewrite(chunk, **damage)
        assert main(argv) == 2
        _one_line(capsys, r"chunk_00001\.npz: holds \w+ of shape " + shape, "needs",
                  "delete it and resume")
    chunk.unlink()  # the fix: the chunk is recomputed
    again = montecarlo(sc, 4, 0, chunk=2, t1=0.3, out=out, progress=False, resume=True)
    assert np.array_equal(again.error, full.error) and again.error.shape == (4, 4)

    study = prepare(sc, 4, 0, StudyOptions(chunk=2, t1=0.3))
    changed = load(_damped(src, 1.5))  # the damping law edited in the imported module
    other = prepare(changed, 4, 0, StudyOptions(chunk=2, t1=0.3))
    assert other.meta()["config"] == study.meta()["config"]  # what the hash alone could not see
    assert code_hash(other.loop, other.y0, other.gains) != code_hash(study.loop, study.y0, study.gains)
    with pytest.raises(JaxneError, match="different run: by other code"):
        montecarlo(changed, 4, 0, chunk=2, t1=0.3, out=out, progress=False, resume=True)
    assert main(argv) == 2
    _one_line(capsys, r"chunk_00000\.npz: was written by a different run: by other code",
              "a module the build file imports", "another --out folder")

    for path in sorted((out / "chunks").glob("chunk_*.npz")):  # as written before the code hash
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
        _rewrite(path, meta={k: v for k, v in meta.items() if k != "code"})
    old = montecarlo(changed, 4, 0, chunk=2, t1=0.3, out=out, progress=False, resume=True)
    assert np.array_equal(old.error, full.error)


def test_the_code_hash_is_the_same_in_fresh_processes_and_in_this_one():
    """The code hash of tiny's study in two fresh processes with different string hashing
    (``PYTHONHASHSEED``: no set or dict order may reach the hash) and in this process, after
    other tests traced other programs. (Edits of jaxne's own code while the test runs change
    the fresh processes' hash: that is the point of it.)"""
    from jaxne.batch._chunks import code_hash
    from jaxne.batch._options import StudyOptions
    from jaxne.batch._study import prepare

    script = textwrap.dedent(f'''
        from jaxne.batch._chunks import code_hash
        from jaxne.batch._options import StudyOptions
        from jaxne.batch._study import prepare
        from jaxne.scenarios import load

        s = prepare(load({str(TINY)!r}), 4, 0, StudyOptions(chunk=2, t1=0.3))
        print(code_hash(s.loop, s.y0, s.gains))
    ''')
    procs = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env={**os.environ, "PYTHONHASHSEED": seed,
                                              "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")})
             for seed in ("1", "2")]
    s = prepare(load(TINY), 4, 0, StudyOptions(chunk=2, t1=0.3))
    here = code_hash(s.loop, s.y0, s.gains)
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        assert p.returncode == 0, stderr[-3000:]
        assert stdout.strip().splitlines()[-1] == here


# ------------------------------------------------------------- items 7 and 8: numbers refused
def test_complex_numbers_are_refused_not_cut_to_their_real_parts(tmp_path, capsys):
    """Items 7 and 8: a complex-valued cost (before: JAX's raw TypeError at the first
    gradient) is refused when the game is made, naming the cost; complex constraint data and a
    complex point (before: silently cut to their real parts) are refused, naming the argument;
    the CLI prints one line."""
    J = lambda x: jnp.sum(x ** 2, axis=1)  # noqa: E731
    with pytest.raises(ValidationError, match=r"^cost: J\(x\) returns complex values \(complex128\)"):
        jaxne.CoalitionGame([[0, 1]], lambda x: (1 + 1j) * J(x), action_dim=1)
    B, b = np.ones((2, 1, 1)), np.ones((2, 1))
    for kw, name in ((dict(local_A=B * (1 + 2j), local_b=b), "local_A"),
                     (dict(coupling_A=B, coupling_b=b + 0.5j), "coupling_b")):
        with pytest.raises(ValidationError, match=rf"^{name}: has complex entries"):
            jaxne.CoalitionGame([[0, 1]], J, action_dim=1, **kw)
    game = jaxne.CoalitionGame([[0, 1]], J, action_dim=1)
    with pytest.raises(ValidationError, match=r"^x0: has complex entries \(complex128, e\.g\. .*1\+1j"):
        game.check_point(np.array([[1 + 1j], [0.0]]), "x0")
    with pytest.raises(ValidationError, match=r"^x: expected an array of real numbers, got dtype <U"):
        game.check_point([["a"], ["b"]])
    assert np.array_equal(np.asarray(game.check_point([[1], [True]])), [[1.0], [1.0]])  # real: as before
    (tmp_path / "c.py").write_text(textwrap.dedent('''
        import jax.numpy as jnp
        import jaxne

        def build():
            jaxne.CoalitionGame([[0, 1]], lambda x: jnp.exp(1j * x[:, 0]), action_dim=1)
    '''))
    (tmp_path / "c.toml").write_text('[scenario]\nkind = "python"\nbuild = "c.py:build"\n')
    assert main(["run", str(tmp_path / "c.toml"), "--out", str(tmp_path / "out")]) == 2
    _one_line(capsys, r"^error: cost: J\(x\) returns complex values")
    assert not (tmp_path / "out").exists()


class _Mass(jaxne.plants.ELPlant):
    """``m x'' = u + d`` in one coordinate; its inertia ``sqrt(m - 2)`` is NaN for ``m < 2``."""

    def __init__(self, m=1.0):
        self.mu = {"m": jnp.asarray(float(m))}

    @property
    def dof(self):
        return 1

    def inertia(self, x, mu):
        return jnp.sqrt(mu["m"] - 2.0) * jnp.eye(1)

    def coriolis(self, x, xd, mu):
        return jnp.zeros((1, 1))

    def d_term(self, x, xd, y, mu):
        return jnp.zeros(1)


def test_plants_with_integer_fields_or_nan_parameters_are_refused_when_made():
    """Item 7: a plant with a non-static ``int`` field (stacked over the agents it becomes an
    array, and ``if dof != r`` raised numpy's 'truth value of an array is ambiguous' in the
    loop) is refused when made, naming the field and the fix; static, it works. Item 8: NaN
    parameters (``NaN <= 0`` is false: they passed the inertia check) are refused when made,
    and an ``E`` that is NaN at finite parameters fails the inertia check (before: passed,
    then NaN states)."""
    import equinox as eqx

    from jaxne.plants import TwoLinkArm
    from jaxne.plants.base import inertia_defects

    def counted(static: bool):
        class Counted(jaxne.plants.ELPlant):
            n_dof: int = eqx.field(static=True) if static else 1

            def __init__(self):
                self.mu = {"m": jnp.asarray(1.0)}
                self.n_dof = 1

            @property
            def dof(self):
                return self.n_dof

            def inertia(self, x, mu):
                return mu["m"] * jnp.eye(self.n_dof)

            def coriolis(self, x, xd, mu):
                return jnp.zeros((1, 1))

            def d_term(self, x, xd, y, mu):
                return jnp.zeros(1)

        return Counted()

    with pytest.raises(ValidationError, match=r"^Counted\.n_dof: is a non-static int field \(1\).*"
                                              r"Fix: declare it `n_dof: int = eqx\.field\(static=True\)`"):
        counted(False)
    plant = counted(True)
    game = jaxne.CoalitionGame([[0, 1]], lambda x: jnp.sum(x ** 2, axis=1), action_dim=1)
    pair = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    loop, y0 = jaxne.Problem(game, plant, [pair], pair, np.ones((2, 1)), t1=1.0).build()
    assert loop.plant.dof == 1
    with pytest.raises(ValidationError, match=r"^TwoLinkArm\.mu\['p1'\]: must be finite, got nan"):
        TwoLinkArm(dict(p1=float("nan"), p2=0.05, p3=0.08, p4=6.4, p5=1.6))
    E = np.broadcast_to(np.eye(3), (3, 3, 3)).copy()
    E[0, 0, 0], E[1, 2, 1] = np.nan, np.inf  # eigvalsh would say [0, 0, 1] or raise
    defective, margin = inertia_defects(E)
    assert defective.tolist() == [True, True, False] and np.isnan(margin[:2]).all() and margin[2] == 1.0
    with pytest.raises(ValidationError, match=r"^plants: the inertia matrix E is not positive definite "
                                              r"at x0 for agents \[0, 1\] \(smallest eigenvalue nan\)"):
        jaxne.Problem(game, _Mass(), [pair], pair, np.ones((2, 1)), t1=1.0).build()


def test_cpu_devices_are_capped_at_a_few_per_core(tmp_path, capsys, monkeypatch):
    """Item 7: ``--cpu-devices 2000`` padded every chunk to 2000 rollouts (a timeout) and
    100000 crashed JAX (a segfault): refused in one line above 8 per core (at least 64, at
    most 1024), before anything is loaded; the cap itself passes."""
    from jaxne.runtime import max_cpu_devices

    top = max_cpu_devices()
    assert 64 <= top <= 1024
    for count in ("2000", "100000", str(top + 1)):
        argv = ["montecarlo", str(TINY), "--samples", "2", "--cpu-devices", count, "--out", str(tmp_path)]
        assert main(argv) == 2
        _one_line(capsys, rf"^error: --cpu-devices: {count} CPU devices is more than {top} "
                  r"\(8 per core", rf"Fix: pass --cpu-devices N with N <= {top}")
    monkeypatch.setattr("jaxne.equilibrium._oracle.solve_ne", _reached)
    with pytest.raises(Reached):
        main(["montecarlo", str(TINY), "--samples", "2", "--cpu-devices", str(top), "--out", str(tmp_path)])


def test_a_sweep_whose_values_times_samples_do_not_fit_is_refused_before_work(tmp_path, capsys,
                                                                              monkeypatch):
    """Item 7: a sweep's memory check counts every value's samples (2000 values x 64 samples
    of usv-monotone failed with RESOURCE_EXHAUSTED; refused on this case by hand, 31.7 GiB
    against a 32 GiB machine). Here 400 values x 64 samples of tiny on a machine said to have
    64 MiB: refused before the reference NE is solved; one value of the same passes."""
    monkeypatch.setattr("jaxne._memory.physical_memory", lambda: 64 * 2**20)
    monkeypatch.setattr("jaxne.equilibrium._oracle.solve_ne", _reached)
    values = ",".join(f"{v:.4f}" for v in np.linspace(2.5, 4.0, 400))
    argv = ["montecarlo", str(TINY), "--samples", "64", "--out", str(tmp_path), "--quiet", "--sweep"]
    assert main([*argv, f"gains.alpha={values}"]) == 2
    _one_line(capsys, r"^error: n_samples / t1: 25600 samples over 1 s saved every 0\.1 s needs about "
              r"[\d.]+ MiB of memory, more than 50% of this machine's 64 MiB")
    with pytest.raises(Reached):
        main([*argv, "gains.alpha=3"])


# ------------------------------------------------------------ a start at the NE, a huge state
# four point masses (r = 1, tests/test_hardening3.py's), pushed by d(t) = sin(t), from the NE 0
LINE_PY = textwrap.dedent('''
    import numpy as np

    from jaxne.disturbances import Sinusoids
    from point_mass import line_problem


    def build():
        push = Sinusoids(np.ones((4, 1, 1)), np.ones((4, 1, 1)), np.zeros((4, 1, 1)))
        return line_problem(np.zeros((4, 1)), disturbance=push, name="at-the-ne", t1=0.5)
''')
POINT_MASS = pathlib.Path(__file__).with_name("data") / "point_mass.py"



@pytest.fixture(scope="module")
def at_the_ne(tmp_path_factory):
    """``(scenario file, run folder)`` of a ``jaxne run`` that starts at the NE."""
    root = tmp_path_factory.mktemp("at_the_ne")
    (root / "line.py").write_text(LINE_PY)
    shutil.copy(POINT_MASS, root)
    (root / "line.toml").write_text('[scenario]\nkind = "python"\nbuild = "line.py:build"\n')
    assert main(["run", str(root / "line.toml"), "--out", str(root / "out"), "--quiet"]) == 0
    return root / "line.toml", root / "out" / "at-the-ne"


def test_a_start_at_the_ne_reports_the_absolute_error_and_says_so(at_the_ne):
    """Item 8: from ``x0 = x*`` the relative error divided by 1e-300 (1e299 for a loop pushed a
    few centimetres, judged 'converging'); it is now the absolute ``||x - x*||``, and the run's
    message (console and ``summary.json``) says so. Away from the NE it is relative as before."""
    from jaxne.metrics import error_note, relative_error

    summary = json.loads((at_the_ne[1] / "summary.json").read_text())
    gap = np.linalg.norm(np.asarray(summary["final_state"]) - np.asarray(summary["reference_ne"]))
    assert 1e-6 < gap < 1.0 and np.isclose(summary["final_relative_error"], gap, rtol=1e-9)
    assert "the error reported as relative is the absolute ||x - x*||" in summary["message"]
    x = np.array([[[0.0], [0.0]], [[3.0], [4.0]]])
    assert np.allclose(relative_error(x, np.zeros((2, 1))), [0.0, 5.0])  # from the NE: absolute
    assert np.allclose(relative_error(x + 1.0, np.zeros((2, 1))), [1.0, np.sqrt(41 / 2)])  # relative
    assert error_note(np.ones((2, 1)), np.zeros((2, 1))) is None


def test_a_state_too_large_for_any_horizon_names_the_problem_not_t1(at_the_ne, tmp_path, capsys,
                                                                     monkeypatch):
    """Item 8: when the two save points every run keeps do not fit (one save point of 100,000
    agents' state is 320 GB), the refusal said 'shorten t1'; it now names the problem's size
    and what helps (fewer agents, a machine with more memory), for ``jaxne run`` and
    ``Problem.simulate``; a horizon too long still says to shorten it."""
    from jaxne._memory import check_saved_points

    monkeypatch.setattr("jaxne.run.analyse", _reached)
    monkeypatch.setattr("jaxne._memory.physical_memory", lambda: 2**30)
    with pytest.raises(ValidationError, match=r"^problem size: the two save points .* \(2400000000000 "
                                              r"bytes each\) take about 4.37 TiB .*Fix: simulate fewer agents"):
        check_saved_points(1.0, 0.5, 3 * 10**11)
    argv = ["run", str(at_the_ne[0]), "--out", str(tmp_path / "out")]
    assert main([*argv, "--t1", "1e9"]) == 2
    _one_line(capsys, r"^error: t1 / save_every: .* Fix: shorten t1")
    monkeypatch.setattr("jaxne._memory.physical_memory", lambda: 2**10)  # less than two save points
    assert main(argv) == 2
    _one_line(capsys, r"^error: problem size: the two save points every run keeps", "whatever the horizon",
              r"Fix: simulate fewer agents .* or use a machine with more memory")
    with pytest.raises(ValidationError, match=r"^problem size: .*simulate fewer agents"):
        load(at_the_ne[0]).simulate(t1=0.1, progress=False)


# -------------------------------------------------------------- item 6: animate on NaN and inf
def test_animate_draws_finite_limits_around_non_finite_positions(at_the_ne, tmp_path, capsys):
    """Items 4 and 6: ``animate`` on a trajectory with NaN and inf positions set its axis
    limits from them (matplotlib: 'Axis limits cannot be NaN or Inf', a traceback); the limits
    now come from the finite points, and a file with no finite position is one line."""
    import xarray as xr

    for name, values in (("some", None), ("none", np.nan)):
        folder = tmp_path / name
        shutil.copytree(at_the_ne[1], folder)
        with xr.open_dataset(at_the_ne[1] / "trajectory.nc") as ds:
            ds = ds.load()
        x = ds["x"].values.copy()
        if values is None:
            x[3, 0], x[5, 2], x[-1, 1] = np.nan, np.inf, -np.inf
        else:
            x[:] = values
        ds["x"] = (ds["x"].dims, x, ds["x"].attrs)
        (folder / "trajectory.nc").unlink()
        ds.to_netcdf(folder / "trajectory.nc")
        for gif in folder.glob("*.gif"):
            gif.unlink()
        rc = main(["animate", str(folder), "--frames", "2"])
        if values is None:
            assert rc == 0 and capsys.readouterr().err == ""
            assert [p.name for p in folder.glob("*.gif")] == ["configurations.gif"]
        else:
            assert rc == 2
            _one_line(capsys, r"trajectory\.nc: no saved position is finite")
            assert not list(folder.glob("*.gif"))


def test_the_tuning_curves_have_whole_step_ticks(tmp_path, monkeypatch):
    """A short tuning run (three steps) labels its step axis 0, 1, 2, not 0.25, 0.5, ...
    (issue 30, item 8)."""
    import jaxne.figures._tuning as tuning

    ticks, finish = [], tuning.finish

    def spy(fig, ax, *args, **kwargs):
        lo, hi = ax.get_xlim()
        ticks.append([t for t in ax.get_xticks() if lo <= t <= hi])
        return finish(fig, ax, *args, **kwargs)

    monkeypatch.setattr(tuning, "finish", spy)
    history = [{"step": i, "loss": 1.0 / (i + 1), "gains": {"alpha": 3.0 + i}} for i in range(3)]
    tuning.tuning_figures(history, tmp_path, name="three steps")
    assert len(ticks) == 2 and all(ts and all(float(t).is_integer() for t in ts) for ts in ticks), ticks


def test_batched_verbs_step_at_dt_on_a_scenario_that_ships_a_step_schedule():
    """usv-monotone ships a step schedule for `jaxne run` (issue 29); Monte Carlo, sweeps and
    tuning step at dt throughout (one vmapped solve has no chunks to end at the schedule's
    times): a study of a problem with a schedule runs (before: ``options.dt_after: a step
    schedule is used by simulate only``), gives the results of the same problem without one bit
    for bit, and hashes the same, so that chunks written before the scenario shipped its
    schedule still resume."""
    from jaxne.batch._chunks import config_hash
    from jaxne.montecarlo import MCConfig, montecarlo

    assert load("usv-monotone").options.dt_after  # the shipped schedule this test is about
    plain = load(TINY)
    ruled = load(TINY, {"simulation.dt_after": [[0.1, 2.0 * float(plain.options.dt)]]})
    assert ruled.options.dt_after and "dt_after" in ruled.raw["simulation"]
    a, b = (montecarlo(p, 2, 0, t1=0.3, chunk=2, progress=False) for p in (plain, ruled))
    assert np.array_equal(a.error, b.error) and np.array_equal(a.peak_u, b.peak_u)
    hashes = {config_hash(p, 2, [0, 0], 0.3, 2, MCConfig(), p.gains) for p in (plain, ruled)}
    assert len(hashes) == 1


def test_a_shipped_step_schedule_yields_to_overrides_of_what_it_was_chosen_for():
    """usv-monotone's schedule was measured for its own dt, its solver and the ideal loop:
    ``--set simulation.dt=...`` (or the solver) means that step throughout, and a sampled
    effect turned on by ``--set`` runs (before: ``options.dt_after: a step schedule with
    sampled effects ... is not supported`` for ``--set control.period=...``). A schedule the
    overrides set is kept, and a file that writes a schedule and a sampled effect is refused."""
    shipped = load("usv-monotone").options.dt_after
    assert shipped
    assert load("usv-monotone", {"gains.alpha": 2.5}).options.dt_after == shipped
    finer = load("usv-monotone", {"simulation.dt": 2.5e-4})
    assert finer.options.dt_after == () and "dt_after" not in finer.raw["simulation"]
    sampled = load("usv-monotone", {"control.period": 2e-3})
    assert sampled.options.dt_after == () and sampled.realism.sampled
    assert load("usv-monotone").with_setting("control.period", 2e-3).options.dt_after == ()
    assert load("usv-monotone").with_setting("gains.alpha", 2.0).options.dt_after == shipped
    traj = sampled.simulate(t1=0.02, progress=False)
    assert traj.status == "ok"
    kept = load("usv-monotone", {"simulation.dt": 5e-4, "simulation.dt_after": [[10.0, 1e-3]]})
    assert kept.options.dt_after == ((10.0, 1e-3),)
    both = load("usv-monotone", {"control.period": 2e-3, "simulation.dt_after": [[10.0, 2e-3]]})
    with pytest.raises(ValidationError, match="dt_after"):
        both.simulate(t1=0.02, progress=False)
