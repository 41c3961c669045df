"""Faults and bad input, one test per row of the fault table (docs/faults.md, between its
``<!-- faults -->`` marks).

Rows already covered by a test elsewhere name it in the table; this file holds the rest, and
:func:`test_every_readme_row_names_an_existing_test` keeps the table honest.
"""

import json
import os
import pathlib
import re
import warnings

import cvxpy as cp
import jax.numpy as jnp
import numpy as np
import pytest

import jaxne
from jaxne.equilibrium import _qp as qp
from jaxne.errors import AccuracyWarning, SolverError, ValidationError
from jaxne.io import _files as files
from jaxne.plants import TwoLinkArm
from jaxne.random_games import random_quadratic_game
from jaxne.scenarios import load

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _box_game(lo, hi):
    B = np.array([[[1.0], [-1.0]]] * 2)
    return jaxne.CoalitionGame([[0, 1]], lambda x: jnp.sum(x**2, axis=1), B, np.array([[hi, -lo]] * 2))


def test_oracle_not_converging_is_reported():
    game = random_quadratic_game(1, 6, 2, 2, nonquadratic=0.5)
    with pytest.raises(SolverError, match=r"Josephy-Newton did not converge in 1 QPs.*max_iter"):
        jaxne.solve_ne(game, max_iter=1)


def test_clarabel_infeasible_is_reported():
    with pytest.raises(SolverError, match=r"clarabel reported 'infeasible'.*check_slater"):
        jaxne.solve_ne(_box_game(1.0, -1.0), check_slater=False)


def _no_active_set(monkeypatch):
    """Fault injection: the active-set method never settles, so every programme goes to clarabel."""
    monkeypatch.setattr(qp, "active_set_vi", lambda *a, **k: None)


def test_clarabel_iteration_limit_is_reported(monkeypatch):
    _no_active_set(monkeypatch)
    monkeypatch.setitem(qp.CLARABEL_SETTINGS, "max_iter", 1)
    with pytest.raises(SolverError, match=r"'user_limit'.*max_iter"):
        jaxne.solve_ne(random_quadratic_game(1, 9, 2, 3, p=2), check_slater=False)


def test_clarabel_inaccurate_warns_with_the_certificate(monkeypatch):
    real = cp.Problem.solve

    def inaccurate(self, *a, **kw):  # fault injection: clarabel's answer, labelled inaccurate
        out = real(self, *a, **kw)
        self._status = cp.OPTIMAL_INACCURATE
        return out

    monkeypatch.setattr(cp.Problem, "solve", inaccurate)
    _no_active_set(monkeypatch)
    with pytest.warns(AccuracyWarning, match=r"optimal_inaccurate.*relative KKT residual"):
        res = jaxne.solve_ne(random_quadratic_game(2, 6, 2, 2), check_slater=False)
    assert res.solver_status == "optimal_inaccurate" and res.certificate.kkt_residual <= 1e-8
    assert res.to_dict()["solver_status"] == "optimal_inaccurate"


def test_failing_certificate_is_refused():
    with pytest.raises(SolverError, match=r"fails its certificate.*relative KKT residual"):
        jaxne.solve_ne(random_quadratic_game(2, 6, 2, 2), kkt_tol=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean solve warns nothing
        assert jaxne.solve_ne(random_quadratic_game(2, 6, 2, 2)).solver_status == "optimal"


def test_inertia_not_positive_definite_at_x0():
    game = random_quadratic_game(0, 2, 2, 1, box=False, coupling=False)
    arm = TwoLinkArm(dict(p1=0.1, p2=0.05, p3=1.0, p4=1.0, p5=1.0))  # det E(q2 = 0) < 0
    g = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    gg = jaxne.Graph.from_edges(2, [(0, 1), (1, 0)], directed=True)
    with pytest.raises(ValidationError, match=r"plants: the inertia matrix E is not positive definite"
                                              r" at x0 for agents \[0, 1\]"):
        jaxne.simulate(game, arm, [g], gg, np.zeros((2, 2)), 1.0, progress=False)


def test_non_finite_or_misshapen_x0():
    sc = load("usv-monotone")
    args = (sc.game, sc.plants, sc.coalition_graphs, sc.global_graph)
    bad = np.array(sc.x0)
    bad[3, 1] = np.nan
    with pytest.raises(ValidationError, match="x0: non-finite"):
        jaxne.simulate(*args, bad, 1.0, progress=False)
    with pytest.raises(ValidationError, match=r"x0: expected shape \(n, r\) = \(12, 3\)"):
        jaxne.simulate(*args, np.zeros((12, 2)), 1.0, progress=False)


@pytest.mark.parametrize("field,value,match", [
    ("dt", 0.0, "options.dt: must be a finite positive number"),
    ("rtol", float("nan"), "options.rtol"),
    ("chunks", 0, "options.chunks: must be an integer between 1"),
    ("max_steps", 2.5, "options.max_steps"),
    ("solver", "rk4", "options.solver: unknown solver 'rk4'"),
])
def test_bad_simulation_options_named(field, value, match):
    with pytest.raises(ValidationError, match=re.escape(match)):
        jaxne.SimulationOptions(**{field: value})


def test_scenario_simulation_options_named():
    base = (ROOT / "jaxne" / "scenarios" / "usv-monotone.toml").read_text()
    for key, value, match in (("chunks", "0", "simulation.chunks"), ("max_steps", "-3", "simulation.max_steps"),
                              ("dt", "nan", "simulation.dt: must be finite")):
        text = re.sub(rf"^{key} = .*$", "", base, flags=re.M).replace(
            "[simulation]", f"[simulation]\n{key} = {value}", 1)
        with pytest.raises(ValidationError, match=re.escape(match)):
            jaxne.scenarios.loads(text)


def test_bad_gains_file_is_one_line(tmp_path, capsys):
    from jaxne.cli import main

    for doc, match in (({"gains": {"alpha": "fast", "beta": 1, "gamma": 1, "kappa": 1}}, "gains.alpha"),
                       ({"gains": {"alpha": 1}}, "--gains.*alpha, beta, gamma, kappa"),
                       ("not json", "--gains: cannot read")):
        path = tmp_path / "g.json"
        path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
        assert main(["run", "usv-monotone", "--t1", "0.1", "--gains", str(path),
                     "--out", str(tmp_path / "o"), "--quiet"]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and re.search(match, lines[0]), lines
        assert "Fix:" in lines[0] and "Traceback" not in lines[0]
    assert not (tmp_path / "o").exists()  # refused before anything ran


def test_interrupted_write_leaves_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "summary.json"
    files.atomic_write_json(path, {"complete": True})

    def killed(src, dst):  # the process dies between writing the data and the rename
        raise KeyboardInterrupt

    monkeypatch.setattr(files.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        files.atomic_write_json(path, {"complete": False, "big": list(range(10_000))})
    assert json.loads(path.read_text()) == {"complete": True}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temporary left behind
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's private 0600


def _table_rows():
    text = (ROOT / "docs" / "faults.md").read_text()
    start = text.index("<!-- faults -->")
    block = text[start:text.index("<!-- /faults -->", start)]
    return [line for line in block.splitlines() if line.startswith("| ") and "---" not in line][1:]


def test_every_readme_row_names_an_existing_test():
    rows = _table_rows()
    assert len(rows) >= 25
    for row in rows:
        refs = re.findall(r"`(tests/test_\w+\.py)::(\w+)`", row)
        assert refs, f"docs/faults.md row without a test: {row}"
        for file, name in refs:
            assert re.search(rf"^def {name}\(", (ROOT / file).read_text(), re.M), (file, name)


def test_bad_montecarlo_and_tune_arguments():
    from jaxne.montecarlo import montecarlo
    from jaxne.tune import tune

    sc = load("usv-monotone")
    for kw, match in ((dict(n_samples=0), "n_samples"), (dict(n_samples=2, chunk=0), "chunk"),
                      (dict(n_samples=2, t1=-1.0), "t1")):
        with pytest.raises(ValidationError, match=match):
            montecarlo(sc, key=0, progress=False, **kw)
    for kw, match in ((dict(steps=-1), "steps"), (dict(batch=0), "batch"), (dict(t1=0.0), "t1")):
        with pytest.raises(ValidationError, match=match):
            tune(sc, progress=False, **kw)


@pytest.mark.xdist_group("test_montecarlo")  # the tiny batch of test_montecarlo.py
def test_diverging_monte_carlo_sample_is_flagged():
    from jaxne.batch._draws import MCConfig
    from jaxne.montecarlo import montecarlo

    sc = load(pathlib.Path(__file__).with_name("data") / "tiny.toml")
    res = montecarlo(sc, 2, 0, chunk=2, t1=0.3, config=MCConfig(amplitude=1e200), progress=False)
    assert not res.finite.any() and res.stats["non_finite"] == 2
    assert res.stats["never_below_1e-3_share"] == 1.0


def test_cost_returning_nan_is_named_with_the_point():
    B = np.broadcast_to(np.array([[1.0], [-1.0]]), (2, 2, 1))
    game = jaxne.CoalitionGame([[0], [1]], lambda x: jnp.sqrt(x[:, 0] - 0.5) + x[:, 0] ** 2, B,
                               np.ones((2, 2)))
    with pytest.raises(ValidationError, match=r"cost: J returned nan \(agents \[0, 1\]\) at the "
                                              r"Josephy-Newton start .* = \[\[0.0\], \[0.0\]\]\. Fix: make J finite"):
        jaxne.solve_ne(game)
    with pytest.raises(ValidationError, match=r"cost: J returned nan .* at the certified point x"):
        jaxne.certify(game, np.zeros((2, 1)))
    log = jaxne.CoalitionGame([[0], [1]], lambda x: jnp.log(x[:, 0]) ** 2, B, np.ones((2, 2)))
    with pytest.raises(ValidationError, match=r"cost: J returned .* at x0 = \[\[-0.5\], \[0.5\]\]"):
        jaxne.solve_ne(log, x0=np.array([[-0.5], [0.5]]))


@pytest.mark.parametrize("case", ["linear", "one-sided", "exp", "chase"])
def test_unbounded_game_is_reported_as_having_no_ne(case):
    from jaxne.errors import NoEquilibriumError

    one = dict(local_A=np.ones((2, 1, 1)), local_b=np.ones((2, 1)))  # x <= 1 only
    game, match = {
        "linear": (jaxne.CoalitionGame([[0], [1]], lambda x: x[:, 0] + 0.0 * x[::-1, 0], action_dim=1),
                   r"decreases without limit along d = \[-1.0\]"),
        "one-sided": (jaxne.CoalitionGame([[0], [1]], lambda x: 2.0 * x[:, 0], **one),
                      r"decreases without limit along d = \[-1.0\].*found no KKT point"),
        "exp": (jaxne.CoalitionGame([[0], [1]], lambda x: jnp.exp(x[:, 0]), action_dim=1),
                r"keeps decreasing along d = \[-1.0\]"),
        "chase": (jaxne.CoalitionGame([[0], [1]], lambda x: jnp.stack(
            [(x[0, 0] - x[1, 0]) ** 2, (x[1, 0] - x[0, 0] - 1.0) ** 2]), action_dim=1),
            r"coalitions \[0, 1\] are unbounded and the best responses run off"),
    }[case]
    with pytest.raises(NoEquilibriumError, match=r"^game: no NE: the game is unbounded: .*" + match + ".*Fix: bound"):
        jaxne.solve_ne(game)
    if case == "linear":  # the certificate says why it has no exploitability
        cert = jaxne.certify(game, np.zeros((2, 1)))
        assert cert.exploitability is None and "its best response is unbounded" in cert.exploitability_reasons[0]


def test_infeasible_supply_lines_refused_before_simulating(tmp_path, capsys):
    from jaxne.cli import main
    from jaxne.errors import InfeasibleError
    from jaxne.run import analyse

    low = {"red.g_tilde": [-100.0] * 6}
    with pytest.raises(InfeasibleError, match=r"red.g_tilde: red's supply line keeps the swarm's mean x at "
                                              r"most x_line_red \+ mean\(g_tilde\) = -1000 \+ -100 = -1100, "
                                              r"left of the battlefield \(x_min = -1000\)"):
        load("usv-monotone", low)
    with pytest.raises(InfeasibleError, match=r"blue.g_tilde: .* = 1100, right of the battlefield"):
        load("usv-monotone", {"blue.g_tilde": [-100.0] * 6})
    assert main(["run", "usv-monotone", "--set", "red.g_tilde=[-100.0,-100.0,-100.0,-100.0,-100.0,-100.0]",
                 "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: red.g_tilde: ") and "Fix:" in err[0]
    # any problem (here one not from a scenario file): analyse refuses infeasible coupling rows by name
    sc = load("usv-monotone")
    g = np.asarray(sc.game.coupling_b).copy()
    g[:6] = -1100.0
    game = jaxne.CoalitionGame(sc.game.coalitions, sc.game.cost, sc.game.local_A, sc.game.local_b,
                               sc.game.coupling_A, g)
    with pytest.raises(InfeasibleError, match=r"coupling constraint .* cannot hold inside the local "
                                              r"constraints .* violates some row by"):
        analyse(sc.replace(game=game))
