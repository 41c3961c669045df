"""``[scenario] kind = "python"``: a user's function builds the :class:`jaxne.Problem`.

``build = "FILE.py:FUNCTION"``, ``FILE`` relative to the TOML file's folder. The file is
imported as a fresh module (its folder first on ``sys.path`` while it loads, so it may import
its neighbours), ``FUNCTION()`` is called with no arguments and must return a Problem.
"""

from __future__ import annotations

import hashlib
import importlib.util
import pathlib
import sys

from ..errors import JaxneError, ValidationError, fail

__all__ = ["build_python"]


def build_python(spec: str, folder: pathlib.Path):
    """``(problem, source_info)`` from ``"FILE.py:FUNCTION"`` resolved against ``folder``."""
    from .._problem import Problem

    if spec.count(":") != 1 or not spec.split(":")[0].endswith(".py") or not spec.split(":")[1]:
        fail("scenario.build", f"expected 'FILE.py:FUNCTION', got {spec!r}",
             'write build = "my_problem.py:build" (the file relative to this TOML file)')
    file, func = spec.split(":")
    path = (pathlib.Path(folder) / file).resolve()
    if not path.is_file():
        fail("scenario.build", f"no file {path}", "give the .py file's path relative to the TOML file")
    code = path.read_bytes()
    digest = hashlib.sha256(code).hexdigest()
    mod_name = f"jaxne_user_{path.stem}_{digest[:12]}"
    module = sys.modules.get(mod_name)
    if module is None:
        module_spec = importlib.util.spec_from_file_location(mod_name, path)
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[mod_name] = module  # dataclasses (eqx.Module plants) look their module up
        sys.path.insert(0, str(path.parent))
        try:
            module_spec.loader.exec_module(module)
        except BaseException as exc:
            del sys.modules[mod_name]
            if isinstance(exc, JaxneError) or not isinstance(exc, Exception):
                raise
            raise ValidationError(f"scenario.build: importing {path} raised {type(exc).__name__}: "
                                  f"{exc}. Fix: run `python {path}` to see the error") from exc
        finally:
            sys.path.remove(str(path.parent))
    fn = getattr(module, func, None)
    if not callable(fn):
        names = sorted(k for k, v in vars(module).items() if callable(v) and not k.startswith("_"))
        fail("scenario.build", f"{path.name} has no function {func!r}", f"use one of {names}")
    try:
        problem = fn()
    except JaxneError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise ValidationError(f"scenario.build: {file}:{func}() raised {type(exc).__name__}: "
                              f"{exc}. Fix: call it in Python to see the error") from exc
    if not isinstance(problem, Problem):
        fail("scenario.build", f"{file}:{func}() returned {type(problem).__name__}, not a jaxne.Problem",
             "return jaxne.Problem(game, plants, coalition_graphs, global_graph, x0, ...)")
    return problem, {"build": spec, "build_file": str(path), "build_sha256": digest}
