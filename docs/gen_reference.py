"""The site's generated pages: the API reference, the TOML schema, the command line, the
variables of ``trajectory.nc``; and the blocks the docs pages share with the README.

``docs/hooks.py`` adds :func:`pages` to the site at build time (mkdocs ``on_files``: nothing is
written into ``docs/``), ``tests/test_site.py`` checks them against the code, and
``python docs/gen_reference.py --out DIR`` writes them to ``DIR`` to read.

Each page is generated from what the code itself holds, so the two cannot drift:

- **API reference**: the public list (``jaxne.__all__`` and each public subpackage's
  ``__all__``, walked as ``tests/test_layout.py::public_api`` walks it), one page per module,
  one mkdocstrings entry (``::: module.name``) per object where it is defined, and an anchor
  with a link for every other module that lists the same object.
- **TOML schema**: read from the loader's code with :mod:`ast` (this script imports nothing
  private: ``tests/test_layout.py`` allows the docs scripts the public list only). Every
  ``T.get(key, type, default)``, ``T.table(key)`` and ``T.data.get(key)`` call of
  ``jaxne/scenarios/*.py`` is followed from ``from_dict`` through the functions it calls, with
  the table each ``T`` stands for; loops over literal tuples and dicts (``GAIN_NAMES``,
  ``_LOOP``) are unrolled. :data:`SCHEMA` adds what code cannot say: each key's unit and
  meaning; a key the code reads and :data:`SCHEMA` does not describe (or the reverse) is an
  error, so a new key cannot go undocumented.
- **Command line**: ``jaxne VERB --help`` as the installed ``jaxne`` command prints it (its
  console-script entry point, called in-process at 100 columns).
- **trajectory.nc**: the data variables from ``jaxne/_trajectory.py``'s tables (read with
  :mod:`ast`).

``--sync`` copies the README's generated blocks (``<!-- MARK -->`` ... ``<!-- /MARK -->``) and
its fault table (under the mark ``faults``) into the docs pages that hold the same marks, and
writes the blocks of hand-written pages that come from the code (``trajectory-variables``).
``benchmarks/readme.py``'s ``update_readme`` writes a block into the README and the docs pages
alike.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import importlib
import importlib.metadata
import inspect
import io
import os
import pathlib
import re
import types

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PACKAGE = ROOT / "jaxne"

# ----------------------------------------------------------------------------- API reference


def public_api() -> dict[str, dict[str, object]]:
    """``{module: {name: object}}`` for jaxne and every public subpackage it lists (the same
    walk as ``tests/test_layout.py::public_api``; ``tests/test_site.py`` checks they agree)."""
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


def _is_constant(obj) -> bool:
    return isinstance(obj, (str, int, float, tuple, dict, list))


def homes(api) -> dict[int, str]:
    """``id(object) -> "module.name"``, the one entry that documents each object: in the
    public module whose name is the longest prefix of the object's ``__module__``
    (``jaxne.equilibrium`` for ``jaxne.equilibrium._oracle.solve_ne``) under its own name
    (``jaxne.Problem``, not its old alias ``jaxne.scenarios.Scenario``), else the first module
    that lists it."""
    out, where = {}, {}
    for mod, names in api.items():
        for attr, obj in names.items():
            if not _is_constant(obj):
                where.setdefault(id(obj), []).append((mod, attr, obj))
    for key, places in where.items():
        obj = places[0][2]
        home = getattr(obj, "__module__", "") or ""
        own = getattr(obj, "__name__", None)

        def rank(place, own=own, home=home):
            mod, attr, _ = place
            return (attr == own, home == mod or home.startswith(mod + "."), len(mod))
        mod, attr, _ = max(places, key=rank)
        out[key] = f"{mod}.{attr}"
    return out


def _summary(obj) -> str:
    doc = inspect.getdoc(obj) or ""
    first = doc.strip().split("\n\n")[0].replace("\n", " ").strip()
    first = re.sub(r":(?:py:)?\w+:`~?([^`]+)`", r"`\1`", first)
    return first.replace("|", "\\|")


def reference_id(mod: str, attr: str) -> str:
    """The anchor of a public name's entry: its dotted path where the module lists it."""
    return f"{mod}.{attr}"


def api_pages(api=None) -> dict[str, str]:
    """``{"reference/api/MODULE.md": text}``: one page per public module, plus an index."""
    api = public_api() if api is None else api
    home = homes(api)
    pages = {}
    subpackages = sorted(m for m in api if m != "jaxne")
    for mod in ["jaxne", *subpackages]:
        names = api[mod]
        lines = [f"# `{mod}` {{#{mod}}}", "", f"::: {mod}", "    options:", "      members: false",
                 "      show_root_heading: false", "      show_root_toc_entry: false", ""]
        if mod == "jaxne":
            lines += ["Public subpackages (each page lists its own names):", ""]
            lines += [f"- [`{m}`]({m}.md): {_summary(importlib.import_module(m))}" for m in subpackages]
            lines.append("")
        lines += ["| name | what it is |", "|---|---|"]
        lines += [f"| [`{attr}`][{reference_id(mod, attr)}] | {_summary(obj) if not _is_constant(obj) else 'constant'} |"
                  for attr, obj in names.items()]
        lines.append("")
        for attr, obj in names.items():
            here = _is_constant(obj) or home[id(obj)] == reference_id(mod, attr)
            if here:
                lines += [f"::: {mod}.{attr}", ""]
            else:
                other = home[id(obj)]
                lines += [f"## `{mod}.{attr}` {{#{reference_id(mod, attr)}}}", "",
                          f"The same object as [`{other}`][{other}], documented there.", ""]
        pages[f"reference/api/{mod}.md"] = "\n".join(lines)
    index = ["# API reference", "",
             "Every public name of jaxne, from its docstring. The public list is what `jaxne` and "
             "its public subpackages list in `__all__`; modules whose names start with `_` are "
             "implementation and may change (see [the architecture notes](../../architecture.md)).",
             "These pages are generated from that list when the site is built "
             "(`docs/gen_reference.py`), so a name cannot be public and missing here.", "",
             "| module | what it holds | names |", "|---|---|---|"]
    index += [f"| [`{m}`]({m}.md) | {_summary(importlib.import_module(m))} | {len(api[m])} |"
              for m in ["jaxne", *subpackages]]
    pages["reference/api/index.md"] = "\n".join(index) + "\n"
    return pages


def known_identifiers(api=None) -> set[str]:
    """Every identifier the reference pages anchor: modules, public names, and the public
    members of the classes documented where they are defined (the targets a docstring's
    ``:class:`...``` may link to)."""
    api = public_api() if api is None else api
    home = homes(api)
    out = set(api)
    for mod, names in api.items():
        for attr, obj in names.items():
            out.add(reference_id(mod, attr))
            if inspect.isclass(obj) and home.get(id(obj)) == reference_id(mod, attr):
                out |= {f"{mod}.{attr}.{k}" for k, v in vars(obj).items()
                        if not k.startswith("_") and (inspect.isfunction(v) or isinstance(v, property))}
    return out


# ----------------------------------------------------------------------------- command line


def _jaxne_main():
    """The installed ``jaxne`` command's entry point (``[project.scripts]``)."""
    (ep,) = importlib.metadata.entry_points(group="console_scripts", name="jaxne")
    return ep.load()


def cli_help(argv: list[str], columns: int = 100) -> str:
    """What ``jaxne ARGV`` prints (``--help``), at ``columns`` columns."""
    main, out = _jaxne_main(), io.StringIO()
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(columns)
    try:
        with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
            main(argv)
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old
    return out.getvalue().rstrip() + "\n"


def cli_verbs() -> list[str]:
    """The verbs ``jaxne --help`` lists (``{run,montecarlo,...}``)."""
    m = re.search(r"\{([a-z,]+)\}", cli_help(["--help"]))
    return m.group(1).split(",")


def cli_page() -> str:
    """The command-line reference: ``jaxne --help`` and every ``jaxne VERB --help``."""
    verbs = cli_verbs()
    lines = ["# Command line", "",
             "Generated from the `jaxne` command itself when the site is built: each block is "
             "what `jaxne VERB --help` prints. Every flag shows its default; errors print one "
             "line, `error: ... Fix: ...`, and exit with status 2 (`--debug` shows the "
             "traceback); Ctrl-C exits with status 130 and says what was kept.", "",
             "Verbs: " + ", ".join(f"[`{v}`](#jaxne-{v})" for v in verbs) + ".", "",
             "## `jaxne`", "", "```text", cli_help(["--help"]).rstrip(), "```", ""]
    for v in verbs:
        lines += [f"## `jaxne {v}` {{#jaxne-{v}}}", "", "```text", cli_help([v, "--help"]).rstrip(),
                  "```", ""]
    return "\n".join(lines)


def cli_examples() -> dict[str, list[list[str]]]:
    """``{verb: [argv, ...]}``: the example command lines each verb's help shows."""
    out = {}
    for v in cli_verbs():
        text = cli_help([v, "--help"])
        out[v] = [line.split()[1:] for line in text.splitlines() if line.strip().startswith("jaxne ")]
    return out


# ----------------------------------------------------------------------------- TOML schema

SCENARIOS = PACKAGE / "scenarios"


@dataclasses.dataclass(frozen=True)
class Read:
    """One key the loader reads: its table, key, type and default as written in the code."""
    table: str
    key: str
    kind: str | None          # the ``type`` argument's source (None: read as raw data)
    default: ast.expr | None  # the default's expression (None: required)
    where: str                # file:line
    usv_only: bool            # read only for kind = "usv-confrontation"
    guarded: bool = False     # read only when present (``if key in T.data: T.get(key, ...)``)
    raw: bool = False         # read as raw data (``T.data.get(key)``), converted by hand


class _Value:
    """What the reader knows of a value: a table (``table``), a constant, or an expression."""

    def __init__(self, table=None, const=dataclasses.MISSING, node=None, elements=None):
        self.table, self.const, self.node, self.elements = table, const, node, elements

    @property
    def known(self):
        return self.const is not dataclasses.MISSING


_TYPES = {"float": "number", "int": "integer", "str": "string", "bool": "boolean"}


def _module_ast(path: pathlib.Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def _module_path(current: pathlib.Path, module: str | None, level: int) -> pathlib.Path | None:
    base = current.parent
    for _ in range(level - 1):
        base = base.parent
    for part in (module or "").split("."):
        if part:
            base = base / part
    for cand in (base.with_suffix(".py"), base / "__init__.py"):
        if cand.is_file():
            return cand
    return None


def _literal(node, consts):
    """``node``'s value when it is a literal made of constants, names of builtin types and
    names of literal module constants; else raises ValueError."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name) and node.id in _TYPES:
        return node.id
    if isinstance(node, ast.Name) and node.id in consts:
        return consts[node.id]
    if isinstance(node, (ast.Tuple, ast.List)):
        return tuple(_literal(e, consts) for e in node.elts)
    if isinstance(node, ast.Dict) and None not in node.keys:
        return {_literal(k, consts): _literal(v, consts) for k, v in zip(node.keys, node.values)}
    raise ValueError(ast.unparse(node))


def _constants(path: pathlib.Path) -> dict:
    """The literal module-level constants of ``path``, and the ones it imports by name from
    other modules of the package (each followed through re-exports)."""
    out = {}
    for node in _module_ast(path).body:
        if isinstance(node, ast.ImportFrom) and node.level:
            for a in node.names:
                value = _lookup(path, node, a.name)
                if value is not dataclasses.MISSING:
                    out[a.asname or a.name] = value
        elif isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            with contextlib.suppress(ValueError, TypeError):
                out[node.targets[0].id] = _literal(node.value, out)
    return out


def _lookup(path: pathlib.Path, imp: ast.ImportFrom, name: str, depth: int = 0):
    """The literal value of ``name`` imported by ``imp`` in ``path`` (MISSING if none)."""
    src = _module_path(path, imp.module, imp.level)
    if src is None or depth > 5:
        return dataclasses.MISSING
    found, consts = dataclasses.MISSING, {}
    for node in _module_ast(src).body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            with contextlib.suppress(ValueError, TypeError):
                consts[node.targets[0].id] = _literal(node.value, consts)
        elif isinstance(node, ast.ImportFrom) and node.level:
            for a in node.names:
                if (a.asname or a.name) == name:
                    found = _lookup(src, node, a.name, depth + 1)
    return consts.get(name, found)


def _as_node(value) -> ast.expr:
    """A constant as an expression (tuples as tuple displays)."""
    if isinstance(value, tuple):
        return ast.Tuple([_as_node(v) for v in value], ast.Load())
    return ast.Constant(value)


def _is_presence_test(node) -> bool:
    """``KEY in T.data`` (possibly ``and`` more): the body reads KEY only when the file has it."""
    if isinstance(node, ast.BoolOp) and isinstance(node.op, ast.And):
        return any(_is_presence_test(v) for v in node.values)
    return (isinstance(node, ast.Compare) and len(node.ops) == 1 and isinstance(node.ops[0], ast.In)
            and isinstance(node.comparators[0], ast.Attribute) and node.comparators[0].attr == "data")


class SchemaReader:
    """Follows the loader's code from ``from_dict`` and records every key it reads."""

    def __init__(self, folder: pathlib.Path = SCENARIOS):
        self.functions, self.consts = {}, {}
        for path in sorted(folder.glob("*.py")):
            tree = _module_ast(path)
            consts = _constants(path)
            for node in ast.walk(tree):
                if isinstance(node, ast.FunctionDef):
                    self.functions.setdefault(node.name, (node, path, consts))
        self.reads: list[Read] = []
        self.tables: set[str] = set()
        self.unresolved: list[str] = []
        self._active: list = []
        self._guards = 0

    # -- evaluation ----------------------------------------------------------------
    def _join(self, table: str, key: str) -> str:
        return f"{table}.{key}" if table else key

    def value(self, node, env, path, consts) -> list[_Value]:
        """The possible values of ``node`` (several when a loop variable takes several)."""
        if isinstance(node, ast.Name):
            if node.id in env:
                return env[node.id]
            if node.id in consts:
                return [_Value(const=consts[node.id], node=node)]
            return [_Value(node=node)]
        if isinstance(node, ast.Constant):
            return [_Value(const=node.value, node=node)]
        if isinstance(node, ast.Tuple):
            parts = [self.value(e, env, path, consts)[0] for e in node.elts]
            if all(p.known for p in parts):
                return [_Value(const=tuple(p.const for p in parts), node=node)]
            return [_Value(node=node)]
        if isinstance(node, ast.Call):
            return self.call(node, env, path, consts)
        if isinstance(node, (ast.ListComp, ast.SetComp, ast.GeneratorExp, ast.DictComp)):
            return [_Value(node=node, elements=self.comprehension(node, env, path, consts))]
        if isinstance(node, ast.Subscript):
            base = self.value(node.value, env, path, consts)
            self.value(node.slice, env, path, consts)
            elements = [e for b in base if b.elements for e in b.elements]
            return elements or [_Value(node=node)]
        for child in ast.iter_child_nodes(node):  # reads inside any other expression
            if isinstance(child, ast.expr):
                self.value(child, env, path, consts)
        return [_Value(node=node)]

    def comprehension(self, node, env, path, consts) -> list[_Value]:
        """Evaluates every element of a comprehension; the values its elements may take."""
        out = []
        gen = node.generators[0]
        for bound in self.iterate(gen.target, gen.iter, env, path, consts):
            inner = {**env, **bound}
            for cond in gen.ifs:
                self.value(cond, inner, path, consts)
            for part in ([node.key, node.value] if isinstance(node, ast.DictComp) else [node.elt]):
                out += self.value(part, inner, path, consts)
        return out

    def iterate(self, target, it, env, path, consts) -> list[dict]:
        """The bindings of ``target`` over ``it`` when ``it`` is known, else one unknown one."""
        seq = None
        if (isinstance(it, ast.Call) and isinstance(it.func, ast.Attribute) and it.func.attr == "items"):
            base = self.value(it.func.value, env, path, consts)[0]
            if base.known and isinstance(base.const, dict):
                seq = list(base.const.items())
        else:
            base = self.value(it, env, path, consts)[0]
            if base.known and isinstance(base.const, (tuple, list, dict)):
                seq = list(base.const)
        if seq is None:
            names = [n.id for n in ast.walk(target) if isinstance(n, ast.Name)]
            return [{n: [_Value(node=target)] for n in names}]
        out = []
        for item in seq:
            bound = self.bind(target, item)
            if bound is not None:
                out.append(bound)
        return out

    def bind(self, target, item) -> dict | None:
        """``target = item`` (nested tuples unpacked) as bindings of constants."""
        if isinstance(target, ast.Name):
            return {target.id: [_Value(const=item, node=_as_node(item))]}
        if isinstance(target, ast.Tuple) and isinstance(item, tuple) and len(item) == len(target.elts):
            out = {}
            for t, v in zip(target.elts, item):
                part = self.bind(t, v)
                if part is None:
                    return None
                out.update(part)
            return out
        return None

    def call(self, node: ast.Call, env, path, consts) -> list[_Value]:
        f = node.func
        if isinstance(f, ast.Attribute) and f.attr in ("get", "table"):
            owner = f.value
            data = isinstance(owner, ast.Attribute) and owner.attr == "data" and f.attr == "get"
            tables = self.value(owner.value if data else owner, env, path, consts)
            tables = [t for t in tables if t.table is not None]
            if tables and node.args:
                keys = self.value(node.args[0], env, path, consts)
                out = []
                for t in tables:
                    for k in keys:
                        if not (k.known and isinstance(k.const, str)):
                            self.unresolved.append(f"{path.name}:{node.lineno} {ast.unparse(node)}")
                            continue
                        if f.attr == "table":
                            name = self._join(t.table, k.const)
                            self.tables.add(name)
                            out.append(_Value(table=name, node=node))
                        else:
                            self.record(t.table, k.const, node, env, path, consts, raw=data)
                if f.attr == "table":
                    return out or [_Value(node=node)]
                return [_Value(node=node)]
        if isinstance(f, ast.Name) and f.id == "Table" and len(node.args) >= 2:
            name = self.value(node.args[1], env, path, consts)[0]
            if name.known and isinstance(name.const, str):
                return [_Value(table=name.const, node=node)]
        args = [self.value(a, env, path, consts) for a in node.args]
        kwargs = {k.arg: self.value(k.value, env, path, consts) for k in node.keywords if k.arg}
        if isinstance(f, ast.Name) and f.id in self.functions:
            self.enter(f.id, args, kwargs)
        elif isinstance(f, ast.Attribute):
            self.value(f.value, env, path, consts)
        return [_Value(node=node)]

    def record(self, table, key, node, env, path, consts, raw):
        kind = None
        if not raw and len(node.args) > 1:
            k = self._resolved(node.args[1], env, path, consts)
            kind = k.value if isinstance(k, ast.Constant) and isinstance(k.value, str) else ast.unparse(k)
        default = None
        rest = node.args[2:3] or [k.value for k in node.keywords if k.arg == "default"]
        if rest:
            default = self._resolved(rest[0], env, path, consts)
        elif raw and len(node.args) > 1:
            default = node.args[1]
        if default is not None and ast.unparse(default) in ("dataclasses.MISSING", "MISSING"):
            default = None
        self.reads.append(Read(table, key, kind, default, f"{path.relative_to(ROOT)}:{node.lineno}",
                               "build_usv" in self._active, guarded=self._guards > 0, raw=raw))

    def _resolved(self, node, env, path, consts):
        """``node`` with the names bound to constants (or to the caller's expressions) put in."""
        if isinstance(node, ast.Name) and node.id in env:
            v = env[node.id][0]
            if v.known:
                return _as_node(v.const)
            return v.node if v.node is not None else node
        return node

    def enter(self, name, args, kwargs):
        fn, path, consts = self.functions[name]
        sig = tuple((a.table, a.const if a.known else None) for vs in args for a in vs[:1])
        key = (name, sig)
        if key in self._active:
            return
        env = {}
        params = fn.args.args
        defaults = dict(zip([p.arg for p in params[len(params) - len(fn.args.defaults):]], fn.args.defaults))
        for p in fn.args.kwonlyargs:
            d = fn.args.kw_defaults[fn.args.kwonlyargs.index(p)]
            if d is not None:
                defaults[p.arg] = d
        for i, p in enumerate(params):
            if i < len(args):
                env[p.arg] = args[i]
            elif p.arg in kwargs:
                env[p.arg] = kwargs[p.arg]
            elif p.arg in defaults:
                env[p.arg] = [_Value(node=defaults[p.arg])]
        for p in fn.args.kwonlyargs:
            env[p.arg] = kwargs.get(p.arg, [_Value(node=defaults.get(p.arg, ast.Constant(None)))])
        self._active.append(key)
        self._active.append(name)
        try:
            self.block(fn.body, env, path, consts)
        finally:
            self._active.pop()
            self._active.pop()

    def block(self, body, env, path, consts):
        for stmt in body:
            self.statement(stmt, env, path, consts)

    def statement(self, stmt, env, path, consts):
        if isinstance(stmt, ast.Assign):
            vals = self.value(stmt.value, env, path, consts)
            for tgt in stmt.targets:
                if isinstance(tgt, ast.Name):
                    env[tgt.id] = vals
                elif isinstance(tgt, ast.Tuple) and isinstance(stmt.value, ast.Tuple) and \
                        len(tgt.elts) == len(stmt.value.elts):
                    for t, v in zip(tgt.elts, stmt.value.elts):
                        if isinstance(t, ast.Name):
                            env[t.id] = self.value(v, env, path, consts)
        elif isinstance(stmt, (ast.AnnAssign, ast.AugAssign)) and stmt.value is not None:
            self.value(stmt.value, env, path, consts)
        elif isinstance(stmt, (ast.Expr, ast.Return)) and stmt.value is not None:
            self.value(stmt.value, env, path, consts)
        elif isinstance(stmt, ast.If):
            verdict = self.test(stmt.test, env, path, consts)
            guard = _is_presence_test(stmt.test)
            self._guards += guard
            try:
                if verdict is not False:
                    self.block(stmt.body, dict(env) if verdict is None else env, path, consts)
            finally:
                self._guards -= guard
            if verdict is not True:
                self.block(stmt.orelse, dict(env) if verdict is None else env, path, consts)
        elif isinstance(stmt, ast.For):
            for bound in self.iterate(stmt.target, stmt.iter, env, path, consts):
                self.block(stmt.body, {**env, **bound}, path, consts)
        elif isinstance(stmt, (ast.With, ast.Try)):
            self.block(stmt.body, env, path, consts)
            for h in getattr(stmt, "handlers", []):
                self.block(h.body, dict(env), path, consts)
            self.block(getattr(stmt, "finalbody", []), env, path, consts)

    def test(self, node, env, path, consts):
        """True or False when ``node`` compares known constants, else None (both branches)."""
        if isinstance(node, ast.Compare) and len(node.ops) == 1 and isinstance(node.ops[0], (ast.Eq, ast.NotEq)):
            a = self.value(node.left, env, path, consts)
            b = self.value(node.comparators[0], env, path, consts)
            if len(a) == len(b) == 1 and a[0].known and b[0].known:
                return (a[0].const == b[0].const) == isinstance(node.ops[0], ast.Eq)
        self.value(node, env, path, consts)
        return None

    def run(self) -> list[Read]:
        fn, path, consts = self.functions["from_dict"]
        env = {}
        self.block(fn.body, env, path, consts)
        seen, out = set(), []
        for r in self.reads:
            if (r.table, r.key, r.kind, r.guarded) not in seen:
                seen.add((r.table, r.key, r.kind, r.guarded))
                out.append(r)
        return out


REQUIRED_GAIN = "required (kind python: the Problem's own)"


def _paper_gains():
    import jaxne

    return {"alpha": 3.0, "beta": 13.0, "gamma": 3.0, "kappa": 19.0, "sigma": float(jaxne.Gains(3, 13, 3, 19).sigma)}


def _sim_default(key):
    import jaxne

    return lambda: getattr(jaxne.SimulationOptions(), key)


def _loop_default(key):
    import jaxne

    return lambda: getattr(jaxne.LoopOptions(), key)


def _table_i(key):
    import jaxne.plants

    return lambda: jaxne.plants.TABLE_I[key]


#: What the code cannot say about each key: ``table.key -> (unit, meaning)`` or ``(unit,
#: meaning, {"type": ..., "default": ...})`` where the code's type or default is an expression
#: (a default may be a function of the public API, called when the page is built). ``[red]``'s
#: entries describe ``[blue]``'s too (the same keys). ``-`` is a dimensionless number.
SCHEMA: dict[str, tuple] = {
    # [scenario]
    "scenario.name": ("", "the run's name: `jaxne run` writes `OUT/NAME/`", {"default": "the file's stem"}),
    "scenario.description": ("", "one line on what the scenario is", {"default": '""'}),
    "scenario.kind": ("", '`"usv-confrontation"` (the tables below) or `"python"` (a function builds the Problem)'),
    "scenario.build": ("", 'kind `"python"` only: `"FILE.py:FUNCTION"`, `FILE` relative to this TOML file; `FUNCTION()` returns a `jaxne.Problem`'),
    # [gains]
    "gains.alpha": ("1/s", "damping of the auxiliary dynamics (AuxSys)", {"default": REQUIRED_GAIN}),
    "gains.beta": ("1/s", "gain of the gradient tracking (TrackGrad)", {"default": REQUIRED_GAIN}),
    "gains.gamma": ("-", "feedback gain of the controller (EL_controller a); Theorem 1 needs gamma > 1/4", {"default": REQUIRED_GAIN}),
    "gains.kappa": ("1/s", "gain of the action estimation (EstAct)", {"default": REQUIRED_GAIN}),
    "gains.sigma": ("-", "consensus gain on (LagMulti)'s Laplacian terms; jaxne's extension, 1 is the paper's loop", {"default": lambda: _paper_gains()["sigma"]}),
    # [simulation]
    "simulation.t1": ("s", "horizon", {"default": "required (kind python: the Problem's own)"}),
    "simulation.solver": ("", '`"heun"`, `"euler"` (fixed steps) or `"tsit5"` (adaptive)',
                          {"default": '"heun" for sign = "exact", "tsit5" for "tanh"'}),
    "simulation.dt": ("s", "the fixed step (an adaptive solver's first step)", {"default": _sim_default("dt")}),
    "simulation.rtol": ("-", "relative tolerance of an adaptive solver", {"default": _sim_default("rtol")}),
    "simulation.atol": ("-", "absolute tolerance of an adaptive solver", {"default": _sim_default("atol")}),
    "simulation.save_every": ("s", "interval between saved points", {"default": _sim_default("save_every")}),
    "simulation.chunks": ("-", "at most this many segments of the horizon, for the progress bar and the fault checks", {"default": _sim_default("chunks")}),
    "simulation.max_steps": ("-", "an adaptive solve's step limit, per chunk", {"default": _sim_default("max_steps")}),
    "simulation.divergence_factor": ("-", "stop (`diverged`) when the distance to the NE (or `x`) exceeds this times its start, plus the box scale",
                                     {"default": _sim_default("divergence_factor")}),
    "simulation.dt_after": ("[s, s]", "a step schedule for the exact sgn: `[[t_1, dt_1], ...]`, Heun at `dt_k` from `t_k`; a `--set` of `simulation.dt`, `simulation.solver` or a sampled effect drops the file's schedule for that run (set `simulation.dt_after` too to keep one)",
                            {"type": "array of `[t, dt]` pairs", "default": "none"}),
    "simulation.sign": ("", '`"exact"` (sgn, the paper) or `"tanh"` (a boundary layer of width epsilon)', {"default": _loop_default("sign")}),
    "simulation.epsilon": ("units of x per s", "boundary-layer width of `sign = \"tanh\"` (`tanh(e / epsilon)`, e a velocity error)", {"default": _loop_default("epsilon")}),
    "simulation.eta0": ("", '`"zero"` (the paper) or `"x0"`: where the auxiliary states eta start', {"default": _loop_default("eta0")}),
    "simulation.estimates0": ("", '`"zero"` (the paper) or `"eta0"`: every agent starts knowing the others\' initial eta', {"default": _loop_default("estimates0")}),
    "simulation.cost_scale": ("-", "every cost times c > 0: the same NE, a slower loop", {"default": _loop_default("cost_scale")}),
    "simulation.adaptation_gain": ("-", "multiplies the parameter law (EL_controller b); 1 is the paper's", {"default": _loop_default("adaptation_gain")}),
    "simulation.mu_hat0": ("", '`"zero"` (the paper) or `"plant"` (a correct prior)', {"default": _loop_default("mu_hat0")}),
    "simulation.d_hat0": ("plant force units", "initial disturbance-bound estimate d_hat", {"default": _loop_default("d_hat0")}),
    # beyond the ideal loop
    "actuators.limit": ("plant input units", "limit on each physical input coordinate (the USV: N, N, N m; an arm: N m)",
                        {"type": "number or array (one per input coordinate)"}),
    "actuators.mode": ("", '`"clip"` or `"smooth"` (`limit tanh(tau / limit)`)'),
    "actuators.anti_windup": ("", "freeze mu_hat and d_hat while any of the agent's inputs saturates"),
    "control.period": ("s", "sampled-data control: (EL_controller) every period, zero-order hold"),
    "communication.period": ("s", "what agents send is sampled every period", {"default": "the step dt"}),
    "communication.dropout": ("-", "probability that an arrow loses its packet, per period"),
    "communication.delay": ("periods", "packets arrive this many whole periods late"),
    "communication.seed": ("-", "seed of the packet losses"),
    "sensing.noise": ("units of x", "standard deviation of the noise on the measured x, one per coordinate",
                      {"type": "number or array (one per coordinate)", "default": "0 for every coordinate"}),
    "sensing.noise_rate": ("units of x per s", "standard deviation of the noise on the measured x', one per coordinate",
                           {"type": "number or array (one per coordinate)", "default": "none"}),
    "sensing.period": ("s", "the noise is redrawn every period and held", {"default": "the control period, else every step"}),
    "sensing.seed": ("-", "seed of the noise"),
    # usv-confrontation: the battlefield and the swarms
    "battlefield.x_min": ("m", "left edge of the box (every USV's local constraint)"),
    "battlefield.x_max": ("m", "right edge of the box"),
    "battlefield.y_min": ("m", "lower edge of the box"),
    "battlefield.y_max": ("m", "upper edge of the box"),
    "battlefield.x_line_red": ("m", "red's supply line x_line_R (erratum 5)"),
    "battlefield.x_line_blue": ("m", "blue's supply line x_line_B (erratum 5)"),
    "costs.defender_target": ("", '`"midpoint"` (the text\'s reading) or `"printed"` (the formula as printed; erratum 2)'),
    "red.initial_positions": ("m", "each USV's start `[x, y]`, intruders first", {"type": "array (m, 2)"}),
    "red.n_intruders": ("-", "how many of the swarm's USVs are intruders (the rest defend)"),
    "red.intruder_weights": ("-", "the intruders' cost weights l_hat_j1..l_hat_j4 (one row, or one per intruder)",
                             {"type": "array (4,) or (intruders, 4)"}),
    "red.defender_weights": ("-", "the defenders' cost weights l_hat_j1..l_hat_j5 (one row, or one per defender)",
                             {"type": "array (5,) or (defenders, 5)"}),
    "red.delta": ("m", "formation offsets Delta_ij, one `[x, y]` per USV", {"type": "array (m, 2)"}),
    "red.attack_angles_deg": ("deg", "each intruder's attack angle", {"type": "array (intruders,)"}),
    "red.assignments": ("-", "the enemy intruder (1-based) each defender intercepts", {"type": "array (defenders,)"}),
    "red.g_tilde": ("m", "supply distances g~_ij of the coupling constraint (erratum 5)", {"type": "array (m,)"}),
    "red.command_centre": ("m", "the swarm's command centre `[x, y]`", {"type": "array (2,)"}),
    "red.initial_heading_deg": ("deg", "every USV's initial heading (blue's is not printed: erratum 3)"),
    "plant.model": ("", '`"USV3DOF"`'),
    "plant.table": ("", '`"corrected"` (erratum 8) or `"printed"`: which Table I the parameters start from'),
    "plant.mass": ("kg", "the USV's mass m~"),
    "plant.x_g": ("m", "the centre of gravity's offset x_g"),
    "plant.I_z": ("kg m^2", "yaw moment of inertia"),
    "graphs.arrow_convention": ("", '`"receiver-listens"` (an arrow p -> q: q listens to p) or `"sender-listens"` (erratum 4)'),
    "graphs.red": ("", 'red\'s coalition graph: undirected edges `[[1, 2], ...]` between its USVs (1-based)', {"type": "list of pairs"}),
    "graphs.blue": ("", "blue's coalition graph, as `red`", {"type": "list of pairs"}),
    "graphs.global": ("", 'the global digraph over all USVs: arrows `[["R1", "B2"], ...]`', {"type": "list of pairs"}),
    "disturbance.kind": ("", '`"paper"`, `"none"`, `"sinusoid"` or `"square"`'),
    "disturbance.amplitude": ("N, N, N m", 'kinds `"sinusoid"` and `"square"`: amplitude per coordinate', {"type": "array (3,)"}),
    "disturbance.frequency": ("rad/s", 'kinds `"sinusoid"` and `"square"`: frequency per coordinate', {"type": "array (3,)"}),
}
_MU_UNITS = {"X_rho": "kg/s", "Y_delta": "kg/s", "Y_theta": "kg m/s", "N_delta": "kg m/s", "N_theta": "kg m^2/s",
             "X_rhodot": "kg", "Y_deltadot": "kg", "Y_thetadot": "kg m", "N_deltadot": "kg m", "N_thetadot": "kg m^2"}
for _k, _u in _MU_UNITS.items():
    SCHEMA[f"plant.mu.{_k}"] = (_u, f"hydrodynamic derivative {_k} of Table I", {"default": _table_i(_k)})
def _sampling_default(key):
    def default():
        import jaxne.montecarlo

        cfg = jaxne.montecarlo.MCConfig()
        value = _toml(getattr(cfg, key))
        return Shown(f"sized to the plant ({value} on the USV)") if key in cfg.plant_sized else getattr(cfg, key)
    return default


_SAMPLING = {"amplitude": ("plant force units", "total sinusoid amplitude of the disturbance, per channel"),
             "max_frequency": ("rad/s", "largest sinusoid frequency"),
             "components": ("-", "sinusoids per channel"),
             "square_amplitude": ("plant force units", "square-wave amplitude"),
             "square_max_frequency": ("rad/s", "largest square-wave frequency"),
             "noise_amplitude": ("plant force units", "bound of the piecewise-constant noise"),
             "noise_interval": ("s", "how long each noise value is held"),
             "mu_spread": ("-", "relative spread of the true plant parameters around the nominal ones")}
for _k, (_u, _m) in _SAMPLING.items():
    SCHEMA[f"sampling.{_k}"] = (_u, _m + " (what Monte Carlo, sweeps and tuning draw)", {"default": _sampling_default(_k)})

#: Keys read outside the ``Table`` calls (``tables.extend`` reads ``extends`` from the raw dict).
EXTRA_KEYS = {"scenario.extends": ("", "start from another scenario (a name, or a file beside this one): "
                                       "its tables are merged under this file's, key by key", {"type": "string", "default": "none"})}


def schema_reads() -> list[Read]:
    """Every key the loader reads, from its code (see the module docstring)."""
    reader = SchemaReader()
    reads = reader.run()
    if reader.unresolved:
        raise ValueError("docs/gen_reference.py cannot tell which key these calls read: "
                         + "; ".join(reader.unresolved))
    return reads


def _merge_tables(reads):
    """``{table: [reads]}`` with tables of identical keys (``red``, ``blue``) merged."""
    by = {}
    for r in reads:
        by.setdefault(r.table, []).append(r)
    groups, done = [], set()
    for t, rs in by.items():
        if t in done:
            continue
        same = [u for u, us in by.items() if u not in done and [(x.key, x.kind) for x in us] == [(x.key, x.kind) for x in rs]]
        done.update(same)
        groups.append((same, rs))
    return groups


def _render_type(kind: str | None) -> str:
    if kind is None:
        return "value"
    if kind in _TYPES:
        return _TYPES[kind]
    m = re.fullmatch(r"\('array', \((.*)\)\)", kind)
    if m:
        dims = [d.strip() for d in m.group(1).split(",") if d.strip()]
        return "array (" + ", ".join("any" if d == "None" else d for d in dims) + (",)" if len(dims) == 1 else ")")
    return f"`{kind}`"


class Shown(str):
    """A default described in words (shown as it is, not as a TOML value)."""


def _toml(value) -> str:
    if isinstance(value, Shown):
        return str(value)
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def schema_rows() -> list[tuple[list[str], list[dict]]]:
    """The schema as ``[(tables, [{key, type, default, unit, meaning, usv_only}])]``; raises
    when the code reads a key :data:`SCHEMA` does not describe, or the reverse."""
    reads = schema_reads()
    read_keys = {f"{r.table}.{r.key}" for r in reads}
    groups = _merge_tables(reads)
    described = set()
    out, missing = [], []
    for tables, rs in groups:
        rows, keys = [], {}
        for r in rs:
            keys.setdefault(r.key, []).append(r)
        for key, same in keys.items():
            name = f"{tables[0]}.{key}"
            info = SCHEMA.get(name)
            if info is None:
                missing.append(f"{name} ({same[0].where})")
                continue
            described.add(name)
            unit, meaning, *extra = info
            extra = extra[0] if extra else {}
            kinds = [r for r in same if not r.raw] or same
            kind = extra.get("type") or " or ".join(dict.fromkeys(_render_type(r.kind) for r in kinds))
            if "default" in extra:
                d = extra["default"]
                default = _toml(d()) if callable(d) else d
            else:
                plain = [r for r in same if not r.raw and not r.guarded]
                node = next((r.default for r in plain if r.default is not None), None)
                if not plain and not all(r.raw for r in same):
                    default = "optional"
                elif node is None:
                    default = "required"
                elif isinstance(node, ast.Constant):
                    default = _toml(node.value)
                else:
                    missing.append(f"{name}: its default is `{ast.unparse(node)}` in the code; "
                                   "say what it is in SCHEMA's 'default'")
                    continue
            rows.append(dict(key=key, type=kind, default=default, unit=unit, meaning=meaning,
                             usv_only=same[0].usv_only))
        for t in tables[1:]:
            described |= {f"{t}.{k}" for k in keys}
        out.append((tables, rows))
    stale = [k for k in SCHEMA if k not in read_keys and k not in described]
    if missing or stale:
        raise ValueError("the TOML schema and the loader disagree: "
                         + ("keys the loader reads that docs/gen_reference.py SCHEMA does not describe (or whose "
                            "default it does not say): "
                            + ", ".join(missing) if missing else "")
                         + ("; keys SCHEMA describes that the loader no longer reads: " + ", ".join(stale)
                            if stale else ""))
    return out


def toml_page() -> str:
    """The scenario-file reference, generated from the loader's code."""
    groups = schema_rows()
    extra_rows = {k.split(".", 1)[1]: v for k, v in EXTRA_KEYS.items()}
    lines = ["# Scenario files (TOML)", "",
             "Every table and key a scenario file may hold, with its type, default and unit. "
             "The keys, types and defaults are read from the loader's code (`jaxne/scenarios/`) "
             "when the site is built (`docs/gen_reference.py`), so this page lists exactly what "
             "`jaxne.scenarios.load` accepts; an unknown key is an error that names it.", "",
             "A file starts from another with `[scenario] extends = \"NAME\"`; any key can be "
             "set from the command line with `--set TABLE.KEY=VALUE` (a TOML value) and from "
             "Python with `jaxne.scenarios.load(name, {\"TABLE.KEY\": value})`. For "
             "`kind = \"python\"` only the tables of every scenario apply ("
             + ", ".join(f"`[{t}]`" for tables, rows in groups for t in tables
                         if not all(r["usv_only"] for r in rows)) + "), "
             "and an absent key keeps the value of the `jaxne.Problem` the build function "
             "returns. See [your game in the loop](../tutorials/your-loop.md) for a "
             "`kind = \"python\"` file and `jaxne/scenarios/usv-paper.toml` for a whole "
             "`usv-confrontation` one.", ""]
    common = [(t, rows) for t, rows in groups if not all(r["usv_only"] for r in rows)]
    usv = [(t, rows) for t, rows in groups if all(r["usv_only"] for r in rows)]
    for title, part in (("Tables of every scenario", common),
                        ('Tables of `kind = "usv-confrontation"`', usv)):
        lines += [f"## {title}", ""]
        for tables, rows in part:
            if tables == ["scenario"]:
                rows = rows + [dict(key=k, type=v[2]["type"], default=v[2]["default"], unit=v[0],
                                    meaning=v[1], usv_only=False) for k, v in extra_rows.items()]
            head = " and ".join(f"`[{t}]`" for t in tables)
            lines += [f"### {head}", "", "| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
            for r in rows:
                unit = r["unit"] or ""
                lines.append(f"| `{r['key']}` | {r['type']} | {r['default'].replace('|', '/')} | {unit} | "
                             f"{r['meaning'].replace('|', '/')} |")
            lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- trajectory.nc


def trajectory_variables() -> dict[str, tuple[tuple[str, ...], str]]:
    """``{variable: (dimensions, long name)}`` of ``trajectory.nc``, from ``jaxne/_trajectory.py``'s
    ``_FIELDS`` (the loop state, saved over time) and ``_OUTPUTS`` tables (read with ast)."""
    tree = _module_ast(PACKAGE / "_trajectory.py")
    tables = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name) \
                and node.targets[0].id in ("_FIELDS", "_OUTPUTS"):
            tables[node.targets[0].id] = ast.literal_eval(node.value)
    out = {k: (("time",) + v[0], v[1]) for k, v in tables["_FIELDS"].items()}
    out.update({k: (v[0], v[1]) for k, v in tables["_OUTPUTS"].items()})
    return out


def trajectory_block() -> str:
    rows = ["| variable | dimensions | what it is |", "|---|---|---|"]
    rows += [f"| `{k}` | {', '.join(d)} | {name} |" for k, (d, name) in trajectory_variables().items()]
    return "\n".join(rows) + "\n"


# ----------------------------------------------------------------------------- pages and blocks


def pages() -> dict[str, str]:
    """Every generated page: ``{path under docs/: Markdown}``."""
    out = api_pages()
    out["reference/toml.md"] = toml_page()
    out["reference/cli.md"] = cli_page()
    return out


MARK = re.compile(r"(?<!`)<!-- ([\w.-]+) -->(.*?)<!-- /\1 -->", re.S)  # not a mark quoted in code
FAULTS_START, FAULTS_END = "## What you see on bad input and faults", "\n## "


def blocks(text: str) -> dict[str, str]:
    """``{mark: content}`` of the ``<!-- MARK -->`` ... ``<!-- /MARK -->`` blocks of ``text``."""
    return {m.group(1): m.group(2) for m in MARK.finditer(text)}


def readme_faults(text: str) -> str | None:
    """The README's fault table (its rows), or None when the README has none."""
    if FAULTS_START not in text:
        return None
    section = text.split(FAULTS_START, 1)[1].split(FAULTS_END, 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("|")]
    return "\n" + "\n".join(rows) + "\n\n" if rows else None


def doc_pages() -> list[pathlib.Path]:
    return sorted(p for p in DOCS.rglob("*.md"))


def readme_blocks(readme: pathlib.Path = ROOT / "README.md") -> dict[str, str]:
    """The README's blocks the docs pages share: its marked blocks, and its fault table under
    the mark ``faults``."""
    text = readme.read_text()
    out = blocks(text)
    faults = readme_faults(text)
    if faults is not None:
        out["faults"] = faults
    return out


def write_block(path: pathlib.Path, mark: str, content: str) -> bool:
    """Put ``content`` between every pair of ``path``'s ``<!-- MARK -->`` and ``<!-- /MARK -->``
    marks (the marks stay); False when it has none."""
    text = path.read_text()
    start, end = f"<!-- {mark} -->", f"<!-- /{mark} -->"
    new, count = re.subn(r"(?<!`)" + re.escape(start) + r".*?" + re.escape(end),
                         lambda m: start + content + end, text, flags=re.S)
    if count and new != text:
        path.write_text(new)
    return bool(count)


def generated_blocks() -> dict[str, str]:
    """The blocks of the hand-written pages that are generated from the code."""
    return {"trajectory-variables": "\n" + trajectory_block()}


def sync(readme: pathlib.Path = ROOT / "README.md") -> list[str]:
    """Write every README block (while the README has it) and every generated block into the
    docs pages with the same marks; returns what was written where."""
    written = []
    for mark, content in {**readme_blocks(readme), **generated_blocks()}.items():
        for page in doc_pages():
            if write_block(page, mark, content):
                written.append(f"{page.relative_to(ROOT)} <- {mark}")
    return written


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, help="write the generated pages under this folder")
    ap.add_argument("--sync", action="store_true",
                    help="write the README's generated blocks and fault table, and the blocks "
                    "generated from the code, into the docs pages that hold their marks")
    args = ap.parse_args(argv)
    if args.sync:
        print("\n".join(sync()) or "no docs page holds a block's marks")
    if args.out:
        for rel, text in pages().items():
            p = args.out / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text)
            print("wrote", p)


if __name__ == "__main__":
    main()
