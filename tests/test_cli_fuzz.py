"""The command line under random argument lists: every verb, good and bad flags and values.

Whatever the arguments, ``jaxne`` returns 0 or exits with status 2 and one line ``error: ...
Fix: ...``, never a traceback. The CLI runs in-process; the first step of real work in each verb
(the oracle's analysis of ``run``, Monte Carlo's reference NE, ``tune``'s gain bounds, joining a
multi-process run) is replaced by a stub that stops the example, so a valid combination counts
as accepted without simulating anything, while every check before it runs for real.
"""

import contextlib
import io
import json
import pathlib
import shutil

import pytest
from conftest import examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxne._distributed import parse_address
from jaxne.cli import main

TINY = str(pathlib.Path(__file__).with_name("data") / "tiny.toml")


class Reached(Exception):
    """The arguments passed every check: the verb would start its real work here."""


def _reached(*args, **kwargs):
    raise Reached


INTS = ["0", "1", "1", "2", "2", "3", "4", "-1", "-2", "1000000000000", "9223372036854775808", "2.5", "abc"]
FLOATS = ["0", "0.2", "0.2", "0.5", "1", "2", "-1", "1e-9", "1e12", "nan", "inf", "-inf", "1e308", "abc", ""]
COORDINATORS = ["127.0.0.1:1", "localhost:12355", "bad", ":", "127.0.0.1:", "host:99999", "[::1]:5",
                "a:b:c"]  # no unresolvable names: a DNS lookup may be slow
RARE = ["--bogus", "-h"]  # argparse's own exits, drawn now and then


@pytest.fixture(scope="module")
def places(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    (root / "file").write_text("x")
    (root / "empty").mkdir()
    (root / "garbage.toml").write_text("[scenario\nkind = ")
    (root / "escape.toml").write_text(f'[scenario]\nkind = "python"\nbuild = "{TINY[:-5]}.py:build"\n'
                                      'name = "../escaped"\n')
    (root / "run").mkdir()
    (root / "run" / "summary.json").write_text('{"scenario": ')
    (root / "gains.json").write_text(json.dumps({"gains": {"alpha": 1, "beta": 2, "gamma": 3}}))
    (root / "sigma.json").write_text(json.dumps({"gains": {"alpha": 1, "beta": 2, "gamma": 3, "kappa": 4,
                                                           "zeta": 1}}))
    paths = [str(root / p) for p in ("out", "file", "file/sub", "empty", "run", "nothing/deeper")]
    scenarios = [TINY, "usv-monotone", "no-such-scenario", str(root / "garbage.toml"),
                 str(root / "escape.toml"), str(root / "file"), ""]
    return root, paths, scenarios


def _argv(draw, places):
    root, paths, scenarios = places
    value = lambda pool: draw(st.sampled_from(pool))  # noqa: E731
    verb = value(["run", "montecarlo", "tune", "plot", "animate"] * 5 + ["frobnicate", "--version"])
    flags = {
        "run": {"--t1": FLOATS, "--out": paths, "--gains": [str(root / "gains.json"), str(root / "sigma.json"),
                                                              str(root / "file"), str(root / "none.json")],
                "--set": ["gains.alpha=2.5", "gains.alfa=1", "simulation.dt=-1", "nonsense", "simulation.t1=1e12",
                          "simulation.save_every=1e-9", "scenario.name=../x"]},
        "montecarlo": {"--samples": INTS, "--chunk": INTS, "--t1": FLOATS, "--seed": INTS,
                       "--out": paths, "--coordinator": COORDINATORS, "--num-processes": INTS,
                       "--process-id": INTS, "--cpu-devices": INTS, "--coordinator-timeout": FLOATS,
                       "--set": ["gains.alpha=2.5", "gains.kappa=0", "simulation.save_every=1e-9"]},
        "tune": {"--steps": INTS, "--batch": INTS, "--t1": FLOATS, "--lr": FLOATS, "--heldout": INTS,
                 "--seed": INTS, "--out": paths},
        "plot": {"--out": paths},
        "animate": {"--out": paths, "--frames": INTS, "--fps": INTS},
    }.get(verb, {})
    if verb == "montecarlo" and draw(st.integers(0, 3)):  # --samples is required: mostly given
        argv_extra = ["--samples", value(INTS)]
    else:
        argv_extra = []
    switches = {"run": ["--config-only", "--quiet"], "montecarlo": ["--resume", "--quiet"]}.get(verb, ["--quiet"])
    argv = [verb]
    if verb in ("run", "montecarlo", "tune"):
        argv += draw(st.lists(st.sampled_from(scenarios + [TINY] * 4), min_size=int(draw(st.integers(0, 5)) > 0),
                              max_size=2 if verb == "run" else 1))
    elif verb in ("plot", "animate"):
        argv += draw(st.lists(st.sampled_from(paths), min_size=int(draw(st.integers(0, 5)) > 0), max_size=1))
    argv += argv_extra
    for _ in range(draw(st.integers(0, 5))):
        kind = draw(st.integers(0, 9))
        if flags and kind < 7:
            flag = value(sorted(flags))
            argv += [flag, value(flags[flag])]
        else:
            argv.append(value(switches if kind < 9 else RARE))
    return argv


@settings(max_examples=examples(2000, 300), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_random_argument_lists_give_status_0_or_2_and_one_line(data, places, monkeypatch):
    root = places[0]
    monkeypatch.chdir(root)  # a default --out (results/...) lands here
    monkeypatch.setattr("jaxne.run.analyse", _reached)  # run: after its t1 and memory checks
    monkeypatch.setattr("jaxne.equilibrium._oracle.solve_ne", _reached)  # montecarlo: after every argument check
    monkeypatch.setattr("jaxne.equilibrium._theory.gain_bounds", _reached)  # tune: after the CLI's checks
    monkeypatch.setattr("jaxne._distributed.connect", lambda address, *a: (parse_address(address), _reached()))
    argv = _argv(data.draw, places)
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main(argv)
        except Reached:
            return
        except SystemExit as exc:  # argparse: --help, --version, bad flags
            rc = exc.code
    lines = err.getvalue().strip().splitlines()
    assert rc in (0, 2), (argv, rc, err.getvalue())
    assert "Traceback" not in err.getvalue(), (argv, err.getvalue())
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("error: ") and "Fix:" in lines[0], (argv, lines)


# ------------------------------------------------------------------- result files, randomly edited
# Issue 30's acceptance: the loaders of what the verbs write (a run's summary.json and the
# attributes of its trajectory.nc, read by `jaxne plot`; Monte Carlo's chunk files, read by
# `jaxne montecarlo --resume`) under random edits. Each case copies a pristine folder, edits one
# file, and runs the verb: status 0 (the edit was harmless) or 2 with one line, never a
# traceback. The figures are stubbed (their drawing is not a loader), and so is a chunk's
# rollout (an edit never removes a chunk file, so a resume has nothing to compute).

LINE_PY = "from point_mass import line_problem\n\n\ndef build():\n    return line_problem()\n"
POINT_MASS = pathlib.Path(__file__).with_name("data") / "point_mass.py"

MC_ARGS = ["--samples", "4", "--chunk", "2", "--t1", "0.3", "--seed", "0"]

json_scalars = st.one_of(st.none(), st.booleans(), st.integers(-(2**63), 2**63 - 1), st.integers(-3, 20),
                         st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                         st.sampled_from(["ok", "diverged", "non-finite", "[1,", "{", "red", "box"]))
json_values = st.recursive(json_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=3)), max_leaves=10)
attr_values = st.one_of(st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=12),
                        st.integers(-(2**31), 2**31 - 1), st.floats(allow_nan=True, allow_infinity=True),
                        st.sampled_from(["ok", "[]", "[0, 99]", "{}", "{\"alpha\": -1}", "nan", "1e400"]))


def _edit_json(draw, data, values=json_values):
    """``data`` (parsed JSON, or TOML tables) with one entry deleted, replaced by one of
    ``values`` or added, at any depth (edited in place)."""
    if not isinstance(data, (dict, list)) or not data:
        return draw(values)
    node, depth = data, 0
    while True:
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        key = draw(st.sampled_from(keys))
        child = node[key]
        if isinstance(child, (dict, list)) and child and draw(st.integers(0, 2)) and depth < 5:
            node, depth = child, depth + 1
            continue
        op = draw(st.sampled_from(["delete", "replace", "replace", "add"]))
        if op == "delete":
            del node[key]
        elif op == "replace":
            node[key] = draw(values)
        elif isinstance(node, dict):
            node[draw(st.text(min_size=1, max_size=6))] = draw(values)
        else:
            node.append(draw(values))
        return data


def _edit_bytes(draw, raw: bytes) -> bytes:
    """``raw`` cut short or with one byte changed."""
    if draw(st.booleans()):
        return raw[: draw(st.integers(0, len(raw) - 1))]
    i = draw(st.integers(0, len(raw) - 1))
    return raw[:i] + bytes([draw(st.integers(0, 255))]) + raw[i + 1:]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Pristine folders: a run of four point masses (``jaxne run``) and the Monte Carlo folder
    of tiny (4 samples in chunks of 2) with its chunk files written as the run writes them
    (random numbers: a resume reads them and computes nothing)."""
    import numpy as np

    from jaxne.batch._chunks import chunk_shapes, code_hash, save_chunk
    from jaxne.batch._options import StudyOptions
    from jaxne.batch._study import prepare
    from jaxne.scenarios import load

    root = tmp_path_factory.mktemp("results")
    (root / "line.py").write_text(LINE_PY)
    shutil.copy(POINT_MASS, root)
    (root / "line.toml").write_text('[scenario]\nkind = "python"\nbuild = "line.py:build"\n')
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["run", str(root / "line.toml"), "--out", str(root / "runs"), "--quiet"]) == 0
    study = prepare(load(TINY), 4, 0, StudyOptions(chunk=2, t1=0.3))
    meta = {**study.meta(), "code": code_hash(study.loop, study.y0, study.gains)}
    rng = np.random.default_rng(0)
    (root / "mc" / "chunks").mkdir(parents=True)
    for k in range(study.n_chunks):
        lo, hi = study.span(k)
        arrays = {f: rng.random(shape) for f, shape in chunk_shapes(hi - lo, len(study.ts), 4).items()}
        arrays["finite"] = np.ones(hi - lo, dtype=bool)
        save_chunk(root / "mc" / "chunks" / f"chunk_{k:05d}.npz", arrays,
                   {**meta, "chunk_index": k, "samples": [lo, hi], "process": 0})
    return root


def _chunk_edit(draw, path):
    """Edit the chunk file ``path``: its metadata, one array, or its bytes."""
    import numpy as np

    kind = draw(st.sampled_from(["meta", "meta", "array", "array", "bytes"]))
    if kind == "bytes":
        path.write_bytes(_edit_bytes(draw, path.read_bytes()))
        return
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    if kind == "meta":
        meta = json.loads(str(arrays["meta"]))
        arrays["meta"] = (json.dumps(_edit_json(draw, meta)) if draw(st.integers(0, 4))
                          else draw(st.text(max_size=20)))
    else:
        name = draw(st.sampled_from(sorted(k for k in arrays if k != "meta")))
        a = arrays[name]
        op = draw(st.sampled_from(["drop", "cut", "cut time", "dtype", "nan", "scalar"]))
        if op == "drop":
            del arrays[name]
        elif op == "cut":
            arrays[name] = a[: draw(st.integers(0, max(len(a) - 1, 0)))]
        elif op == "cut time" and a.ndim > 1:
            arrays[name] = a[:, :-1]
        elif op == "dtype":
            arrays[name] = a.astype(draw(st.sampled_from([str, complex, bool, np.int8, np.float32])))
        elif op == "nan" and a.dtype.kind == "f":
            arrays[name] = np.full_like(a, np.nan)
        else:
            arrays[name] = np.asarray(draw(st.floats(allow_nan=True)))
    np.savez(path, **arrays)


@settings(max_examples=examples(150, 8), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_random_edits_of_result_files_give_status_0_or_2_and_one_line(data, results, monkeypatch):
    """Random edits of ``summary.json``, of ``trajectory.nc``'s attributes and of a chunk file
    (its metadata, an array's shape or type, its bytes): ``jaxne plot`` and ``jaxne montecarlo
    --resume`` return 0 or 2 with one ``error: ... Fix: ...`` line, never a traceback."""
    import shutil
    import uuid

    import xarray as xr

    draw = data.draw
    monkeypatch.setattr("jaxne.figures._plots.plot_all", lambda *a, **k: [])
    monkeypatch.setattr("jaxne.figures._plots.montecarlo_figures", lambda *a, **k: [])
    monkeypatch.setattr("jaxne.batch._study.Study.run", _reached)
    case = results / "cases" / uuid.uuid4().hex
    target = draw(st.sampled_from(["summary", "trajectory", "chunk", "chunk"]))
    if target == "chunk":
        shutil.copytree(results / "mc", case)
        _chunk_edit(draw, case / "chunks" / f"chunk_{draw(st.integers(0, 1)):05d}.npz")
        argv = ["montecarlo", TINY, *MC_ARGS, "--out", str(case), "--resume", "--quiet"]
    else:
        shutil.copytree(results / "runs" / "line", case)
        if target == "summary":
            path = case / "summary.json"
            if draw(st.integers(0, 3)):
                path.write_text(json.dumps(_edit_json(draw, json.loads(path.read_text()))))
            else:
                path.write_bytes(_edit_bytes(draw, path.read_bytes()))
        else:
            with xr.open_dataset(case / "trajectory.nc", decode_times=False) as ds:
                ds = ds.load()
            holder = ds if draw(st.booleans()) else ds[draw(st.sampled_from(sorted(map(str, ds.variables))))]
            for _ in range(draw(st.integers(1, 3))):
                keys = sorted(holder.attrs) + ["status", "t_fault", "fault_agents", "gains", "units"]
                key = draw(st.sampled_from(keys))
                if draw(st.integers(0, 3)):
                    holder.attrs[key] = draw(attr_values)
                else:
                    holder.attrs.pop(key, None)
            (case / "trajectory.nc").unlink()
            try:
                ds.to_netcdf(case / "trajectory.nc")
            except Exception:  # noqa: BLE001 - an attribute netCDF cannot hold: no such file
                return
        argv = ["plot", str(case), "--out", str(case / "figures")]
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main(argv)
        except Reached:
            return
    lines = err.getvalue().strip().splitlines()
    assert rc in (0, 2), (target, rc, err.getvalue())
    assert "Traceback" not in err.getvalue(), (target, err.getvalue())
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("error: ") and "Fix:" in lines[0], (target, lines)
