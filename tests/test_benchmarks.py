"""Smoke test: the benchmark entry point runs at tiny sizes and writes its results."""

import json

from benchmarks.__main__ import main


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
    sc = res["scaling"]
    assert sc["sizes"] == [12, 24] and all(r["status"] == "ok" for r in sc["rows"])
    assert sc["rows"][1]["estimator_numbers"] == 24 * 24 * 3 and sc["rows"][0]["flops_per_eval"] > 0
    assert 0 < sc["rows"][0]["fraction_of_peak"] < 1  # FLOP/s below the matmul peak
    assert {r["width"] for r in res["batch"]["sweep"]["rows"]} == {1, 8}
    assert res["profile"]["microseconds"]["whole vector field"] > 0  # never 0: see _in_loop
    assert res["trig"]["sin"]["max_abs_difference"] <= 2.0**-52 and res["trig"]["cos"]["speedup"] > 0
    assert res["trig"]["batch"] is None  # the trig A/B on a batch runs in full runs only
