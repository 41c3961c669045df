"""A Problem any verb accepts: the python scenario kind, overrides, and the CLI verbs on a user's game."""

import json
import pathlib

import numpy as np
import pytest

import jaxne
from jaxne.batch._draws import nominal_mu, sample_batch
from jaxne.cli import main
from jaxne.dynamics import GAIN_NAMES
from jaxne.errors import ValidationError

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"
CUSTOM = EXAMPLES / "custom_game.toml"


def test_python_kind_builds_the_users_problem_with_the_files_overrides(tmp_path):
    pr = jaxne.scenarios.load(CUSTOM)
    assert isinstance(pr, jaxne.Problem) and pr.name == "custom-game" and pr.game.n == 5
    assert pr.loop.mu_hat0 == "plant" and pr.options.solver == "heun" and pr.t1 == 60.0
    assert pr.source["build"] == "custom_game.py:build_problem" and len(pr.source["build_sha256"]) == 64
    text = CUSTOM.read_text().replace("alpha = 3.0", "alpha = 2.5").replace("dt = 1e-3", "dt = 5e-4")
    (tmp_path / "custom_game.py").write_text((EXAMPLES / "custom_game.py").read_text())
    edited = tmp_path / "edited.toml"
    edited.write_text(text + 'sign = "tanh"\n')
    pr2 = jaxne.scenarios.load(edited)
    assert float(pr2.gains.alpha) == 2.5 and float(pr2.gains.beta) == 13.0
    assert pr2.options.dt == 5e-4 and pr2.loop.sign == "tanh" and pr2.options.solver == "tsit5"
    assert pr2.loop.mu_hat0 == "plant"  # not in the file: the Problem's own value


@pytest.mark.parametrize("build, match", [
    ("missing.py:build", "no file"), ("custom_game.py:nothing", "no function 'nothing'"),
    ("custom_game.py:build_game", "not a jaxne.Problem"), ("custom_game", "FILE.py:FUNCTION"),
    ("custom_game.py:cost", r"raised TypeError")])
def test_python_kind_errors_name_the_build(tmp_path, build, match):
    (tmp_path / "custom_game.py").write_text((EXAMPLES / "custom_game.py").read_text())
    f = tmp_path / "s.toml"
    f.write_text(f'[scenario]\nkind = "python"\nbuild = "{build}"\n')
    with pytest.raises(ValidationError, match="scenario.build") as exc:
        jaxne.scenarios.load(f)
    assert exc.match(match) and "Fix:" in str(exc.value)


def test_unknown_keys_of_a_python_scenario_are_refused(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(CUSTOM.read_text().replace("[simulation]", "[simulation]\ndtt = 1.0"))
    (tmp_path / "custom_game.py").write_text((EXAMPLES / "custom_game.py").read_text())
    with pytest.raises(ValidationError, match="simulation.dtt: unknown key"):
        jaxne.scenarios.load(f)
    f.write_text(CUSTOM.read_text() + "\n[battlefield]\nx_min = 0.0\n")
    with pytest.raises(ValidationError, match="battlefield: unknown key"):
        jaxne.scenarios.load(f)


def test_monte_carlo_samples_every_agents_parameters_of_a_user_plant():
    pr = jaxne.scenarios.load(CUSTOM)
    mu = nominal_mu(pr)
    assert sorted(mu) == ["p1", "p2", "p3", "p4", "p5"] and all(v.shape == (5,) for v in mu.values())
    dists, mus = sample_batch(pr, jaxne.montecarlo.jax.random.PRNGKey(0), range(3), 2.0,
                              jaxne.montecarlo.MCConfig(mu_spread=0.2))
    rel = np.asarray(mus["p1"]) / np.asarray(mu["p1"])[None] - 1
    assert rel.shape == (3, 5) and np.abs(rel).max() <= 0.2 and np.std(rel) > 0.01


def test_every_verb_runs_on_a_user_problem(tmp_path):
    """jaxne run, montecarlo and tune on examples/custom_game.toml at tiny sizes."""
    run = tmp_path / "run"
    assert main(["run", str(CUSTOM), "--t1", "1", "--out", str(run), "--quiet"]) == 0
    summary = json.loads((run / "custom-game" / "summary.json").read_text())
    assert summary["scenario"] == "custom-game" and summary["status"] == "ok"
    # not the USV battlefield: the plane plot is configurations.png (issue 32; jaxne animate's name)
    assert summary["final_relative_error"] < 1.0 and "configurations.png" in summary["figures"]
    # d_hat stays at rounding level here (no disturbance): not reported as growing
    assert not [w for w in summary["warnings"] if "d_hat keeps growing" in w], summary["warnings"]
    mc = tmp_path / "mc"
    assert main(["montecarlo", str(CUSTOM), "--samples", "2", "--chunk", "2", "--t1", "0.3",
                 "--out", str(mc), "--quiet", "--set", "gains.alpha=3.5"]) == 0
    mc_summary = json.loads((mc / "montecarlo_summary.json").read_text())
    stats, prov = mc_summary["stats"], mc_summary["provenance"]
    assert stats["samples"] == 2 and stats["non_finite"] == 0
    # the provenance docs/reference/results.md promises, for every verb
    assert prov["overrides"] == {"gains.alpha": 3.5} and mc_summary["gains"]["alpha"] == 3.5
    assert prov["start_time"] <= prov["end_time"] and "samples" in prov["wall_time_s_per_phase"]
    tu = tmp_path / "tune"
    # two held-out samples at t1 = 0.3: the Monte Carlo batch above, compiled once for both
    # the verb without a training step (training on a user problem: tests/test_tune.py, whose
    # tiny problem is a python-kind scenario too)
    assert main(["tune", str(CUSTOM), "--steps", "0", "--batch", "1", "--t1", "0.3", "--heldout", "2",
                 "--out", str(tu), "--quiet"]) == 0
    doc = json.loads((tu / "tuned_gains.json").read_text())
    assert doc["scenario"] == "custom-game" and set(doc["gains"]) == set(GAIN_NAMES)
    prov = doc["provenance"]
    assert prov["start_time"] <= prov["end_time"] and "tuning" in prov["wall_time_s_per_phase"]
    for k in ("paper", "theory", "tuned"):
        assert doc["evaluation"][k]["heldout_loss"] is not None and doc["evaluation"][k]["peak_control"] > 0
    assert (tu / "tune_loss.png").exists() and (tu / "tune_gains.png").exists()
    again = tmp_path / "again"  # the tuned gains file drives a run
    assert main(["run", str(CUSTOM), "--t1", "1", "--out", str(again), "--quiet",
                 "--gains", str(tu / "tuned_gains.json")]) == 0
    used = json.loads((again / "custom-game" / "summary.json").read_text())["gains"]
    assert {k: used[k] for k in GAIN_NAMES} == doc["gains"]
    bad = tmp_path / "bad.json"
    bad.write_text('{"gains": {"alpha": 1}}')
    assert main(["run", str(CUSTOM), "--t1", "1", "--gains", str(bad), "--quiet"]) == 2


def test_problem_checks_its_fields():
    pr = jaxne.scenarios.load(CUSTOM)
    with pytest.raises(ValidationError, match="problem.t1"):
        pr.replace(t1=-1.0)
    with pytest.raises(ValidationError, match="x0"):
        pr.replace(x0=np.zeros((4, 2)))
    with pytest.raises(ValidationError, match="problem.loop"):
        pr.replace(loop={"sign": "exact"})
    with pytest.raises(jaxne.errors.GraphError):
        pr.replace(coalition_graphs=pr.coalition_graphs[:1])
    assert pr.replace(sign="tanh").loop.sign == "tanh"
