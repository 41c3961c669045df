"""The layout rules of the brief: no private names across modules, one diffeqsolve call site,
the plotting backend chosen by the CLI only."""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
SOURCES = sorted(p for d in ("jaxne", "benchmarks", "examples", "tests", "docs")
                 for p in (ROOT / d).rglob("*.py"))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def test_no_underscored_name_is_imported_across_modules():
    bad = []
    for path in SOURCES:
        tree = ast.parse(path.read_text())
        modules = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                parts = (node.module or "").split(".")
                if any(_private(p) for p in parts) or any(_private(a.name) for a in node.names):
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno}")
                modules |= {a.asname or a.name for a in node.names}
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if any(_private(p) for p in a.name.split(".")):
                        bad.append(f"{path.relative_to(ROOT)}:{node.lineno}")
                    modules.add((a.asname or a.name).split(".")[0])
        for node in ast.walk(tree):  # module._private
            if (isinstance(node, ast.Attribute) and _private(node.attr)
                    and isinstance(node.value, ast.Name) and node.value.id in modules
                    and node.value.id not in ("jnp", "np", "jax", "eqx")):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.value.id}.{node.attr}")
    assert bad == []


def test_one_diffeqsolve_call_site():
    calls = [f"{p.relative_to(ROOT)}:{n.lineno}" for p in SOURCES if p.is_relative_to(ROOT / "jaxne")
             for n in ast.walk(ast.parse(p.read_text()))
             if isinstance(n, ast.Call) and getattr(n.func, "attr", None) == "diffeqsolve"]
    assert calls == ["jaxne/integrate.py:" + calls[0].split(":")[1]] and len(calls) == 1


def test_matplotlib_backend_only_in_the_cli():
    users = [str(p.relative_to(ROOT)) for p in SOURCES if p.is_relative_to(ROOT / "jaxne")
             and "matplotlib.use(" in p.read_text()]
    assert users == ["jaxne/cli.py"]
