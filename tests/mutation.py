"""Mutation check of the core modules: does the default suite notice a changed operator?

    python tests/mutation.py [--sample 40] [--seed 0] [--timeout 600] [--out mutation.json]

Every arithmetic, comparison and boolean operator, unary minus and numeric constant inside a
function of the core modules is a mutation site (``+`` <-> ``-``, ``*`` <-> ``/``, ``<`` <->
``<=``, ``>`` <-> ``>=``, ``==`` <-> ``!=``, ``and`` <-> ``or``, ``-x`` -> ``x``, ``c`` ->
``c + 1``). A seeded sample of the sites is mutated one at a time in a copy of the package, and
the default-suite test files that cover the module run against the copy (``pytest -x``): a
failing run kills the mutant, a passing one lets it survive, a run past ``--timeout`` counts as
killed (an endless loop). Prints the score and every survivor with its line; writes them to
``--out``. Slow (a minute or two per mutant on 2 cores): not part of any test run.

A tool of our own rather than mutmut: mutmut 3 forks the test process for each mutant, which
deadlocks a process that has already started JAX's thread pools.
"""

from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import pathlib
import random
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: module -> the default-suite test files that exercise it
COVERAGE = {
    "jaxne/game.py": ["test_game.py", "test_validation.py", "test_oracle.py"],
    "jaxne/graphs.py": ["test_graphs.py", "test_theory.py"],
    "jaxne/oracle.py": ["test_oracle.py", "test_faults.py", "test_properties.py"],
    "jaxne/certificate.py": ["test_certificate.py", "test_oracle.py", "test_properties.py"],
    "jaxne/metrics.py": ["test_metrics.py", "test_montecarlo.py"],
    "jaxne/integrate.py": ["test_rollout.py"],
    "jaxne/simulate.py": ["test_rollout.py", "test_scenarios_cli.py", "test_faults.py"],
    "jaxne/montecarlo.py": ["test_montecarlo.py", "test_faults.py"],
    "jaxne/tune.py": ["test_tune.py"],
    "jaxne/dynamics/action_estimation.py": ["test_closed_loop.py", "test_properties.py"],
    "jaxne/dynamics/auxiliary.py": ["test_closed_loop.py", "test_properties.py"],
    "jaxne/dynamics/controller.py": ["test_closed_loop.py", "test_properties.py"],
    "jaxne/dynamics/gradient_tracking.py": ["test_closed_loop.py", "test_properties.py"],
    "jaxne/dynamics/multipliers.py": ["test_closed_loop.py", "test_properties.py"],
    "jaxne/dynamics/closed_loop.py": ["test_closed_loop.py", "test_properties.py", "test_rollout.py"],
}

_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
         ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
         ast.NotEq: ast.Eq, ast.And: ast.Or, ast.Or: ast.And}


def _in_function(tree):
    """Nodes inside function bodies, docstrings excluded."""
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            body = fn.body[1:] if (fn.body and isinstance(fn.body[0], ast.Expr)
                                   and isinstance(getattr(fn.body[0], "value", None), ast.Constant)
                                   and isinstance(fn.body[0].value.value, str)) else fn.body
            for stmt in body:
                yield from ast.walk(stmt)


def sites(path: pathlib.Path) -> list[tuple]:
    """Every mutation site of a module: ``(kind, lineno, col, index)``."""
    tree = ast.parse(path.read_text())
    out = []
    for node in _in_function(tree):
        where = (getattr(node, "lineno", 0), getattr(node, "col_offset", 0))
        if isinstance(node, (ast.BinOp, ast.BoolOp)) and type(node.op) in _SWAP:
            out.append(("op", *where, 0))
        elif isinstance(node, ast.Compare):
            out += [("cmp", *where, k) for k, op in enumerate(node.ops) if type(op) in _SWAP]
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            out.append(("neg", *where, 0))
        elif (isinstance(node, ast.Constant) and isinstance(node.value, (int, float))
              and not isinstance(node.value, bool)):
            out.append(("const", *where, 0))
    return sorted(set(out), key=lambda s: (s[1], s[2], s[0], s[3]))


def mutate(source: str, site: tuple) -> tuple[str, str]:
    """``(mutated source, what changed)`` for one site."""
    kind, line, col, k = site
    tree = ast.parse(source)

    class T(ast.NodeTransformer):
        note = ""

        def generic_visit(self, node):
            node = super().generic_visit(node)
            if (getattr(node, "lineno", None), getattr(node, "col_offset", None)) != (line, col):
                return node
            if kind == "op" and isinstance(node, (ast.BinOp, ast.BoolOp)) and type(node.op) in _SWAP:
                new = _SWAP[type(node.op)]()
                T.note = f"{type(node.op).__name__} -> {type(new).__name__}"
                node.op = new
            elif kind == "cmp" and isinstance(node, ast.Compare):
                new = _SWAP[type(node.ops[k])]()
                T.note = f"{type(node.ops[k]).__name__} -> {type(new).__name__}"
                node.ops[k] = new
            elif kind == "neg" and isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
                T.note = "-x -> x"
                return node.operand
            elif kind == "const" and isinstance(node, ast.Constant) and not T.note:
                T.note = f"{node.value!r} -> {node.value + 1!r}"
                return ast.copy_location(ast.Constant(node.value + 1), node)
            return node

    new = T().visit(copy.deepcopy(tree))
    return ast.unparse(ast.fix_missing_locations(new)), T.note


def run_one(module: str, site: tuple, cache: str, timeout: float) -> dict:
    """Mutate one site in a copy of the package and run the module's tests against it."""
    src = (ROOT / module).read_text()
    mutated, note = mutate(src, site)
    with tempfile.TemporaryDirectory(prefix="jaxne-mutant-") as tmp:
        shutil.copytree(ROOT / "jaxne", pathlib.Path(tmp) / "jaxne")
        (pathlib.Path(tmp) / module).write_text(mutated)
        tests = [str(ROOT / "tests" / t) for t in COVERAGE[module]]
        # PYTHONSAFEPATH: neither `python -m pytest` nor the xdist workers (`python -c`) put the
        # working directory (the repository, with the unmutated package) first on sys.path
        env = {**os.environ, "PYTHONPATH": tmp + os.pathsep + str(ROOT), "JAXNE_CACHE_DIR": cache,
               "PYTHONSAFEPATH": "1"}
        start = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                                   *tests], cwd=ROOT, env=env, capture_output=True, text=True,
                                  timeout=timeout)
            status = "killed" if proc.returncode != 0 else "survived"
            tail = (proc.stdout.strip().splitlines() or [""])[-1]
        except subprocess.TimeoutExpired:
            status, tail = "killed (timeout)", f"over {timeout:g} s"
    return {"module": module, "line": site[1], "kind": site[0], "change": note, "status": status,
            "seconds": round(time.perf_counter() - start, 1), "pytest": tail,
            "code": src.splitlines()[site[1] - 1].strip()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, default=40, help="mutants to try (default 40)")
    ap.add_argument("--seed", type=int, default=0, help="which sample (default 0)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per mutant (default 600)")
    ap.add_argument("--modules", nargs="*", default=sorted(COVERAGE), help="modules to mutate")
    ap.add_argument("--out", default="mutation.json", help="where to write the results")
    args = ap.parse_args(argv)
    every = [(m, s) for m in args.modules for s in sites(ROOT / m)]
    chosen = random.Random(args.seed).sample(every, min(args.sample, len(every)))
    cache = tempfile.mkdtemp(prefix="jaxne-mutation-cache-")  # shared: unchanged programs reuse
    print(f"{len(every)} mutation sites in {len(args.modules)} modules; trying {len(chosen)}")
    results = []
    for k, (module, site) in enumerate(chosen):
        r = run_one(module, site, cache, args.timeout)
        results.append(r)
        print(f"[{k + 1}/{len(chosen)}] {r['status']:16s} {module}:{r['line']} {r['change']:22s} "
              f"({r['seconds']} s)  {r['code'][:60]}", flush=True)
        pathlib.Path(args.out).write_text(json.dumps({"sites": len(every), "results": results}, indent=1))
    killed = sum(r["status"].startswith("killed") for r in results)
    print(f"mutation score {killed}/{len(results)} = {killed / max(len(results), 1):.0%}")
    for r in results:
        if r["status"] == "survived":
            print(f"  survived: {r['module']}:{r['line']} {r['change']}: {r['code']}")
    shutil.rmtree(cache, ignore_errors=True)
    return results


if __name__ == "__main__":
    main()
