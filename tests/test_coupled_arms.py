"""examples/coupled-arms.toml: the problem whose gains are far too small (docs/tuning/
coupled-arms.md) is what its docstring says: Theorem 1's bounds and constants as quoted, and
the TOML file builds the same problem as the Python function."""

import importlib.util
import pathlib
import re

import numpy as np

from jaxne.equilibrium import gain_bounds
from jaxne.scenarios import load

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def test_coupled_arms_is_the_documented_problem():
    spec = importlib.util.spec_from_file_location("coupled_arms", EXAMPLES / "coupled_arms.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    sc = load(EXAMPLES / "coupled-arms.toml")
    built = mod.build_problem()
    assert sc.name == built.name == "coupled-arms" and sc.game.n == 18
    assert np.array_equal(np.asarray(sc.game.pseudo_gradient_jacobian(np.zeros((18, 2)))),
                          np.asarray(built.game.pseudo_gradient_jacobian(np.zeros((18, 2)))))
    b = gain_bounds(sc.game, sc.coalition_graphs, sc.global_graph)
    c = b["constants"]
    assert round(c["hbar"], 1) == 3.0 and round(c["ell_F"], 1) == 12.3 and round(c["ell"], 1) == 34.6
    assert round(b["alpha"]) == 809 and f"{b['beta']:.2g}" == "3.2e+05" and f"{b['kappa']:.2g}" == "8.8e+04"
    doc = mod.__doc__
    for v in ("alpha > 809", "3.2e5", "8.8e4", "270x", "24,500x", "4,600x"):
        assert v in " ".join(doc.split()), v
    assert round(b["alpha"] / 3) == 270 and round(b["beta"] / 13, -2) == 24500
    assert round(b["kappa"] / 19, -2) == 4600
    assert re.search(r"alpha > 809, beta > 3.2e5, kappa > 8.8e4", (EXAMPLES / "coupled-arms.toml").read_text())
