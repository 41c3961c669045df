"""Issue 30, the third hardening round, tried as a hostile user would: `jaxne run` never
replaces a folder it did not write (nor a locked one), a sweep never overwrites another
sweep's files, a build function's sys.exit is an error, a game without coupling constraints
or of one coordinate runs to the end, and the arguments that failed late are checked first."""

import json
import os
import pathlib
import re
import shutil
import socket
import textwrap

import numpy as np
import pytest

from jaxne.cli import main
from jaxne.errors import ValidationError
from jaxne.scenarios import load

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"

# Four point masses (r = 1) in two coalitions, no constraint at all (p = 0): both late crashes
# of the second round at once, on a loop that compiles in seconds.
LINE_PY = "from point_mass import line_problem\n\n\ndef build():\n    return line_problem()\n"
POINT_MASS = pathlib.Path(__file__).with_name("data") / "point_mass.py"



def _one_line(capsys, match, *, last=False):
    err = capsys.readouterr().err.strip()
    lines = err.splitlines()
    line = lines[-1] if last else err
    assert (last or len(lines) == 1) and re.search(match, line) and "Traceback" not in err, err
    return line


def _toml(folder, name, body):
    path = pathlib.Path(folder) / name
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


def _snapshot(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def line(tmp_path_factory):
    """The point-mass scenario's file and one computed run of it (``jaxne.run.compute``)."""
    from jaxne.run import compute

    root = tmp_path_factory.mktemp("line")
    (root / "line.py").write_text(LINE_PY)
    shutil.copy(POINT_MASS, root)
    toml = _toml(root, "line.toml", '[scenario]\nkind = "python"\nbuild = "line.py:build"\n')
    return toml, compute(load(toml), progress=False)


# --- 5. a game without coupling constraints, and one of one coordinate ---------------------

def test_uncoupled_one_coordinate_game_runs_to_the_end_and_writes_everything(line, tmp_path):
    """r = 1 and p = 0: the summary (no rho to drift: None, not max() of nothing), the
    battlefield (x[0] against time: `_spread_labels` read pts[:, 1]) and the trajectory are
    written, and `jaxne plot` redraws them."""
    from jaxne.figures._plots import _spread_labels
    from jaxne.run import write

    _, result = line
    assert result.problem.game.r == 1 and result.problem.game.p == 0
    summary = result.summary
    assert summary["status"] == "ok" and summary["invariants"]["max_drift_sum_rho"] is None
    assert summary["invariants"]["max_drift_sum_zeta"] is not None
    out = tmp_path / "line"
    files = write(result, out)
    assert {"summary.json", "trajectory.nc", "configurations.png", "error.png"} <= set(files)  # no box
    assert all((out / f).stat().st_size > 0 for f in files)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["invariants"]["max_drift_sum_rho"] is None
    assert main(["plot", str(out), "--out", str(tmp_path / "redrawn")]) == 0
    assert (tmp_path / "redrawn" / "configurations.png").exists()
    assert len(_spread_labels(np.array([[0.0], [0.0], [1.0]]), None)) == 3  # one column


# --- 2. `jaxne run` replaces OUT/NAME only when it is an unlocked run folder of its own -----

def test_run_refuses_to_replace_a_folder_it_did_not_write(tmp_path, capsys, monkeypatch):
    """A Monte Carlo study in OUT/NAME plus the user's notes: `jaxne run` refuses before any
    work, one line naming the folder and the fix, and every file stays."""
    monkeypatch.setattr("jaxne.run.run_scenario", lambda *a, **k: pytest.fail("simulated"))
    study = tmp_path / "res" / "tiny"
    (study / "chunks").mkdir(parents=True)
    (study / "chunks" / "chunk_00000.npz").write_bytes(b"chunk")
    (study / "montecarlo.npz").write_bytes(b"npz")
    (study / "NOTES.txt").write_text("my notes")
    before = _snapshot(study)
    assert main(["run", str(TINY), "--out", str(tmp_path / "res"), "--quiet"]) == 2
    _one_line(capsys, r"^error: --out: .*res/tiny exists and is not a jaxne run folder .*deleting "
              r"'NOTES.txt', 'chunks'.* Fix: choose another --out, or another scenario name "
              r"\(--set scenario.name=NEW\), or delete .*res/tiny yourself")
    assert _snapshot(study) == before
    assert sorted(p.name for p in (tmp_path / "res").iterdir()) == ["tiny"]  # nothing staged


def test_run_refuses_a_locked_folder_and_a_run_folder_holding_foreign_files(tmp_path, capsys, monkeypatch):
    """A run folder (its marker) locked by a live jaxne process, or holding a file jaxne did not
    write, is refused before any work; a stale lock (its process gone) is not a refusal."""
    from jaxne.io._files import check_replaceable

    monkeypatch.setattr("jaxne.run.run_scenario", lambda *a, **k: pytest.fail("simulated"))
    folder = tmp_path / "res" / "tiny"
    folder.mkdir(parents=True)
    (folder / ".jaxne-run").write_text("{}")
    (folder / "summary.json").write_text("{}")
    lock = folder / ".jaxne-lock.0"
    lock.write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "process_index": 0,
                                "process_count": 1, "config": "x", "started": "now"}))
    argv = ["run", str(TINY), "--out", str(tmp_path / "res"), "--quiet"]
    assert main(argv) == 2
    _one_line(capsys, rf"error: --out: .*res/tiny is locked by a running jaxne process \(pid {os.getpid()} "
              r"on .*\.jaxne-lock\.0\).* Fix: wait for it to finish, or choose another --out")
    lock.write_text(json.dumps({"pid": 2**22 + 12345, "host": socket.gethostname()}))  # no such pid
    check_replaceable(folder)  # stale: its run is gone
    lock.unlink()
    (folder / "NOTES.txt").write_text("mine")
    assert main(argv) == 2
    _one_line(capsys, r"error: --out: .*res/tiny is a jaxne run folder that also holds 'NOTES.txt', "
              r"which jaxne did not write.* Fix: move 'NOTES.txt' out of .*res/tiny")
    assert (folder / "NOTES.txt").read_text() == "mine"


def test_run_replaces_its_own_folder_old_or_new_and_rechecks_before_the_swap(line, tmp_path, monkeypatch):
    """A run folder (marker `.jaxne-run`, or a summary.json of a jaxne run written before the
    marker existed, with or without its trajectory.nc) is replaced by a rerun; a foreign file
    that appears while the new files are drawn is caught just before the swap, and the folder
    is left as it was with no temporary beside it."""
    from jaxne.figures import _plots as plots
    from jaxne.run import write

    _, result = line
    out = tmp_path / "line"
    write(result, out)
    marker = json.loads((out / ".jaxne-run").read_text())
    assert marker["written_by"] == "jaxne run" and marker["scenario"] == "line"
    (out / "battlefield.gif").write_bytes(b"GIF89a")  # `jaxne animate` writes beside the run
    write(result, out)  # a rerun replaces it whole
    assert not (out / "battlefield.gif").exists()
    (out / ".jaxne-run").unlink()  # a folder of an older version
    (out / "trajectory.nc").unlink()  # (the gallery keeps no trajectory file)
    write(result, out)
    assert (out / ".jaxne-run").exists() and (out / "trajectory.nc").exists()
    before = _snapshot(out)
    real = plots.plot_all

    def meanwhile(traj, game, folder, **kw):
        (out / "NOTES.txt").write_text("written while the run drew its figures")
        return real(traj, game, folder, **kw)

    monkeypatch.setattr(plots, "plot_all", meanwhile)
    with pytest.raises(ValidationError, match=r"also holds 'NOTES.txt', which jaxne did not write"):
        write(result, out)
    assert _snapshot(out) == {**before, "NOTES.txt": b"written while the run drew its figures"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["line"]  # no .line.partial-* left


def test_a_second_sweep_never_overwrites_another_sweeps_files(tmp_path, capsys, monkeypatch):
    """`--sweep` into a folder holding another setting's (or scenario's) sweep.json is refused
    before any work; the same sweep again is a rerun that may replace it; the files are written
    under the folder's lock, so a live Monte Carlo run in the folder refuses the write."""
    from jaxne.sweeps import SweepResult, check_folder, write

    monkeypatch.setattr("jaxne.sweeps.sweep", lambda *a, **k: pytest.fail("swept"))
    out = tmp_path / "sw"
    out.mkdir()
    old = {"written_by": "jaxne sweep", "scenario": "tiny", "setting": "gains.alpha", "rows": []}
    (out / "sweep.json").write_text(json.dumps(old))
    (out / "sweep.png").write_bytes(b"png")
    before = _snapshot(out)
    assert main(["montecarlo", str(TINY), "--samples", "1", "--t1", "0.2", "--sweep",
                 "communication.dropout=0,0.5", "--out", str(out), "--quiet"]) == 2
    _one_line(capsys, r"error: --out: .*sw already holds the sweep of gains.alpha on 'tiny'; this sweep "
              r"of communication.dropout on 'tiny' would overwrite .* Fix: choose another --out, or delete")
    assert _snapshot(out) == before
    check_folder(out, "tiny", "gains.alpha")  # the same sweep: a rerun
    with pytest.raises(ValidationError, match=r"the sweep of gains.alpha on 'tiny'"):
        check_folder(out, "other", "gains.alpha")
    check_folder(out, "other", "gains.alpha", replace=True)  # asked to
    (out / "sweep.json").write_text("not json")
    with pytest.raises(ValidationError, match=r"sweep.json and sweep.png that jaxne cannot read as a sweep's"):
        check_folder(out, "tiny", "gains.alpha")
    (out / "sweep.json").write_text(json.dumps(old))
    lock = out / ".jaxne-lock.1"  # a live Monte Carlo run's (another process index)
    lock.write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "process_index": 1,
                                "process_count": 1, "config": "a montecarlo run"}))
    res = SweepResult(setting="gains.alpha", values=[], results=[], scenario="tiny")
    with pytest.raises(ValidationError, match=r"is locked by another jaxne montecarlo .* with other settings"):
        write(res, out)
    assert _snapshot(out) == {**before, ".jaxne-lock.1": lock.read_bytes()}


# --- 4. a build function that exits --------------------------------------------------------

@pytest.mark.parametrize("body, rc, match", [
    ("import sys\n\ndef build():\n    sys.exit(0)\n", 2,
     r"^error: scenario.build: .*quits.py:build\(\) called sys.exit\(0\), so no problem was built. "
     r"Fix: a build file runs inside jaxne: return the jaxne.Problem instead of exiting"),
    ("import sys\nsys.exit(3)\n\ndef build():\n    pass\n", 2,
     r"^error: scenario.build: importing .*quits.py called sys.exit\(3\)"),
    ("import argparse\n\ndef build():\n    ap = argparse.ArgumentParser()\n"
     "    ap.add_argument('--size', required=True)\n    ap.parse_args()\n", 2,
     r"^error: scenario.build: .*quits.py:build\(\) called sys.exit\(2\) from argparse \(it parsed "
     r"jaxne's own command line, sys.argv\)"),
    ("def build():\n    raise KeyboardInterrupt\n", 130, r"^interrupted \(Ctrl-C\)$"),
])
def test_a_build_function_that_exits_is_an_error_not_a_success(tmp_path, capsys, body, rc, match):
    """sys.exit(0) in a build function made `jaxne run` exit 0 with nothing printed or written;
    now it is one `error:` line naming the build file (argparse's usage, which it prints first,
    stays above it), exit 2; Ctrl-C in it is Ctrl-C, exit 130."""
    (tmp_path / "quits.py").write_text(body)
    toml = _toml(tmp_path, "quits.toml", '[scenario]\nkind = "python"\nbuild = "quits.py:build"\n')
    assert main(["run", str(toml), "--out", str(tmp_path / "out"), "--quiet"]) == rc
    _one_line(capsys, match, last=True)
    assert not (tmp_path / "out").exists()


# --- 5. checks before work -----------------------------------------------------------------

def test_tune_arguments_are_checked_before_the_first_rollout(tmp_path, capsys, monkeypatch):
    """`--pareto -1` was refused after the whole tuning run; now before anything is loaded or
    rolled out (and `--pareto 0`, which quietly drew no front); `--lr inf` is refused too."""
    import jaxne.tune._study as study

    monkeypatch.setattr(study, "tune", lambda *a, **k: pytest.fail("tuned"))
    monkeypatch.setattr("jaxne.scenarios.load", lambda *a, **k: pytest.fail("loaded"))
    base = ["tune", str(TINY), "--out", str(tmp_path / "t"), "--quiet"]
    for extra, match in ((["--pareto", "-1"], r"--pareto: invalid number of limits -1. Fix: pass an integer "
                          r"between 1 and 50"),
                         (["--pareto", "0"], r"--pareto: invalid number of limits 0"),
                         (["--pareto", "51"], r"--pareto: invalid number of limits 51"),
                         (["--lr", "inf"], r"tune.learning_rate: must be a finite positive number, got inf"),
                         (["--lr", "nan"], r"tune.learning_rate: must be a finite positive number, got nan")):
        assert main(base + extra) == 2
        _one_line(capsys, "^error: " + match)
    assert not (tmp_path / "t").exists()
    with pytest.raises(ValidationError, match=r"pareto_k: invalid number of limits -1"):
        study.compute(object(), pareto_k=-1)  # the API: before any rollout too


def test_names_are_checked_in_bytes(tmp_path, capsys):
    """A name of 80 three-byte characters (240 bytes) passed the 200-character check and failed
    at write time; names are checked in bytes, leaving room for `.NAME.partial-XXXXXXXX`: the
    longest accepted name is really written."""
    from jaxne.io._files import NAME_BYTES, folder_name, staged_folder

    toml = _toml(tmp_path, "named.toml", f'[scenario]\nkind = "python"\nbuild = "{TINY.with_suffix(".py")}:build"\n'
                 f'name = "{"€" * 80}"\n')
    assert main(["run", str(toml), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    _one_line(capsys, r"error: scenario.name of .*named.toml: .* is 240 bytes long in UTF-8 \(80 characters\); "
              r"a folder's name may have at most 237 .*Fix: give the scenario a plain name")
    longest = "€" * (NAME_BYTES // 3) + "x" * (NAME_BYTES % 3)
    assert len(longest.encode()) == NAME_BYTES == 237 and folder_name(longest) == longest
    with pytest.raises(ValidationError, match=r"238 bytes"):
        folder_name(longest + "x")
    with staged_folder(tmp_path / longest) as staged:  # the file system takes it, temporaries too
        (staged / "summary.json").write_text("{}")
    assert (tmp_path / longest / "summary.json").exists()


# --- 7/8. late failures and misleading messages ----------------------------------------------

def test_gains_file_with_an_array_is_refused_at_load(tmp_path, capsys):
    """`"alpha": [3, 4]` was taken by Gains and failed in summary.json's to_dict after the run."""
    path = tmp_path / "g.json"
    path.write_text(json.dumps({"gains": {"alpha": [3, 4], "beta": 13, "gamma": 3, "kappa": 19}}))
    assert main(["run", str(TINY), "--gains", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    _one_line(capsys, r"^error: --gains alpha: expected one number in .*g.json, got \[3, 4\]. Fix: write one "
              r"number per gain")
    assert not (tmp_path / "o").exists()


def test_a_fixed_step_longer_than_the_save_interval_or_the_horizon_is_refused(tmp_path, capsys, monkeypatch):
    """dt = 0.5 s with save_every = 0.1 s, or dt = 0.08 s over a 0.05-s horizon, ran as one
    clipped step and reported `ok` with a state that had barely moved: refused before any work
    (by `jaxne run` and `jaxne.run.compute`)."""
    from jaxne.run import compute

    monkeypatch.setattr("jaxne.run.run_scenario", lambda *a, **k: pytest.fail("simulated"))
    out = ["--out", str(tmp_path / "o"), "--quiet"]
    assert main(["run", str(TINY), "--set", "simulation.dt=0.5", *out]) == 2
    _one_line(capsys, r"^error: simulation.dt: the fixed step dt = 0.5 s is longer than save_every = 0.1 s: "
              r"the heun solve would clip it .* Fix: set dt at most save_every and t1")
    assert main(["run", str(TINY), "--set", "simulation.dt=0.08", "--t1", "0.05", *out]) == 2
    _one_line(capsys, r"^error: simulation.dt: the fixed step dt = 0.08 s is longer than the horizon "
              r"t1 = 0.05 s")
    assert main(["montecarlo", str(TINY), "--samples", "1", "--set", "simulation.dt=0.5", *out]) == 2
    _one_line(capsys, r"^error: simulation.dt: the fixed step dt = 0.5 s is longer than save_every")
    with pytest.raises(ValidationError, match=r"longer than save_every"):
        compute(load(TINY, {"simulation.dt": 0.5}), progress=False)
    assert not (tmp_path / "o").exists()
    assert load(TINY, {"simulation.dt": 0.5, "simulation.solver": "tsit5"}).options.dt == 0.5  # a first step


def test_extends_from_the_command_line_and_a_python_parents_build_file(tmp_path, capsys):
    """`--set scenario.extends=...` said "unknown key" for a key valid in files: it now starts
    the scenario from that parent, as the file's own key does. A `kind = "python"` parent's
    `build` is its own neighbour, not the extending child's."""
    parent_dir, child_dir = tmp_path / "parent", tmp_path / "child"
    parent_dir.mkdir()
    child_dir.mkdir()
    (parent_dir / "tiny.py").write_text(TINY.with_suffix(".py").read_text())
    _toml(parent_dir, "base.toml", '[scenario]\nkind = "python"\nbuild = "tiny.py:build"\n'
          'name = "base"\n\n[simulation]\nsave_every = 0.05\n')
    child = _toml(child_dir, "child.toml", '[scenario]\nextends = "../parent/base"\nname = "child"\n')
    pr = load(child)
    assert pr.name == "child" and pr.source["build_file"] == str((parent_dir / "tiny.py").resolve())
    assert float(pr.options.save_every) == 0.05
    bare = _toml(child_dir, "bare.toml", '[scenario]\nname = "bare"\n\n[gains]\nalpha = 2.5\n')
    via_set = load(bare, [f"scenario.extends={parent_dir / 'base'}"])
    assert via_set.name == "bare" and via_set.gains.alpha == 2.5 and float(via_set.options.save_every) == 0.05
    assert main(["run", str(bare), "--set", f"scenario.extends={parent_dir / 'base'}", "--config-only"]) == 0
    assert 'name = "bare"' in capsys.readouterr().out
    assert main(["run", str(bare), "--set", "scenario.extends=no-such-parent", "--config-only"]) == 2
    _one_line(capsys, r"^error: scenario: no scenario named or at 'no-such-parent'")
