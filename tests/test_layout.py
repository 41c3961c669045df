"""The layout rules (docs/architecture.md): one floor per layer, each importing only downward, no
circles, nothing importing a verb; one diffeqsolve call site; the plotting backend chosen by the
CLI only; a public API (``__all__`` of jaxne and its public subpackages) in which every name has
a docstring and outside which examples, benchmarks and docs import nothing."""

import ast
import importlib
import inspect
import pathlib
import types

import jaxne

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = sorted((ROOT / "jaxne").rglob("*.py"))
SOURCES = sorted(p for d in ("jaxne", "benchmarks", "examples", "tests", "docs")
                 for p in (ROOT / d).rglob("*.py"))

#: The floors, bottom first: a module may import its own floor's modules and those below.
FLOORS = [
    ("base", ["errors", "_memo", "_memory", "_progress", "_version", "_distributed", "runtime",
              "trig", "metrics", "io"]),
    ("game", ["_game", "_graphs", "_quadratic", "_polynomial", "disturbances"]),
    ("plants", ["plants"]),
    ("dynamics", ["dynamics"]),
    ("equilibrium", ["equilibrium", "random_games"]),
    ("options", ["_options", "_integrate"]),
    ("trajectory", ["_trajectory"]),
    ("simulate", ["_simulate"]),
    ("problem", ["_problem"]),
    ("scenarios", ["scenarios"]),
    ("batch", ["batch"]),
    ("figures", ["figures"]),
    ("verbs", ["run", "montecarlo", "sweeps", "tune"]),
    ("cli", ["cli", "__main__"]),
]
VERBS = ("run", "montecarlo", "sweeps", "tune")


def _module(path: pathlib.Path) -> tuple[str, bool]:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    package = parts[-1] == "__init__"
    return ".".join(parts[:-1] if package else parts), package


MODULES = {_module(p)[0]: p for p in PACKAGE}


def _imports(path: pathlib.Path) -> set[str]:
    """The jaxne modules ``path`` imports (at any depth: lazy imports count)."""
    name, package = _module(path)
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if package else name.split(".")[:-1]
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                full = f"{target}.{a.name}"
                out.add(full if full in MODULES else target)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return {m for m in out if m in MODULES and m != name}


GRAPH = {m: _imports(p) for m, p in MODULES.items()}


def _floor(module: str) -> int:
    top = module.split(".")[1]
    for i, (_, members) in enumerate(FLOORS):
        if top in members:
            return i
    raise AssertionError(f"{module} is on no floor: add it to FLOORS and docs/architecture.md")


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (a module list), or None."""
    state, stack = {}, []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        state[m] = 2
        stack.pop()
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def layout_violations(graph: dict[str, set[str]]) -> list[str]:
    """Every import that breaks a rule: upward across floors, into a verb from outside it,
    into the ``jaxne`` root from inside, or closing a circle."""
    bad = []
    for m, targets in sorted(graph.items()):
        if m == "jaxne":
            continue  # the public face re-exports from every floor
        for t in sorted(targets):
            if t == "jaxne":
                bad.append(f"{m} imports the package root (import the module it needs)")
                continue
            if _floor(t) > _floor(m):
                bad.append(f"{m} ({FLOORS[_floor(m)][0]}) imports {t} ({FLOORS[_floor(t)][0]}) above it")
            verb = t.split(".")[1]
            if verb in VERBS and m.split(".")[1] != verb and _floor(m) != len(FLOORS) - 1:
                bad.append(f"{m} imports the verb {t}")
    inner = {m: {t for t in ts if t != "jaxne"} for m, ts in graph.items() if m != "jaxne"}
    if (circle := _cycle(inner)):
        bad.append("circle: " + " -> ".join(circle))
    return bad


def test_floors_import_only_downward_with_no_circle_and_no_verb():
    assert layout_violations(GRAPH) == []


def test_the_layout_check_can_fail():
    """Each rule of :func:`layout_violations` catches its own break."""
    up = {**GRAPH, "jaxne._game": GRAPH["jaxne._game"] | {"jaxne._problem"}}
    assert any("above it" in v for v in layout_violations(up))
    verb = {**GRAPH, "jaxne.sweeps": GRAPH["jaxne.sweeps"] | {"jaxne.montecarlo"}}
    assert any("imports the verb jaxne.montecarlo" in v for v in layout_violations(verb))
    circle = {**GRAPH, "jaxne._options": GRAPH["jaxne._options"] | {"jaxne._integrate"}}
    assert any(v.startswith("circle: ") for v in layout_violations(circle))
    root = {**GRAPH, "jaxne.io._provenance": GRAPH["jaxne.io._provenance"] | {"jaxne"}}
    assert any("package root" in v for v in layout_violations(root))


# ----------------------------------------------------------------------------- public API
def public_api() -> dict[str, dict[str, object]]:
    """``{module: {name: object}}`` for jaxne and every public subpackage it lists."""
    api, todo = {}, ["jaxne"]
    while todo:
        name = todo.pop()
        mod = importlib.import_module(name)
        api[name] = {}
        for attr in mod.__all__:
            obj = getattr(mod, attr)
            if isinstance(obj, types.ModuleType):
                if obj.__name__ not in api and obj.__name__ not in todo:
                    todo.append(obj.__name__)
            else:
                api[name][attr] = obj
    return api


API = public_api()


def _distinct(api) -> dict[int, str]:
    seen = {}
    for mod, names in api.items():
        for attr, obj in names.items():
            seen.setdefault(id(obj), f"{mod}.{attr}")
    return seen


def test_public_list_is_short_and_documented():
    names = _distinct(API)
    assert len(names) <= 87, sorted(names.values())  # 305 before the layout of issue 28, 94 before round 3b
    undocumented = []
    for mod, members in API.items():
        assert importlib.import_module(mod).__doc__, f"{mod} has no docstring"
        for attr, obj in members.items():
            doc = inspect.getdoc(obj) if not isinstance(obj, (str, int, float, tuple, dict)) else None
            if isinstance(obj, (str, int, float, tuple, dict)):  # constants: a #: comment is their doc
                continue
            if not doc or (isinstance(obj, type) and doc == inspect.getdoc(obj.__mro__[1])):
                undocumented.append(f"{mod}.{attr}")
    assert undocumented == []


def test_private_modules_are_named_so():
    """In the package root and the new floors' folders, a module is public (listed), a verb or
    the CLI, or named with a leading underscore. (The equation rooms of ``dynamics/``, the plants
    and the scenario readers keep names that say what they do, as the model ``controller.py``
    does; they are not listed, so not public.)"""
    public = set(API) | {f"jaxne.{v}" for v in VERBS} | {"jaxne.cli", "jaxne.__main__"}
    named_rooms = ("jaxne.dynamics.", "jaxne.plants.", "jaxne.scenarios.")
    loose = [m for m in MODULES if m not in public and not m.startswith(named_rooms)
             and not m.split(".")[-1].startswith("_")]
    assert loose == []


def _public_reference(module: str, name: str | None) -> bool:
    if module not in API:
        return False
    return name is None or name in API[module] or f"{module}.{name}" in API


def outside_the_public_list(path: pathlib.Path) -> list[str]:
    """The jaxne names ``path`` reaches that no ``__all__`` lists."""
    bad = []
    tree = ast.parse(path.read_text())
    path = path.relative_to(ROOT) if path.is_relative_to(ROOT) else pathlib.Path(path.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").startswith("jaxne"):
            for a in node.names:
                if not _public_reference(node.module, a.name):
                    bad.append(f"{path}:{node.lineno} {node.module}.{a.name}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("jaxne") and a.name not in API:
                    bad.append(f"{path}:{node.lineno} {a.name}")
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Load):
            chain, n = [], node
            while isinstance(n, ast.Attribute):
                chain.append(n.attr)
                n = n.value
            if isinstance(n, ast.Name) and n.id == "jaxne":
                chain = ["jaxne", *reversed(chain)]
                mod, k = "jaxne", 1
                while k < len(chain) and f"{mod}.{chain[k]}" in API:
                    mod, k = f"{mod}.{chain[k]}", k + 1
                if k < len(chain) and chain[k] not in API[mod] and not chain[k].startswith("__"):
                    bad.append(f"{path}:{node.lineno} {'.'.join(chain[:k + 1])}")
    return sorted(set(bad))


#: Scripts that measure or set jaxne's internals on purpose, each with what it reaches for.
INSTRUMENTS = {
    "benchmarks/oracle.py": "times the oracle's private phases (solve, certificate, memo)",
    "benchmarks/trig.py": "swaps jaxne.trig for jnp.sin/cos inside the plant module to A/B it",
    "docs/make_gallery.py": "sets the figures' private DPI until figures take a dpi (issue 32)",
    "benchmarks/profile_field.py": "profiles each equation block of dynamics/ on its own",
    "benchmarks/realism_sweep.py": "measures what batching only the swept half (swept_stack) saves",
}


def test_examples_benchmarks_and_docs_use_only_the_public_list():
    users = [p for d in ("examples", "benchmarks", "docs") for p in (ROOT / d).rglob("*.py")
             if str(p.relative_to(ROOT)) not in INSTRUMENTS]
    bad = [b for p in users for b in outside_the_public_list(p)]
    assert bad == []
    assert all(outside_the_public_list(ROOT / p) for p in INSTRUMENTS)  # no stale exemption


def test_the_public_list_check_can_fail(tmp_path):
    path = tmp_path / "x.py"
    path.write_text("import jaxne\nfrom jaxne._simulate import simulate_loop\n"
                    "from jaxne.montecarlo import montecarlo\njaxne.batch._draws\n")
    bad = outside_the_public_list(path)
    assert [b.split(" ")[1] for b in bad] == ["jaxne._simulate.simulate_loop", "jaxne.batch._draws"]


def test_version_from_the_package_metadata():
    import importlib.metadata

    assert jaxne.__version__ == importlib.metadata.version("jaxne")
    assert "__version__ =" not in "".join(p.read_text() for p in PACKAGE if p.name != "_version.py")


def test_no_function_in_the_package_is_longer_than_80_lines():
    """Short enough to read in one sitting: the longest function in jaxne/ (docstring included)."""
    long = [f"{p.relative_to(ROOT)}:{n.lineno} {n.name} ({n.end_lineno - n.lineno + 1} lines)"
            for p in PACKAGE for n in ast.walk(ast.parse(p.read_text()))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > 80]
    assert long == []


#: The functions of jaxne/ that take more than nine parameters, each with its reason (the rule
#: is "about 8": options go in a validated module, as TuneOptions, StudyOptions and the
#: scoring keywords do).
LONG_SIGNATURES = {
    "jaxne/_integrate.py rollout": "diffrax.diffeqsolve's own parameters (17 there), named as "
                                   "diffrax names them, with the loop, its state and gains",
    "jaxne/dynamics/controller.py adaptive_el_controller": "(EL_controller) as printed: one "
                                                           "parameter per symbol of the equation",
    "jaxne/dynamics/closed_loop.py agent": "the per-agent closure jax.vmap maps (EL_controller) "
                                           "and (EL_Sys) over: one argument per vmapped array",
    "jaxne/figures/_plots.py plot_all": "the figures' independent inputs, the same set replot "
                                        "reads from a saved run, plus its style, format, dpi",
    "jaxne/random_games.py random_quadratic_game": "a generator's knobs (sizes, margin, "
                                                   "coupling, box), every one with a default",
}


def _parameter_counts() -> dict[str, int]:
    counts = {}
    for p in PACKAGE:
        for n in ast.walk(ast.parse(p.read_text())):
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = n.args
                k = (len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None)
                     + (a.kwarg is not None) - bool(a.args and a.args[0].arg in ("self", "cls")))
                key = f"{p.relative_to(ROOT)} {n.name}"
                counts[key] = max(k, counts.get(key, 0))
    return counts


def test_no_function_takes_more_than_about_eight_parameters():
    """At most nine (``*args`` and ``**fields`` count one each), except the named few."""
    counts = _parameter_counts()
    long = {k: v for k, v in counts.items() if v > 9}
    assert sorted(set(long) - set(LONG_SIGNATURES)) == [], long
    assert all(counts.get(k, 0) > 9 for k in LONG_SIGNATURES)  # no stale exemption
    assert max(counts.values()) <= 14  # rollout's


def test_the_walk_of_one_gain_in_the_architecture_notes():
    """docs/architecture.md's walk of one gain from the CLI to the field names, as its text
    says, twelve distinct modules, each of which exists."""
    import re

    text = (ROOT / "docs" / "architecture.md").read_text()
    walk = text.split("## One gain, from the command line to the vector field")[1].split("\n## ")[0]
    steps = re.findall(r"^\d+\. `([\w/.]+)`", walk, re.M)
    modules = ["jaxne." + s.replace("/", ".").split("(")[0].removesuffix(".__init__")
               .removesuffix(".Gains") for s in steps]
    assert "passes these twelve modules, each once" in walk and "names twelve distinct" in walk
    assert len(steps) == 12 and len(set(modules)) == 12
    assert all(m in MODULES for m in modules), [m for m in modules if m not in MODULES]


# ------------------------------------------------------------------------ other layout rules
def test_one_diffeqsolve_call_site():
    calls = [f"{p.relative_to(ROOT)}:{n.lineno}" for p in SOURCES if p.is_relative_to(ROOT / "jaxne")
             for n in ast.walk(ast.parse(p.read_text()))
             if isinstance(n, ast.Call) and getattr(n.func, "attr", None) == "diffeqsolve"]
    assert calls == ["jaxne/_integrate.py:" + calls[0].split(":")[1]] and len(calls) == 1


def test_matplotlib_backend_only_in_the_cli():
    users = [str(p.relative_to(ROOT)) for p in SOURCES if p.is_relative_to(ROOT / "jaxne")
             and "matplotlib.use(" in p.read_text()]
    assert users == ["jaxne/cli.py"]
