"""Faults of the command line and of ``jaxne run``'s files (issue 17's second hardening round):
folder names, interrupted and failed writes, read-only folders, horizons, memory, flags."""

import json
import pathlib
import re
import socket
import time

import numpy as np
import pytest

import jaxne
from jaxne.cli import main
from jaxne.errors import ValidationError
from jaxne.scenarios import load

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"


def _one_line(capsys, match):
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and re.search(match, err) and "Traceback" not in err, err
    return err


def _named(tmp_path, name, file="named.toml"):
    path = tmp_path / file
    path.write_text(f'[scenario]\nkind = "python"\nbuild = "{TINY.with_suffix(".py")}:build"\n'
                    f"name = {json.dumps(name)}\n")
    return path


def test_scenario_names_must_be_safe_and_unique(tmp_path, capsys):
    """`name = "../x"`, an absolute name or a hidden one would write outside --out (or out of
    sight); two scenarios of one name would overwrite each other: each is refused before any
    work, nothing is written."""
    out = tmp_path / "out"
    for name in ("../x", str(tmp_path / "abs"), ".hidden", "a\nb"):
        assert main(["run", str(_named(tmp_path, name)), "--out", str(out), "--quiet"]) == 2
        _one_line(capsys, r"error: scenario.name of .*named.toml: .* Fix: give the scenario a plain name")
    assert main(["run", str(TINY), str(_named(tmp_path, "tiny")), "--out", str(out), "--quiet"]) == 2
    _one_line(capsys, r"scenario.name: .*tiny.toml and .*named.toml are both named 'tiny'")
    assert not out.exists() and not (tmp_path / "x").exists() and not (tmp_path / "abs").exists()


@pytest.mark.slow  # two interrupted runs in fresh processes
@pytest.mark.xdist_group("test_results")  # the tiny problem's programs, compiled there
def test_interrupted_or_failed_run_keeps_the_previous_folder_whole(tmp_path, capsys, monkeypatch):
    """Each run is written into a temporary folder and moved into place whole: Ctrl-C or a disk
    fault while the figures are drawn leaves the previous run's folder exactly as it was, with
    no temporary folder left behind, and a one-line message."""
    from jaxne.figures import _plots as plots

    out = tmp_path / "out"
    argv = ["run", str(TINY), "--t1", "0.2", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in (out / "tiny").iterdir()}
    real = plots.plot_all

    for fault, rc, match in ((KeyboardInterrupt(), 130, r"interrupted \(Ctrl-C\): tiny was stopped before "
                              r"its files were written; .*tiny is as it was before this run"),
                             (OSError(28, "No space left on device", "error.png"), 2,
                              r"error: error.png: No space left on device. Fix:")):
        def half_drawn(traj, game, folder, fault=fault, **kw):
            real(traj, game, folder, **kw)  # the new figures exist in the temporary folder ...
            raise fault  # ... when the run is stopped

        monkeypatch.setattr(plots, "plot_all", half_drawn)
        assert main(argv) == rc
        _one_line(capsys, match)
        assert {p.name: p.read_bytes() for p in (out / "tiny").iterdir()} == before
        assert [p.name for p in out.iterdir()] == ["tiny"]  # no .tiny.partial-* left


@pytest.mark.slow  # a 15-s run from 1e6 m away; the other run faults stay in the default suite
def test_failed_final_certificate_keeps_the_run(tmp_path):
    """A start 1e6 m away: the final state cannot be certified (clarabel: 'infeasible'); the
    run's files are still written, the failure is in summary.json and on the console."""
    from jaxne.run import run_scenario

    pr = load(TINY)
    far = pr.replace(x0=np.asarray(pr.x0) + 1e6)
    lines = []
    summary = run_scenario(far, t1=0.2, out=tmp_path / "far", progress=False, echo=lines.append)
    on_disk = json.loads((tmp_path / "far" / "summary.json").read_text())
    assert "clarabel reported 'infeasible'" in on_disk["certificate"]["final_state"]["failed"]
    assert any("no certificate of the final state" in w for w in summary["warnings"])
    assert any(line.startswith("  warning: no certificate of the final state") for line in lines)
    assert (tmp_path / "far" / "trajectory.nc").exists() and summary["figures"]


def test_unwritable_out_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """A read-only --out (here: every probe write fails, as on a read-only mount; root ignores
    permission bits) is refused by every verb before it loads or simulates anything."""
    from jaxne.io import _files as files

    ro = tmp_path / "ro"
    ro.mkdir()
    monkeypatch.setattr(files, "writable", lambda folder: pathlib.Path(folder) != ro)
    monkeypatch.setattr("jaxne.run.run_scenario", lambda *a, **k: pytest.fail("simulated"))
    monkeypatch.setattr("jaxne.equilibrium._oracle.solve_ne", lambda *a, **k: pytest.fail("solved"))
    for argv in (["run", str(TINY), "--out", str(ro)], ["run", str(TINY), "--out", str(ro / "new")],
                 ["montecarlo", str(TINY), "--samples", "2", "--out", str(ro)],
                 ["tune", str(TINY), "--out", str(ro / "t")]):
        assert main([*argv, "--quiet"]) == 2
        _one_line(capsys, r"error: --out: cannot (write to|create .* in) .*ro \(not writable\). Fix:")
    from jaxne.montecarlo import montecarlo

    with pytest.raises(ValidationError, match=r"out: cannot write to"):
        montecarlo(load(TINY), 2, 0, out=ro, progress=False)
    for argv in (["montecarlo", str(TINY), "--samples", "2", "--out", str(TINY)],
                 ["tune", str(TINY), "--out", str(TINY / "sub")]):
        assert main([*argv, "--quiet"]) == 2
        _one_line(capsys, r"--out: .*is a file")


def test_horizons_are_numbers_and_must_fit_in_memory(tmp_path):
    """t1 as a numpy integer or a 0-d array is accepted, True is not; a horizon or save interval
    whose saved points cannot fit in memory is refused up front with the estimate and the fix."""
    from jaxne._options import check_horizon
    from jaxne.montecarlo import montecarlo
    from jaxne.run import run_scenario

    assert check_horizon(np.int64(2)) == 2.0 and check_horizon(np.array(1.5)) == 1.5
    for bad in (True, np.bool_(True), "1", np.array([1.0, 2.0]), float("inf"), 0):
        with pytest.raises(ValidationError, match="t1: must be a finite positive number of seconds"):
            check_horizon(bad)
    pr = load(TINY)
    assert pr.replace(t1=np.int64(2)).t1 == 2
    with pytest.raises(ValidationError, match="problem.t1"):
        pr.replace(t1=True)
    with pytest.raises(ValidationError, match="t1: must be"):
        montecarlo(pr, 2, 0, t1=True, progress=False)
    with pytest.raises(ValidationError, match="t1: must be"):
        run_scenario(pr, t1=float("inf"), out=tmp_path / "inf", progress=False)
    assert not (tmp_path / "inf").exists()
    text = TINY.read_text()
    with pytest.raises(ValidationError, match=r"out: .*tiny.toml is a file"):
        run_scenario(pr, t1=0.1, out=TINY, progress=False)  # a file is never swapped for a folder
    assert TINY.read_text() == text
    big = r"t1 / save_every: a horizon of 1e\+12 s saved every 0.1 s .* needs about .* PiB of memory.*Fix: shorten t1"
    with pytest.raises(ValidationError, match=big):
        pr.simulate(t1=1e12, progress=False)
    with pytest.raises(ValidationError, match=big):
        run_scenario(pr, t1=1e12, out=tmp_path / "big", progress=False)
    # the fault table's example of this refusal (docs/faults.md), as quoted (the machine's own
    # memory elided there)
    import re

    readme = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "faults.md").read_text()
    quoted = re.search(r"`jaxne run usv-monotone --t1 1e12` says `(t1 / save_every: .*? more than 50% of "
                       r"this machine's) \.\.\. GiB", readme).group(1)
    mono = load("usv-monotone")
    with pytest.raises(ValidationError) as err:
        run_scenario(mono, t1=1e12, out=tmp_path / "big", progress=False)
    assert str(err.value).startswith(quoted), (quoted, str(err.value))
    with pytest.raises(ValidationError) as built:  # the same count once the loop is built
        mono.simulate(t1=1e12, progress=False)
    assert str(built.value) == str(err.value)
    tiny_steps = pr.replace(options=jaxne.SimulationOptions(save_every=1e-9))
    with pytest.raises(ValidationError, match=r"saved every 1e-09 s .*raise save_every"):
        tiny_steps.simulate(t1=60.0, progress=False)
    with pytest.raises(ValidationError, match=r"n_samples / t1: 1000000000000 samples .* needs about"):
        montecarlo(pr, 10**12, 0, t1=1.0, progress=False)


def test_stopped_solve_message_fits_the_solver():
    """max_steps is an adaptive solver's limit: its message names the scenario's and the API's
    field; a fixed-step solve never suggests switching to the fixed-step solver it is."""
    from jaxne._options import stopped_message

    adaptive = stopped_message(jaxne.SimulationOptions(solver="tsit5", max_steps=50), 0.0, 1.0)
    assert "max_steps = 50 exhausted" in adaptive and "[simulation] max_steps" in adaptive
    assert "SimulationOptions(max_steps=...)" in adaptive and "options.max_steps" not in adaptive
    fixed = stopped_message(jaxne.SimulationOptions(solver="heun"), 0.0, 1.0)
    assert "heun" in fixed and "use the fixed-step" not in fixed and "max_steps does not limit" in fixed


def test_unclear_messages_now_name_the_field(tmp_path, capsys):
    """--gains with an unknown or a missing key names it; a one-USV swarm says it needs two;
    --cpu-devices below 1, --process-id out of range and several processes without a
    coordinator are refused; --seed past 64 bits is one line."""
    for doc, match in (({"alpha": 1, "beta": 1, "gamma": 1, "kappa": 1, "kapa": 2}, r"--gains kapa: unknown gain"),
                       ({"alpha": 1, "beta": 1, "gamma": 1}, r"--gains kappa: missing in")):
        path = tmp_path / "g.json"
        path.write_text(json.dumps({"gains": doc}))
        assert main(["run", str(TINY), "--gains", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
        _one_line(capsys, match)
    with pytest.raises(ValidationError, match=r"red.initial_positions: the swarm has 1 USV; it needs at least 2"):
        load("usv-monotone", {"red.initial_positions": [[-500.0, -300.0]]})
    mc = ["montecarlo", str(TINY), "--samples", "2", "--out", str(tmp_path / "mc"), "--quiet"]
    for extra, match in ((["--cpu-devices", "0"], r"--cpu-devices: must be at least 1, got 0"),
                         (["--cpu-devices", "-2"], r"--cpu-devices: must be at least 1, got -2"),
                         (["--num-processes", "2", "--process-id", "1"], r"--num-processes: 2 processes need --coordinator"),
                         (["--num-processes", "2", "--process-id", "2", "--coordinator", "127.0.0.1:1"],
                          r"--process-id: must be between 0 and 1"),
                         (["--seed", str(2**63)], r"--seed: 9223372036854775808 does not fit in 64 bits"),
                         (["--coordinator", "nonsense", "--num-processes", "2", "--process-id", "1"],
                          r"--coordinator: expected HOST:PORT")):
        assert main(mc + extra) == 2
        _one_line(capsys, match)
    assert main(["tune", str(TINY), "--seed", str(2**63), "--out", str(tmp_path / "t"), "--quiet"]) == 2
    _one_line(capsys, r"--seed: .* does not fit in 64 bits")
    assert not (tmp_path / "mc").exists() and not (tmp_path / "t").exists()


def test_unreachable_coordinator_is_a_one_line_error_after_the_timeout(tmp_path, capsys):
    """Nothing listens at the coordinator's address: process 1 waits --coordinator-timeout
    seconds (in Python, so Ctrl-C works), then gives one line, never JAX's C++ abort."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free once closed: nobody listens there
    start = time.monotonic()
    rc = main(["montecarlo", str(TINY), "--samples", "2", "--out", str(tmp_path / "mc"), "--quiet",
               "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", "1",
               "--coordinator-timeout", "0.6"])
    assert rc == 2 and 0.5 <= time.monotonic() - start < 10
    _one_line(capsys, rf"--coordinator: no coordinator answered at 127.0.0.1:{port} within 0.6 s .*"
                      r"Fix: start process 0")
    # something else listens there (a web server, or a sandbox that accepts every connection):
    # before, JAX's initialize aborted the process in C++ after its timeout
    import threading

    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(8)
        port = srv.getsockname()[1]

        def answer():
            for _ in range(50):
                try:
                    conn, _ = srv.accept()
                except OSError:
                    return
                with conn:
                    conn.recv(64)
                    conn.sendall(b"HTTP/1.0 400 Bad Request\r\n\r\n")

        threading.Thread(target=answer, daemon=True).start()
        rc = main(["montecarlo", str(TINY), "--samples", "2", "--out", str(tmp_path / "mc2"), "--quiet",
                   "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", "1",
                   "--coordinator-timeout", "0.6"])
    assert rc == 2
    _one_line(capsys, r"--coordinator: no coordinator answered .* not a JAX coordinator .*Fix: start process 0")


def test_argparse_errors_are_one_line(capsys):
    for argv in (["run"], ["run", "x", "--t1", "abc"], ["frobnicate"], [], ["montecarlo", "x"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        _one_line(capsys, r"^error: jaxne.*: .*\. Fix: see `jaxne.* --help`\.$")
