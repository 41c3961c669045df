"""Claims that do not mislead on a user problem (issue 32): a gain set that diverges because the
fixed step is too long for it is said to, the assumption lines carry the certificate's
exact/local qualifier, and a problem with no printed set-up is not told it departs from one."""

import pathlib
import types

from jaxne.equilibrium import _theory as theory
from jaxne.run import _assumption_lines, analyse
from jaxne.scenarios import load
from jaxne.tune._table import _gains_table, stiffness_note

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "data" / "tiny.toml"


def test_theorem_1_gains_that_diverge_on_the_step_say_the_step_is_the_cause():
    pr = load(ROOT / "examples" / "sparse-arms.toml")
    bounds = theory.gain_bounds(pr.game, pr.coalition_graphs, pr.global_graph)
    gains, _ = theory.sufficient_gains(bounds, pr.gains)
    note = stiffness_note(gains, pr)
    assert note and "The step is the cause, not the gains" in note and "dt = 0.001" in note
    assert "--set simulation.dt=" in note
    assert stiffness_note(pr.gains, pr) is None  # the paper's gains fit the step
    res = types.SimpleNamespace(
        settings={"peak_limit_default": True}, peak_limit=1.0, gains=pr.gains,
        evaluation={"paper": {"heldout_loss": 1.0, "time_to_1e-3": None, "peak_control": 1.0},
                    "theory": {"finite": False}, "tuned": {"heldout_loss": 0.5}})
    rows = _gains_table(res, types.SimpleNamespace(problem=pr, theory_gains=gains))
    assert any(r.startswith("| theory | diverged (step too long) |") for r in rows), rows
    assert any(r.startswith("theory gains diverged: ") for r in rows)
    assert not any("| paper | diverged" in r for r in rows)


def _assumptions(exact: bool) -> dict:
    return {"assumption_1_strong_monotonicity": {"holds": True, "monotonicity_margin": 0.95,
                                                 "coalition_convexity": [1.0], "exact": exact},
            "assumption_2_lipschitz": {"holds": True, "lipschitz": 18.2, "exact": exact},
            "assumption_3_slater": {"holds": True, "margins": [1.0]}}


def test_the_assumption_lines_carry_the_certificates_qualifier():
    bounds = {"alpha": 1.0, "beta": 1.0, "kappa": 1.0, "reasons": {}}
    gains = types.SimpleNamespace(to_dict=lambda: {"alpha": 3.0, "beta": 13.0, "kappa": 19.0, "gamma": 3.0})
    local = _assumption_lines(_assumptions(False), bounds, gains)
    assert local[0].startswith("Assumption 1 holds locally: ") and "a local estimate" in local[0]
    assert local[1].startswith("Assumption 2 holds: Lipschitz estimate (local)")
    exact = _assumption_lines(_assumptions(True), bounds, gains)
    assert exact[0].startswith("Assumption 1 holds: ") and "(exact: the game is quadratic" in exact[0]
    assert exact[1].startswith("Assumption 2 holds: Lipschitz constant")


def test_no_printed_set_up_warning_on_a_problem_that_has_none():
    tiny = load(TINY)  # a python kind with eta0 = "x0": no paper set-up to differ from
    assert tiny.loop.changed_from_printed()
    assert not [w for w in analyse(tiny).warnings if "printed set-up" in w]
