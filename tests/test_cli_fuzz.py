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
