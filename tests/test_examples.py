"""Every script in examples/ runs at tiny sizes (and the two small games reach their NE)."""

import importlib.util
import json
import pathlib

import numpy as np
import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", sorted(p.stem for p in EXAMPLES.glob("*.py")))
def test_examples_are_short_and_documented(name):
    text = (EXAMPLES / f"{name}.py").read_text()
    assert len(text.splitlines()) <= 80 and text.startswith('"""') and "Run:" in text


def _readme_number(pattern: str) -> float:
    """The number a sentence of the example scripts' table (docs/tutorials/index.md) quotes
    (``pattern`` has one group)."""
    import re

    text = (EXAMPLES.parent / "docs" / "tutorials" / "index.md").read_text()
    found = re.findall(pattern, text)
    assert len(found) == 1, (pattern, found)
    return float(found[0])


@pytest.mark.slow  # the README's own game snippet runs in test_docs; this checks the quoted number
def test_custom_game_reaches_the_certified_ne(tmp_path):
    err = _load("custom_game").main(tmp_path, 60.0)
    assert err[-1] < 1e-2 and (tmp_path / "error.png").exists()
    # the examples table (docs/tutorials/index.md) quotes this run's final error: to 5 % (two digits)
    quoted = _readme_number(r"relative error ([0-9.e-]+) after 60 s")
    assert abs(err[-1] - quoted) <= 0.05 * quoted, (err[-1], quoted)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["ne"]["certificate"]["kkt_residual"] <= 1e-8


def test_custom_plant_reaches_the_ne(tmp_path):
    err = _load("custom_plant").main(30.0, tmp_path)
    assert err[-1] < 1e-3 and (tmp_path / "error.png").exists()
    quoted = _readme_number(r"reach a random game's NE \(([0-9.e-]+) after 30 s\)")
    assert abs(err[-1] - quoted) <= 0.05 * quoted, (err[-1], quoted)


def test_usv_confrontation(tmp_path):
    """The example is what `jaxne run usv-monotone` computes: the same trajectory, approaching."""
    import jaxne

    traj, err = _load("usv_confrontation").main("usv-monotone", 2.0, tmp_path)
    sc = jaxne.scenarios.load("usv-monotone")
    ref = sc.simulate(t1=2.0, progress=False)
    assert traj.status == "ok" and np.array_equal(np.asarray(traj.x), np.asarray(ref.x))
    assert np.all(np.diff(err[len(err) // 2:]) < 0) and err[-1] < err[0]  # approaching the NE
    assert (tmp_path / "battlefield.png").exists() and (tmp_path / "error.png").exists()


TINY = str(pathlib.Path(__file__).with_name("data") / "tiny.toml")  # the examples take any scenario


@pytest.mark.slow  # Monte Carlo and its resume are tested in test_montecarlo.py
@pytest.mark.xdist_group("test_montecarlo")  # the same tiny batches as test_montecarlo.py
def test_monte_carlo(tmp_path):
    res = _load("monte_carlo").main(4, 2, 0.3, tmp_path, scenario=TINY)
    assert res.stats["samples"] == 4 and (tmp_path / "mc_fan_chart.png").exists()
    assert res.error.shape == (4, 4) and np.all(res.finite)


@pytest.mark.slow  # tuning is tested in test_tune.py; this runs the example
@pytest.mark.xdist_group("test_tune")  # the same held-out evaluation as test_tune.py
def test_tune_gains(tmp_path):
    # no training step: the example's scoring, files and figures (training: tests/test_tune.py)
    res = _load("tune_gains").main(0, 1, 0.2, tmp_path, custom_loss=True, scenario=TINY)
    assert set(res.evaluation) >= {"paper", "tuned"}
    saved = json.loads((tmp_path / "tuned_gains.json").read_text())
    assert set(saved["gains"]) == {"alpha", "beta", "gamma", "kappa", "sigma"}


def test_gallery_script(tmp_path):
    spec = importlib.util.spec_from_file_location("make_gallery", EXAMPLES.parent / "docs" / "make_gallery.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from jaxne.figures import _plots as plots

    try:
        summary = mod.main(tmp_path, t1=1.0)
    finally:
        plots.DPI = 110
    assert summary["status"] == "ok" and all((tmp_path / f).exists() for f in summary["figures"])


@pytest.mark.slow
def test_robustness_study_at_tiny_size(tmp_path):
    """examples/robustness.py end to end on 1 sample over 0.5 s: every sweep, the JSON, the
    figure and a table with one row per value."""
    mod = _load("robustness")
    data = mod.main(tmp_path, samples=1, t1=0.5)
    assert list(data["sweeps"]) == list(mod.STUDY) and (tmp_path / "robustness.png").exists()
    from jaxne.sweeps import sweep_table

    rows = sum(len(v[0]) for v in mod.STUDY.values())
    assert sweep_table(data).count("\n| `") == rows
