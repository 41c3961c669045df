"""The benchmark suite: its helpers on small inputs (default), and the whole entry point at
``--quick`` sizes (slow: ``python -m pytest -m slow tests/test_benchmarks.py``)."""

import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.__main__ import main, results_table, update_readme
from benchmarks.rollout import scan_heun
from benchmarks.scaling import slope
from benchmarks.timing import in_loop, timed

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"


def test_timing_helpers_and_the_readme_writer(tmp_path):
    assert timed(lambda: None) >= 0.0
    assert in_loop(lambda v: jnp.sin(v) * 2.0, jnp.ones(64), iterations=50, repeats=1) > 0.0  # never 0
    assert np.isclose(slope([1, 2, 4, 8], [3, 12, 48, 192]), 2.0)
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- results.md -->\nold\n<!-- /results.md -->\nrest\n")
    update_readme(readme, "| a | b |")
    assert readme.read_text() == "intro\n<!-- results.md -->\n| a | b |\n<!-- /results.md -->\nrest\n"


def test_readme_table_is_the_one_written_from_results_json():
    """The benchmark table (docs/benchmarks.md) is ``results_table`` of the shipped results.json
    (written by ``python -m benchmarks --readme``, never by hand)."""
    root = pathlib.Path(__file__).resolve().parents[1]
    table = results_table(json.loads((root / "benchmarks" / "results.json").read_text()))
    text = (root / "docs" / "benchmarks.md").read_text()
    start, end = "<!-- results.md -->\n", "<!-- /results.md -->"
    assert text[text.index(start) + len(start):text.index(end)] == table + "\n"


@pytest.mark.slow  # the benchmark's baseline, not the product: run with the benchmarks
def test_hand_written_heun_loop_is_the_same_solution_as_simulate():
    """The comparator of benchmarks.rollout computes what simulate computes (to rounding), so
    its per-step ratio compares like with like."""
    import jaxne

    pr = jaxne.scenarios.load(TINY)
    loop, y0 = pr.build()
    k = int(round(pr.options.save_every / pr.options.dt))
    ys = jax.jit(lambda y: scan_heun(loop, y, pr.gains, pr.options.dt, k, 5))(y0)
    traj = pr.simulate(t1=5 * pr.options.save_every, progress=False)
    assert np.abs(np.asarray(traj.x[1:]) - np.asarray(ys.x)).max() <= 1e-12 * (1 + np.abs(ys.x).max())


@pytest.mark.slow
def test_benchmarks_quick(tmp_path):
    out = tmp_path / "results.json"
    main(["--quick", "--out", str(out)])
    res = json.loads(out.read_text())
    assert res["quick"] is True
    assert res["batch"]["per_sample_ratio_8"] > 0
    assert res["batch"]["max_abs_difference"] <= 1e-8  # batch vs single: reduction order only
    assert (tmp_path / "results.md").exists() and (tmp_path / "scaling.png").exists()
    u = res["usv12"]
    assert u["speedup_vs_scipy"] > 0 and u["speedup_fixed_step"] > 0 and u["compile_s"] >= 0
    assert u["final_state_max_rel_difference"] < 1e-4  # same equations, same tolerances
    s = u["to_1e-3"]
    assert u["wall_to_1e-3_ratio_vs_scan"] > 0 and u["speedup_per_heun_step"] > 0
    assert abs(s["error_ratio_at_t_full"] - 1) < 1e-2 and s["steps_to_1e-3"] < s["steps_to_1e-3_scan"]
    assert u["full_horizon"]["adaptive"]["final_state_max_rel_difference"] < 1e-4
    assert res["rollout"]["max_abs_difference_m"] < 1e-9 and res["rollout"]["per_step_ratio_vs_scan"] > 0
    sc = res["scaling"]
    assert sc["sizes"] == [12, 24] and all(r["status"] == "ok" for r in sc["rows"])
    assert sc["rows"][1]["estimator_numbers"] == 24 * 24 * 3 and sc["rows"][0]["flops_per_eval"] > 0
    assert 0 < sc["rows"][0]["fraction_of_peak"] < 1  # FLOP/s below the matmul peak
    assert {r["width"] for r in res["batch"]["sweep"]["rows"]} == {1, 8}
    assert res["profile"]["microseconds"]["whole vector field"] > 0
    assert res["trig"]["sin"]["max_abs_difference"] <= 2.0**-52 and res["trig"]["cos"]["speedup"] > 0
    assert res["trig"]["batch"] is None  # the trig A/B on a batch runs in full runs only
