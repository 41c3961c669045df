"""The documentation site: it builds strictly, it documents every public name, its generated
pages agree with the code, and every tutorial runs top to bottom.

- ``mkdocs build --strict`` into a temporary folder (skipped, with the reason, when the
  ``docs`` extra is not installed: ``pip install -e '.[docs]'``);
- every name of the public list (``tests/test_layout.py::public_api``) has its reference
  entry, checked on the generated pages without mkdocs, and on the built HTML when it builds;
- the TOML schema page lists every key the loader reads (``docs/gen_reference.py`` raises when
  they disagree) and the CLI page every verb and flag;
- each tutorial and how-to page's ```` ```python ```` blocks run in order in one namespace, in
  a fresh working directory (a ```` ```py ```` block is shown and not run). The page that
  needs no simulation runs in the default suite; the others compile closed loops and are
  ``slow``;
- the docs pages that hold a block (``<!-- MARK -->``) hold the same text as every other page
  (and the README) with that block;
- ``jaxne VERB --help``'s examples name scenarios a wheel user has;
- README.md: short, its Quick start CI's, its links resolve, a BibTeX entry for the paper and
  one for the software (its Python example runs in tests/test_docs.py).
"""

from __future__ import annotations

import importlib.util
import os
import pathlib
import re
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _gen():
    spec = importlib.util.spec_from_file_location("gen_reference", DOCS / "gen_reference.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("gen_reference", mod)
    spec.loader.exec_module(mod)
    return mod


gen = _gen()


# ----------------------------------------------------------------------------- running pages

FENCE = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```[ \t]*$", re.S | re.M)
TITLE = re.compile(r'title="([^"]+)"')


def page_code(path: pathlib.Path) -> tuple[str, dict[str, str]]:
    """The page's ```` ```python ```` blocks as one program, each line at its line number in
    the page (a traceback names the page's own lines), and the files its blocks with a
    ``title="FILE"`` show (written, not run)."""
    text = path.read_text()
    lines, files = [""] * (text.count("\n") + 1), {}
    for m in FENCE.finditer(text):
        lang, info, body = m.groups()
        title = TITLE.search(info)
        if title:
            files[title.group(1)] = body
        elif lang == "python":
            first = text.count("\n", 0, m.start(3))
            for i, line in enumerate(body.splitlines()):
                lines[first + i] = line
    return "\n".join(lines), files


def run_page(path: pathlib.Path, where: pathlib.Path) -> dict:
    """Write the page's files into ``where``, run its code there (the working directory, on
    ``sys.path`` as in an interactive session) and return its namespace."""
    code, files = page_code(path)
    assert code.strip(), f"{path.relative_to(ROOT)} has no ```python block"
    for name, body in files.items():
        (where / name).parent.mkdir(parents=True, exist_ok=True)
        (where / name).write_text(body)
    old, modules = os.getcwd(), set(sys.modules)
    os.chdir(where)
    sys.path.insert(0, str(where))
    scope = {"__name__": "__main__", "__file__": str(path)}
    try:
        exec(compile(code, str(path), "exec"), scope)
    finally:
        os.chdir(old)
        sys.path.remove(str(where))
        for name in set(sys.modules) - modules:  # the page's own modules (my_game, ...)
            if str(where) in str(getattr(sys.modules[name], "__file__", "") or ""):
                del sys.modules[name]
        import matplotlib.pyplot as plt

        plt.close("all")
    return scope


FAST = {"tutorials/your-game.md"}  # the default suite's tutorial: no closed loop compiled
PAGES = sorted(str(p.relative_to(DOCS)) for d in ("tutorials", "how-to") for p in (DOCS / d).glob("*.md")
               if page_code(p)[0].strip())


#: The result files a page writes, checked against their fields in reference/results.md.
WRITES = {"tutorials/paper-swarm.md": {"summary.json": "results/usv-monotone/summary.json"},
          "tutorials/monte-carlo.md": {"montecarlo_summary.json": "results/mc/montecarlo_summary.json"},
          "tutorials/tuning.md": {"tuned_gains.json": "results/tune/tuned_gains.json"}}


def documented_fields(name: str) -> set[str]:
    """The fields reference/results.md's table under ``### `NAME``` lists."""
    text = (DOCS / "reference" / "results.md").read_text()
    section = text.split(f"### `{name}`", 1)[1].split("\n#", 1)[0]
    rows = [line.split("|")[1] for line in section.splitlines() if line.startswith("| `")]
    return {f for row in rows for f in re.findall(r"`([^`]+)`", row)}


@pytest.mark.parametrize("page", [pytest.param(p, marks=() if p in FAST else pytest.mark.slow) for p in PAGES])
def test_page_runs_top_to_bottom(page, tmp_path):
    """The page's code runs as written; the result files it writes have the fields
    reference/results.md lists, and trajectory.nc the variables it lists."""
    import json

    run_page(DOCS / page, tmp_path)
    for name, path in WRITES.get(page, {}).items():
        assert set(json.loads((tmp_path / path).read_text())) == documented_fields(name), name
    if page == "tutorials/paper-swarm.md":
        import xarray as xr

        with xr.open_dataset(tmp_path / "results/usv-monotone/trajectory.nc") as ds:
            assert {"x", "u", "error"} <= set(ds.data_vars) <= set(gen.trajectory_variables())


def test_the_tutorials_are_executable_pages():
    """Every tutorial but the index has code the tests run, and the default suite runs one."""
    tutorials = {str(p.relative_to(DOCS)) for p in (DOCS / "tutorials").glob("*.md") if p.name != "index.md"}
    assert tutorials <= set(PAGES), tutorials - set(PAGES)
    assert FAST <= set(PAGES)


# ----------------------------------------------------------------------------- the site


def _mkdocs():
    """mkdocs with the site's plugins, or the reason to skip."""
    missing = [m for m in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python")
               if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f"the docs extra is not installed ({', '.join(missing)} missing): "
                    "pip install -e '.[docs]' to build the site")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site built strictly (what ``mkdocs build --strict`` does, in this process: the
    modules it documents are already imported), and its folder."""
    _mkdocs()
    from mkdocs.commands.build import build
    from mkdocs.config import load_config

    out = tmp_path_factory.mktemp("site")
    config = load_config(str(ROOT / "mkdocs.yml"), site_dir=str(out), strict=True)
    config.plugins.on_startup(command="build", dirty=False)
    try:
        build(config)  # raises mkdocs.exceptions.Abort on any warning (strict: true)
    finally:
        config.plugins.on_shutdown()
    return out


def test_the_site_builds_strictly_with_every_public_name(site):
    """Every page of the nav is built, and every public name has its anchor in the built
    reference (an mkdocstrings entry where the object is defined, a link elsewhere)."""
    api = gen.public_api()
    missing = []
    for mod, names in api.items():
        html = (site / "reference" / "api" / mod / "index.html").read_text()
        missing += [f"{mod}.{a}" for a in names if f'id="{gen.reference_id(mod, a)}"' not in html]
    assert missing == []
    for page in ("tutorials/your-game", "reference/toml", "reference/cli", "benchmarks", "faults"):
        assert (site / page / "index.html").is_file(), page


def test_every_public_name_has_a_reference_entry():
    """Without mkdocs: the generated API pages hold an entry for every name of the public list
    that tests/test_layout.py walks, and nothing else."""
    sys.path.insert(0, str(ROOT / "tests"))
    try:
        from test_layout import public_api
    finally:
        sys.path.remove(str(ROOT / "tests"))
    assert {m: set(n) for m, n in gen.public_api().items()} == {m: set(n) for m, n in public_api().items()}
    assert reference_gaps(gen.api_pages(), public_api()) == []


def reference_gaps(pages: dict[str, str], api) -> list[str]:
    """The public names with no entry on their module's generated page."""
    gaps = []
    for mod, names in api.items():
        text = pages.get(f"reference/api/{mod}.md", "")
        entries = set(re.findall(r"^::: ([\w.]+)$", text, re.M)) | set(re.findall(r"\{#([\w.]+)\}", text))
        gaps += [f"{mod}.{a}" for a in names if gen.reference_id(mod, a) not in entries]
    return gaps


def test_a_missing_reference_entry_is_caught():
    """The check above fails when a name loses its entry (here: jaxne.solve_ne's alias and
    jaxne.equilibrium.solve_ne's mkdocstrings block are removed from the pages)."""
    api = gen.public_api()
    pages = gen.api_pages(api)
    pages["reference/api/jaxne.md"] = pages["reference/api/jaxne.md"].replace("{#jaxne.solve_ne}", "")
    eq = "reference/api/jaxne.equilibrium.md"
    pages[eq] = pages[eq].replace("::: jaxne.equilibrium.solve_ne\n", "")
    assert reference_gaps(pages, api) == ["jaxne.solve_ne", "jaxne.equilibrium.solve_ne"]


def test_the_toml_schema_page_lists_every_key_the_loader_reads():
    """docs/gen_reference.py reads the keys from the loader's code; the page raises when one is
    undescribed. Spot checks that it found keys read each way (a literal key, a loop over a
    constant tuple or dict, a helper given the key, a raw read)."""
    page = gen.toml_page()
    for table, key in [("simulation", "dt"), ("gains", "sigma"), ("simulation", "cost_scale"),
                       ("actuators", "limit"), ("graphs", "global"), ("plant.mu", "N_theta"),
                       ("battlefield", "y_max"), ("scenario", "extends")]:
        heading = next(h for h in re.findall(r"^### .*$", page, re.M) if f"`[{table}]`" in h)
        section = page.split(heading + "\n", 1)[1].split("\n### ", 1)[0]
        assert f"| `{key}` |" in section, (table, key)
    reads = {f"{r.table}.{r.key}" for r in gen.schema_reads()}
    assert reads <= set(gen.SCHEMA) | {k for k in reads if k.split(".")[0] in ("blue", "montecarlo")}


def test_an_undescribed_toml_key_is_caught(monkeypatch):
    monkeypatch.delitem(gen.SCHEMA, "simulation.dt")
    with pytest.raises(ValueError, match=r"simulation\.dt \(jaxne/scenarios/settings\.py:\d+\)"):
        gen.toml_page()


def test_the_cli_page_shows_every_verb_and_flag():
    page = gen.cli_page()
    verbs = gen.cli_verbs()
    assert {"run", "montecarlo", "tune", "plot", "animate"} <= set(verbs)
    for v in verbs:
        assert f"## `jaxne {v}`" in page
    assert "--samples" in page and "--peak-limit" in page and "--frames" in page


def test_the_trajectory_variables_are_documented():
    """reference/results.md lists every variable jaxne/_trajectory.py writes, with its
    dimensions (the page's block between <!-- trajectory-variables --> is generated)."""
    text = (DOCS / "reference" / "results.md").read_text()
    assert gen.blocks(text)["trajectory-variables"] == "\n" + gen.trajectory_block()


def test_the_examples_the_cli_help_names_exist_for_a_wheel_user(tmp_path, monkeypatch):
    """Each scenario the verbs' --help examples name resolves from a folder outside the
    repository, as for a user who pip-installed the wheel (the package's own files only)."""
    monkeypatch.chdir(tmp_path)
    import jaxne.errors
    import jaxne.scenarios

    missing, named = [], 0
    for verb, lines in gen.cli_examples().items():
        for argv in lines:
            if verb in ("run", "montecarlo", "tune") and argv and argv[0] == verb:
                name, named = argv[1], named + 1
                try:
                    jaxne.scenarios.load(name)
                except jaxne.errors.JaxneError as exc:
                    missing.append(f"jaxne {verb} {name}: {str(exc)[:80]}")
    assert missing == [] and named >= 5


# ----------------------------------------------------------------------------- shared blocks


def test_docs_blocks_are_the_readmes_while_it_has_them():
    """A docs page holding a README block (between the same marks, or the fault table under
    <!-- faults -->) holds the README's text; run `python docs/gen_reference.py --sync` after
    a README block changes."""
    readme = gen.readme_blocks()
    differ = []
    for page in gen.doc_pages():
        for mark, content in gen.blocks(page.read_text()).items():
            if mark in readme and readme[mark] != content:
                differ.append(f"{page.relative_to(ROOT)}: <!-- {mark} -->")
    assert differ == [], "run python docs/gen_reference.py --sync"


def test_pages_that_share_a_block_hold_the_same_text():
    """A block on several pages (``gallery-numbers`` on the README and two docs pages) is the
    same on each: the scripts write every page that holds the marks."""
    seen: dict[str, dict[str, str]] = {}
    for page in [ROOT / "README.md", *gen.doc_pages()]:
        for mark, content in gen.blocks(page.read_text()).items():
            seen.setdefault(mark, {})[str(page.relative_to(ROOT))] = content
    differ = {mark: sorted(pages) for mark, pages in seen.items() if len(set(pages.values())) > 1}
    assert differ == {}
    assert len(seen["gallery-numbers"]) == 3


# ----------------------------------------------------------------------------- README.md

README = ROOT / "README.md"
#: The README's two Quick start commands (CI's .ci/run runs the second).
QUICK_START = ["pip install -e . && jaxne run usv-paper usv-monotone --out results",
               "pip install -e '.[test]' && python -m pytest"]


def _bash_blocks(text: str) -> list[str]:
    return re.findall(r"```bash\n(.*?)\n```", text, re.S)


def test_the_readme_is_short_with_ci_s_quick_start_and_links_that_resolve():
    """README.md: at most 200 lines; its two Quick start commands are the first release's and
    the second is what CI runs (.ci/run); every relative link names a file of the repository;
    a BibTeX entry for the paper and one for the software; nothing about the tests' budget."""
    text = README.read_text()
    assert len(text.splitlines()) <= 200
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    commands = _bash_blocks(text.split("## Quick start", 1)[1])[:2]
    assert commands == QUICK_START
    assert commands[1] == ci
    assert "CI" not in text and "2 cores" not in text
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    broken = [link for link in links if "://" not in link and not (ROOT / link).exists()]
    assert len(links) > 20 and broken == []
    assert "docs/tutorials/your-game.md" in links
    assert re.search(r"@unpublished\{", text) and re.search(r"@software\{", text)
