"""Every public module, function, class and method of jaxne has a docstring."""

import importlib
import inspect
import pkgutil

import jaxne


def _public():
    for info in pkgutil.walk_packages(jaxne.__path__, "jaxne."):
        mod = importlib.import_module(info.name)
        yield info.name, mod
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if inspect.isfunction(obj) or inspect.isclass(obj):
                yield f"{info.name}.{name}", obj
                if inspect.isclass(obj):
                    for k, v in vars(obj).items():
                        if not k.startswith("_") and (inspect.isfunction(v) or isinstance(v, property)):
                            yield f"{info.name}.{name}.{k}", getattr(obj, k) if inspect.isfunction(v) else v


def _docs(*pages: str) -> str:
    """The text of these docs pages (paths under docs/), one after the other: where the README's
    quoted numbers and tables live now."""
    import pathlib

    docs = pathlib.Path(__file__).resolve().parents[1] / "docs"
    return "\n".join((docs / p).read_text() for p in pages)


def test_every_public_object_has_a_docstring():
    missing = [name for name, obj in _public() if not (inspect.getdoc(obj) or "").strip()]
    assert not missing, missing


def test_readme_game_snippets_run():
    """The README's Python code of "Your own game, in a few lines" (the game, the loop on two-link
    arms, the gradient through a rollout), run as written: the loop reaches the NE and the
    gradient is finite."""
    import pathlib
    import re

    import numpy as np

    text = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = text[text.index("## Your own game, in a few lines"):text.index("## What it does")]
    code = "\n".join(re.findall(r"```python\n(.*?)```", section, re.S))
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    traj, ne, grad = scope["traj"], scope["ne"], np.asarray(scope["grad"])
    assert ne.certificate.ok(1e-8, 1e-7)
    assert traj.status == "ok" and float(traj.error_to(ne.x)[-1]) < 1e-2
    assert grad.shape == (4,) and np.all(np.isfinite(grad)) and np.abs(grad).max() > 0


def test_readme_quotes_the_scenarios_computed_margins():
    """The Assumption 1 margins and the Lipschitz constant the docs quote (getting started, the
    fault table, the paper's swarm) are what jaxne.certify computes for the shipped scenarios,
    to the digits quoted."""
    import re

    import jaxne

    text = _docs("getting-started.md", "faults.md", "tutorials/paper-swarm.md")
    paper = jaxne.scenarios.load("usv-paper")
    cert = jaxne.certify(paper.game, paper.x0, exploitability=False)
    assert f"margin lambda_min(sym dF/dx) = {cert.monotonicity_margin:.3g};" in text
    assert f"margin {cert.monotonicity_margin:.3g}`" in text
    mono = jaxne.scenarios.load("usv-monotone")
    ne = jaxne.solve_ne(mono.game)
    cert = jaxne.certify(mono.game, ne.x, exploitability=False)
    m = re.search(r"margin \+([0-9.]+), Lipschitz ([0-9.]+)\.", text)
    assert m and m.group(1) == f"{cert.monotonicity_margin:.3g}" and m.group(2) == f"{cert.lipschitz:.4g}"
    # the digraph numbers of Fig. 2(c), from Theorem 1's bound computation
    reason = jaxne.gain_bounds(mono.game, mono.coalition_graphs, mono.global_graph)["reasons"]["kappa"]
    lam, eig = (float(v) for v in re.findall(r"= (-[0-9.]+)", reason)[:2])  # same digraph as usv-paper
    assert f"`lambda_min(Xi (L + L^T) Xi^T) = {lam:.2g}`" in text and f"`-Xi L Xi^T` = {eig:.2g})" in text
    # usv-paper's own-action convexity, and Theorem 1's bounds for usv-monotone, to the digits quoted
    conv = jaxne.certify(paper.game, paper.x0, exploitability=False).coalition_convexity
    assert "own-action convexity per coalition: " + ", ".join(f"{v:.4g}" for v in conv) + ")" in text
    bounds = jaxne.gain_bounds(mono.game, mono.coalition_graphs, mono.global_graph)
    m = re.search(r"alpha > ([0-9.e]+) and beta > ([0-9.e]+) with the Lipschitz\s+constant that covers "
                  r"the tracker inputs \(l = ([0-9.]+)\), or alpha > ([0-9.]+) and beta > ([0-9.]+) with\s+"
                  r"`l = l_F = ([0-9.]+)`", text)
    want = (bounds["alpha"], bounds["beta"], bounds["constants"]["ell"], bounds["with_ell_F"]["alpha"],
            bounds["with_ell_F"]["beta"], bounds["constants"]["ell_F"])
    assert m, "Theorem 1's bounds for usv-monotone are not quoted in the expected form"
    for quoted, value in zip(m.groups(), want):
        digits = len(quoted.split("e")[0].replace(".", "").lstrip("0"))
        assert float(quoted) == float(f"{value:.{digits}g}"), (quoted, value)


def test_readme_gallery_numbers_are_the_gallery_runs():
    """The usv-monotone timings the README and the docs pages quote (getting started, the
    paper's swarm) are written by docs/make_gallery.py --readme from the gallery's summary.json,
    not typed: they agree with that file, on every page that holds the marks."""
    import importlib.util
    import json
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("make_gallery", root / "docs" / "make_gallery.py")
    gallery = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gallery)
    summary = json.loads((root / "docs" / "gallery" / "summary.json").read_text())
    pages = gallery.pages()
    assert [p.relative_to(root).as_posix() for p in pages] == [
        "README.md", "docs/getting-started.md", "docs/tutorials/paper-swarm.md"]
    for page in pages:
        text = page.read_text()
        assert text.count(f"{gallery.START}{gallery.sentence(summary)}{gallery.END}") == text.count(gallery.START) == 1, page
    others = [p for p in [root / "README.md", *sorted((root / "docs").rglob("*.md"))] if p not in pages]
    assert not [p for p in others if gallery.START in p.read_text()]
    text = _docs("getting-started.md")  # the gallery's caption
    assert summary["verdict"] == "settled at the NE" and summary["time_to_1e-3"] < summary["simulated_time_s"]
    # the intruders' supply-line positions in the gallery caption: the first agent of each
    # swarm (red1, blue1, intruders) at the gallery run's reference NE
    ne = summary["reference_ne"]
    assert f"(red at x = {ne[0][0]:.0f} m, blue at x = {ne[6][0]:.0f} m)" in text


def test_readme_measured_remarks_match_their_sources():
    """The measured remarks of "In discrete time, even in the ideal loop" (docs/explanation/
    limits.md) agree with what they quote: the gallery run's d_hat growth rate, the default
    arm's smallest inertia, the paper disturbance's bound."""
    import json
    import pathlib
    import re

    import numpy as np

    from jaxne.disturbances import paper_disturbance
    from jaxne.plants import TwoLinkArm

    root = pathlib.Path(__file__).resolve().parents[1]
    text = _docs("explanation/limits.md")
    summary = json.loads((root / "docs" / "gallery" / "summary.json").read_text())
    rate = float(re.search(r"d_hat keeps growing \(([0-9.e-]+) per second", " ".join(summary["warnings"])).group(1))
    quoted = float(re.search(r"creeps up by about ([0-9.]+) per second", text).group(1))
    assert f"{rate:.1g}" == f"{quoted:g}"
    arm = TwoLinkArm()
    lam = min(float(np.linalg.eigvalsh(np.asarray(arm.inertia(np.array([0.0, q]), arm.mu))).min())
              for q in np.linspace(0, 2 * np.pi, 721))
    quoted = float(re.search(r"smallest inertia ([0-9.]+) kg m\^2", text).group(1))
    assert f"{lam:.2g}" == f"{quoted:g}", lam
    bound = float(np.linalg.norm(np.asarray(paper_disturbance(12).bound()), axis=-1).max())
    quoted = float(re.search(r"exceeds its bound\**\s*\(([0-9.]+) for the paper's\)", text).group(1))
    assert f"{bound:.2g}" == f"{quoted:g}", bound


def test_readme_tuning_tables_are_the_saved_runs():
    """The tuning tables that come from saved runs (docs/tuning/*, results.json tune_vs_grid),
    on docs/explanation/tuning.md, are what docs/make_tuning.py writes from those files: not
    typed."""
    import importlib.util
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("make_tuning", root / "docs" / "make_tuning.py")
    mk = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mk)
    text = _docs("explanation/tuning.md")
    for name in ("tuning-arms", "tuning-grid", "tuning-sensitivity"):
        block = text.split(f"<!-- {name} -->", 1)[1].split(f"<!-- /{name} -->", 1)[0]
        assert block.strip() == mk.BLOCKS[name]().strip(), name
    text = _docs("tuning/coupled-arms.md")  # issue 31's page: every table from its saved runs
    for name, make in mk.COUPLED_BLOCKS.items():
        block = text.split(f"<!-- {name} -->", 1)[1].split(f"<!-- /{name} -->", 1)[0]
        assert block.strip() == make().strip(), name


def test_readme_robustness_and_sweep_tables_are_the_saved_runs():
    """The robustness table (docs/explanation/limits.md) and the batched-sweep table
    (docs/benchmarks.md) are what examples/robustness.py and benchmarks/realism_sweep.py write
    from their saved results: not typed."""
    import json
    import pathlib

    from benchmarks.realism_sweep import readme_block
    from jaxne.sweeps import sweep_table

    root = pathlib.Path(__file__).resolve().parents[1]
    block = lambda text, name: text.split(f"<!-- {name} -->", 1)[1].split(f"<!-- /{name} -->", 1)[0]  # noqa: E731
    data = json.loads((root / "docs" / "robustness" / "robustness.json").read_text())
    assert block(_docs("explanation/limits.md"), "robustness").strip() == sweep_table(data).strip()
    entry = json.loads((root / "benchmarks" / "results.json").read_text())["realism_sweep"]
    assert block(_docs("benchmarks.md"), "realism-sweep").strip() == readme_block(entry).strip()


def test_readme_gpu_block_is_the_saved_run_or_says_none_was_measured():
    """The GPU paragraph (docs/benchmarks.md) is what benchmarks/gpu.py writes from
    results.json: the measured table when a GPU run is saved, else the sentence that no GPU
    figure exists."""
    import json
    import pathlib

    from benchmarks.gpu import readme_block

    root = pathlib.Path(__file__).resolve().parents[1]
    text = _docs("benchmarks.md")
    block = text.split("<!-- gpu -->", 1)[1].split("<!-- /gpu -->", 1)[0]
    results = json.loads((root / "benchmarks" / "results.json").read_text())
    assert block.strip() == readme_block(results).strip()
    assert ("No GPU has been measured yet" in block) == ("gpu" not in results)


def test_readme_oracle_table_is_the_saved_run():
    """The oracle-against-NashOpt table and its goal line (docs/benchmarks.md) are what
    benchmarks/oracle.py writes from results.json's ``oracle`` entry (no number typed by
    hand)."""
    import json
    import pathlib

    from benchmarks.oracle import table

    root = pathlib.Path(__file__).resolve().parents[1]
    text = _docs("benchmarks.md")
    block = text.split("<!-- oracle -->", 1)[1].split("<!-- /oracle -->", 1)[0]
    results = json.loads((root / "benchmarks" / "results.json").read_text())
    assert block.strip() == table(results["oracle"]).strip()


def test_every_jaxne_name_the_readme_quotes_resolves_after_a_plain_import():
    """`jaxne.montecarlo.montecarlo`, `jaxne.tune.tune`, `jaxne.sweeps.sweep`, ...: every dotted
    name the README and the docs pages quote is reachable from ``import jaxne`` alone (a fresh
    process, where no test has imported the submodules). A name the docs quote inside a private
    module (``jaxne.io._lock.TIMEOUT_S``: the implementation a how-to points at) exists in that
    module; the README quotes public names only."""
    import pathlib
    import re
    import subprocess
    import sys

    root = pathlib.Path(__file__).resolve().parents[1]
    quoted = lambda text: set(re.findall(r"`(jaxne(?:\.[A-Za-z_][A-Za-z0-9_]*)+)", text))  # noqa: E731
    readme = quoted((root / "README.md").read_text())
    docs = quoted("\n".join(p.read_text() for p in sorted((root / "docs").rglob("*.md"))))
    private = {n for n in docs - readme if any(part.startswith("_") for part in n.split(".")[1:])}
    names = sorted((readme | docs) - private)
    assert len(names) >= 20 and "jaxne.montecarlo.montecarlo" in names
    code = ("import functools, importlib, sys, jaxne\nbad = []\nfor n in sys.argv[1:]:\n"
            "    private = n.startswith('+')\n    n = n.lstrip('+')\n    try:\n"
            "        if private:\n            parts, obj = n.split('.'), jaxne\n"
            "            for i in range(1, len(parts)):\n"
            "                try:\n                    obj = getattr(obj, parts[i])\n"
            "                except AttributeError:\n"
            "                    obj = importlib.import_module('.'.join(parts[:i + 1]))\n"
            "        else:\n            functools.reduce(getattr, n.split('.')[1:], jaxne)\n"
            "    except (AttributeError, ImportError, ValueError) as e:\n        bad.append(f'{n}: {e}')\nprint(bad)\n")
    names += sorted("+" + n for n in private)
    out = subprocess.run([sys.executable, "-c", code, *names], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]", out.stdout


def test_readme_fault_table_states_the_fuzz_tests_case_counts():
    """The fault table's (docs/faults.md) "(250 hypothesis cases; 2,500 under ...)" is the
    loader fuzz test's own setting (``examples(full)``, a tenth of ``full`` by default:
    tests/conftest.py), and the realism tutorial's dt of the sampled-every-step check is that
    test's."""
    import pathlib
    import re

    root = pathlib.Path(__file__).resolve().parents[1]
    src = (root / "tests" / "test_fuzz_loader.py").read_text()
    full = int(re.search(r"max_examples=examples\((\d+)\)[^\n]*\n(?:@[^\n]*\n)*"
                         r"def test_edited_scenarios_raise_only_jaxne_errors", src).group(1))
    quoted = f"({max(5, full // 10)} hypothesis cases; {full:,} under `HYPOTHESIS_PROFILE=explore`)"
    assert quoted in _docs("faults.md"), quoted
    # and the step of the slow sampled-every-step check, which Realism's guarantees quote
    src = (root / "tests" / "test_realism.py").read_text()
    body = src[src.index("def test_usv_monotone_sampled_every_step_is_within_1e3"):]
    dt = re.search(r'"simulation\.dt": ([0-9.e-]+)', body).group(1)
    assert f"sampled every step of `simulation.dt = {dt}`" in _docs("tutorials/realism.md"), dt


def test_the_monte_carlo_tutorials_table_of_draws_is_what_the_plants_give():
    """docs/tutorials/monte-carlo.md's table of draws sized to the plant: each row's
    ``lambda_max(E(x0))``, amplitudes, spread and the share of inertia its corners keep are what
    the draws' sizing computes for the USV, the default two-link arm and the gantry carriage."""
    import pathlib
    import re

    from jaxne.batch._draws import plant_draws
    from jaxne.scenarios import load

    root = pathlib.Path(__file__).resolve().parents[1]
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:5]]
            for line in _docs("tutorials/monte-carlo.md").splitlines() if line.startswith("  | ")}
    plants = {"USV (Table I, any heading)": load("usv-monotone"),
              "two-link arm (default, `q = 0`)": load(root / "examples" / "custom_game.toml"),
              "2.5 kg carriage (`examples/gantry.py`)": load(root / "examples" / "gantry.toml")}
    assert set(plants) <= set(rows), rows
    for name, problem in plants.items():
        d = plant_draws(problem)
        scale, amplitudes, spread = rows[name]
        digits = len(scale.split()[0].replace(".", "").lstrip("0"))
        assert float(scale.split()[0]) == float(f"{d['inertia_scale']:.{digits}g}"), (name, d["inertia_scale"])
        quoted = [float(v) for v in re.findall(r"[0-9.]+", amplitudes.split(" N")[0])]
        assert quoted == [d["amplitude"], d["square_amplitude"], d["noise_amplitude"]], name
        s, keep = re.match(r"([0-9.]+) \((?:corners keep )?([0-9]+) %", spread).groups()
        assert float(s) == d["mu_spread"] and int(keep) == round(100 * d["corners_keep"]), (name, d)
