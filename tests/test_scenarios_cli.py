"""Scenario files, the loader's errors, the CLI, and fault reporting of simulate."""

import json
import pathlib
import subprocess
import sys

import jax
import numpy as np
import pytest
from conftest import fd_pseudo_jacobian, point_mass_problem

import jaxne
from jaxne.cli import main
from jaxne.errors import ValidationError
from jaxne.scenarios import load, loads

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def test_paper_scenario_has_every_printed_value():
    sc = load("usv-paper")
    raw = sc.raw
    assert sc.gains.to_dict() == {"alpha": 3.0, "beta": 13.0, "gamma": 3.0, "kappa": 19.0,
                                  "sigma": 1.0}  # sigma = 1: the printed (LagMulti)
    assert raw["red"]["intruder_weights"] == [0.01, 5.0, 1.0, 20.0]
    assert raw["blue"]["defender_weights"] == [2.0, 5.0, 10.0, 1.0, 3.0]
    assert raw["red"]["attack_angles_deg"] == [120.0, 60.0]
    assert raw["blue"]["attack_angles_deg"] == [225.0, 270.0, 315.0]
    assert raw["plant"]["mu"]["N_theta"] == -1.9 and raw["plant"]["mass"] == 23.8
    assert sc.x0[:6, 2].tolist() == [0.0] * 6 and np.allclose(sc.x0[6:, 2], np.pi)
    assert sc.game.n == 12 and sc.game.coalition_sizes == (6, 6)
    assert sc.global_graph.is_strongly_connected() and not sc.global_graph.is_weight_balanced()
    assert all(g.is_connected() for g in sc.coalition_graphs)
    cert = jaxne.certify(sc.game, sc.x0, exploitability=False)
    J = fd_pseudo_jacobian(sc.game, sc.x0)  # from cost values alone
    margin = np.linalg.eigvalsh(0.5 * (J + J.T)).min()
    assert np.isclose(cert.monotonicity_margin, margin, rtol=1e-6) and round(margin, 1) == -14.3  # NOTES 7
    assert all(m > 0 for m in jaxne.equilibrium.slater_margins(sc.game))


def test_monotone_scenario_certified():
    sc = load("usv-monotone")
    ne = jaxne.solve_ne(sc.game)
    assert ne.certificate.ok(1e-8, 1e-7)
    J = fd_pseudo_jacobian(sc.game, ne.x)
    margin, lip = np.linalg.eigvalsh(0.5 * (J + J.T)).min(), np.linalg.norm(J, 2)
    assert np.isclose(ne.certificate.monotonicity_margin, margin, rtol=1e-6)
    assert np.isclose(ne.certificate.lipschitz, lip, rtol=1e-6)
    assert (round(margin, 2), round(lip, 1)) == (0.95, 18.2)  # the values usv-monotone.toml quotes
    assert (ne.coupling_multipliers > 0).all()  # both supply lines active


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _variant(tmp_path, extra):
    return _write(tmp_path, f'[scenario]\nextends = "{pathlib.Path(jaxne.scenarios.__file__).parent / "usv-paper"}"\n' + extra)


@pytest.mark.parametrize("extra,field", [
    ("[gains]\nalpha = -1.0\n", "gains.alpha"),
    ("[gains]\nalfa = 3.0\n", "gains.alfa"),
    ("[red]\ndelta = [[0.0, 1.0]]\n", "red.delta"),
    ("[simulation]\nt1 = 0.0\n", "simulation.t1"),
    ("[simulation]\nsign = \"smooth\"\n", "simulation.sign"),
    ("[graphs]\nglobal = [[\"R1\", \"R9\"]]\n", "graphs.global"),
    ("[graphs]\nred = [[1, 2], [3, 4]]\n", "graphs.red.*not connected"),
    ("[graphs]\nglobal = [[\"R1\", \"R2\"]]\n", "graphs.global.*not strongly connected"),
    ("[blue]\nassignments = [1, 1, 7]\n", "blue.assignments"),
    ("[battlefield]\nx_min = 2000.0\n", "battlefield"),
    ("[plant]\nmodel = \"boat\"\n", "plant.model"),
    ("[disturbance]\nkind = \"wind\"\n", "disturbance.kind"),
    ("[simulation]\ndt = \"fast\"\n", "simulation.dt"),
])
def test_loader_errors_name_the_field(tmp_path, extra, field):
    path = _variant(tmp_path, extra)
    with pytest.raises(jaxne.JaxneError, match=field.replace("[", r"\[").replace("]", r"\]")):
        load(path)


def test_loader_rejects_malformed_toml_and_unknown_names(tmp_path):
    with pytest.raises(ValidationError, match="malformed TOML"):
        load(_write(tmp_path, "[scenario\nname = 1"))
    with pytest.raises(ValidationError, match="usv-monotone"):
        load("no-such-scenario")


def test_cli_run_writes_summary_trajectory_and_figures_and_replots_them(tmp_path):
    """jaxne run usv-monotone --set gains.alpha=2.5: summary.json with provenance, a
    trajectory.nc that xarray reads (its last state is the summary's), figures that jaxne plot
    re-draws from the saved files, and a GIF of at least 20 frames from jaxne animate."""
    import xarray as xr
    from PIL import Image

    rc = main(["run", "usv-monotone", "--t1", "2.0", "--out", str(tmp_path), "--quiet",
               "--set", "gains.alpha=2.5"])
    assert rc == 0
    out = tmp_path / "usv-monotone"  # OUT/NAME
    summary = json.loads((out / "summary.json").read_text())
    for key in ("final_relative_error", "time_to_1e-2", "time_to_1e-3", "certificate",
                "assumptions", "warnings", "gains", "simulation", "wall_time_s", "provenance"):
        assert key in summary
    assert summary["certificate"]["reference_ne"]["kkt_residual"] < 1e-8
    assert summary["simulation"]["cost_scale"] == 0.03
    assert summary["verdict"] == "converging"  # error 0.95 after 2 s, falling: not "settled"
    prov = summary["provenance"]
    assert prov["jaxne_version"] == jaxne.__version__ and prov["jax_version"] == jax.__version__
    assert "--set gains.alpha=2.5" in prov["command"] and prov["overrides"] == {"gains.alpha": 2.5}
    assert summary["gains"]["alpha"] == 2.5 and loads(prov["resolved_scenario"]).gains.alpha == 2.5
    assert {"oracle and assumption checks", "compilation", "simulation", "figures"} <= \
        set(prov["wall_time_s_per_phase"])
    with xr.open_dataset(out / "trajectory.nc") as ds:
        assert ds["x"].dims == ("time", "agent", "coord") and list(ds["coord"].values) == ["x", "y", "psi"]
        assert np.array_equal(ds["x"].isel(time=-1).values, np.asarray(summary["final_state"]))
        assert ds["x"].attrs["units"] and ds["u"].attrs["long_name"]
        assert list(ds["agent"].values) == list(load("usv-monotone").game.names) and ds["coalition"].values.max() == 1
        assert abs(float(ds["error"][-1]) - summary["final_relative_error"]) < 1e-12
    for f in summary["figures"]:
        assert (out / f).stat().st_size > 1000
    assert set(summary["figures"]) >= {"battlefield.png", "headings.png", "local_multipliers.png",
                                       "coupling_multipliers.png", "error.png"}
    assert not list(out.glob(".*tmp")) and not list(out.glob(".*.nc"))  # no temporaries left
    redrawn = tmp_path / "redrawn"
    assert main(["plot", str(out), "--out", str(redrawn)]) == 0
    assert sorted(p.name for p in redrawn.glob("*.png")) == sorted(summary["figures"])
    assert main(["animate", str(out), "--frames", "24", "--out", str(redrawn)]) == 0
    with Image.open(redrawn / "battlefield.gif") as gif:
        assert gif.n_frames >= 20
    assert main(["plot", str(tmp_path)]) == 2  # no saved run there: a one-line error


@pytest.mark.slow  # the paper's whole 200-s run (about 25 s)
def test_paper_run_of_200_s_is_judged_by_its_motion_as_the_readme_says(tmp_path):
    """docs/tutorials/paper-swarm.md, "What the printed example does": usv-paper's 200-s run has no NE, so its verdict
    comes from its motion: the intruders end on the box edges and corners, held there by their
    local multipliers, and keep moving ever more slowly (``converging``)."""
    from jaxne.run import run_scenario

    paper = jaxne.scenarios.load("usv-paper")
    summary = run_scenario(paper, out=tmp_path, progress=False)
    assert paper.t1 == 200.0 and summary["status"] == "ok" and summary["verdict"] == "converging"
    traj = jaxne.load_trajectory(tmp_path / "trajectory.nc")
    g = paper.game
    sc = g.stacked_constraints()
    x = np.asarray(traj.x[-1])
    slack = (sc.c - sc.A @ x.reshape(-1))[:sc.n_local].reshape(g.n, g.q).min(axis=1)
    omega = np.asarray(traj.local_multipliers[-1]).max(axis=1)
    on_box = np.flatnonzero(slack < 5.0)  # within 5 m of a box edge (primal-dual: not exactly on it)
    assert len(on_box) >= 4 and {g.names[a][:3] for a in on_box} >= {"red", "blu"}
    assert np.all(omega[on_box] > 10.0) and np.all(omega[slack > 100.0] < 5.0)  # held by omega
    speed = np.linalg.norm(np.asarray(traj.states.xdot)[:, :, :2], axis=-1).max(axis=1)
    tail = speed[int(0.8 * len(speed)):]
    assert 0 < tail[-1] < tail[0]  # still moving, ever more slowly


def test_cli_paper_reports_failed_assumption(tmp_path, capsys):
    rc = main(["run", "usv-paper", "--t1", "1.0", "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    tmp_path = tmp_path / "usv-paper"
    out = capsys.readouterr().out
    first = out.splitlines()[1]
    summary = json.loads((tmp_path / "summary.json").read_text())
    a1 = summary["assumptions"]["assumption_1_strong_monotonicity"]
    sc = load("usv-paper")
    J = fd_pseudo_jacobian(sc.game, sc.x0)
    margin = np.linalg.eigvalsh(0.5 * (J + J.T)).min()
    assert "Assumption 1 FAILS" in first and f"{margin:+.4g}" in first
    assert not a1["holds"] and np.isclose(a1["monotonicity_margin"], margin, rtol=1e-6)
    assert summary["certificate"]["reference_ne"] is None
    assert "not monotone" in summary["certificate"]["reference_ne_unavailable"]
    assert summary["final_relative_error"] is None and summary["time_to_1e-3"] is None


def test_cli_errors_are_one_line_without_traceback(tmp_path):
    bad = _variant(tmp_path, "[gains]\nkappa = 0.0\n")
    proc = subprocess.run([sys.executable, "-m", "jaxne.cli", "run", str(bad), "--out", str(tmp_path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("error: gains.kappa") and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "jaxne.cli", "run", "usv-paper", "--t1", "-1"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "--t1" in proc.stderr


def test_simulate_flags_non_finite_and_divergence():
    sc = load("usv-paper")
    hot = sc.replace(cost_scale=0.03)  # measured: non-finite at t ~ 0.32 s
    tr = hot.simulate(t1=2.0, progress=False,
                      options=jaxne.SimulationOptions(dt=1e-3, save_every=0.05, chunks=2))
    assert tr.status == "non-finite" and tr.t_fault is not None and tr.t_fault < 1.0
    assert len(tr.fault_agents) >= 1 and "non-finite" in tr.message
    assert np.all(np.isfinite(np.asarray(tr.x)))  # nothing after the fault is returned
    # what the docs quote (the fault table, docs/faults.md; the paper's swarm): the time (to the
    # save interval here, 0.05 s) and the agent
    import re

    docs = pathlib.Path(__file__).resolve().parents[1] / "docs"
    readme = (docs / "faults.md").read_text()
    t, *agents = re.search(r"at cost_scale 0\.03: t = ([0-9.]+) s, agents (\w+) and (\w+)", readme).groups()
    readme = (docs / "tutorials" / "paper-swarm.md").read_text()
    assert abs(tr.t_fault - float(t)) <= 0.05 and agents == [hot.game.names[a] for a in tr.fault_agents]
    assert f"0.03\nturns non-finite at t = {t} s" in readme or f"0.03 turns non-finite at t = {t} s" in readme


def test_simulate_detects_a_real_divergence_and_passes_a_healthy_run():
    """A concave game (every cost -||x_a||^2) drives the loop away exponentially: at the default
    divergence factor it is flagged when ||x|| passes 1e3 (||x0|| + 1), with the growth measured
    before; the same loop on the convex game (+||x_a||^2) is not flagged."""
    div = point_mass_problem(-1.0).simulate(progress=False)
    x = np.linalg.norm(np.asarray(div.x).reshape(len(div.ts), -1), axis=1)
    bound = 1e3 * (x[0] + 1)
    assert div.status == "diverged" and "exceeded" in div.message and x.max() <= bound
    rate = np.polyfit(div.ts[len(x) // 2:], np.log(x[len(x) // 2:]), 1)[0]
    assert rate > 0.1 and div.t_fault is not None and div.t_fault > div.ts[-1]
    assert np.log(bound / x[-1]) / rate < 2 * 0.5  # flagged within two save intervals of crossing
    ok = point_mass_problem(+1.0).simulate(progress=False, x_star=np.zeros((4, 1)))
    assert ok.status == "ok" and float(ok.error_to(np.zeros((4, 1)))[-1]) < 1e-3


def test_simulate_reports_max_steps():
    """An adaptive solve that runs out of steps says so (on the point masses: the status and
    message do not depend on the plant, and the small loop compiles in a fraction of the USVs')."""
    tr = point_mass_problem(+1.0).simulate(t1=5.0, progress=False, options=jaxne.SimulationOptions(
        solver="tsit5", dt=1e-3, save_every=1.0, chunks=1, max_steps=50))
    assert tr.status == "max_steps" and "max_steps" in tr.message


def test_bad_simulate_arguments():
    sc = load("usv-monotone")
    with pytest.raises(ValidationError, match="t1"):
        sc.simulate(t1=-1.0, progress=False)
    with pytest.raises(ValidationError, match="gains.beta"):
        jaxne.Gains(beta=0.0)
    with pytest.raises(ValidationError, match="x0"):
        jaxne.simulate(sc.game, sc.plants, sc.coalition_graphs, sc.global_graph, np.zeros((3, 3)), 1.0)
