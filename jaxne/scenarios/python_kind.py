"""``[scenario] kind = "python"``: a user's function builds the :class:`jaxne.Problem`.

``build = "FILE.py:FUNCTION"``, ``FILE`` relative to the TOML file's folder. The file is
imported as a fresh module (its folder first on ``sys.path`` while it loads, so it may import
its neighbours), ``FUNCTION()`` is called with no arguments and must return a Problem.

The file runs inside jaxne: a ``sys.exit()`` while it is imported or built (``argparse``'s
``parse_args()`` reading jaxne's own command line exits so) is an error that names the file,
never a quiet exit with status 0; Ctrl-C goes through as Ctrl-C.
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

    file, sep, func = spec.rpartition(":")  # the last ':': a folder's name may hold one
    if not sep or not file.endswith(".py") or not func:
        fail("scenario.build", f"expected 'FILE.py:FUNCTION', got {spec!r}",
             'write build = "my_problem.py:build" (the file relative to this TOML file)')
    path = (pathlib.Path(folder) / file).resolve()
    if not path.is_file():
        fail("scenario.build", f"no file {path}", "give the .py file's path relative to the TOML file")
    code = path.read_bytes()
    digest = hashlib.sha256(code).hexdigest()
    mod_name = f"jaxne_user_{path.stem}_{digest[:12]}"
    module = sys.modules.get(mod_name)
    if module is None:
        module_spec = importlib.util.spec_from_file_location(mod_name, path)
        if module_spec is None or module_spec.loader is None:  # a link to a file not named .py
            fail("scenario.build", f"{path} is not a Python source file (no loader for it)",
                 "point build at a .py file")
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[mod_name] = module  # dataclasses (eqx.Module plants) look their module up
        sys.path.insert(0, str(path.parent))
        try:
            module_spec.loader.exec_module(module)
        except BaseException as exc:
            del sys.modules[mod_name]
            if isinstance(exc, SystemExit):
                raise _exited(exc, f"importing {path}") from None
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
    except SystemExit as exc:
        raise _exited(exc, f"{path}:{func}()") from None
    except JaxneError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise ValidationError(f"scenario.build: {file}:{func}() raised {type(exc).__name__}: "
                              f"{exc}. Fix: call it in Python to see the error") from exc
    if not isinstance(problem, Problem):
        fail("scenario.build", f"{file}:{func}() returned {type(problem).__name__}, not a jaxne.Problem",
             "return jaxne.Problem(game, plants, coalition_graphs, global_graph, x0, ...)")
    return problem, {"build": spec, "build_file": str(path), "build_sha256": digest}


def _exited(exc: SystemExit, where: str) -> ValidationError:
    """The error for a build file that called ``sys.exit`` (``exc``) while jaxne ran ``where``."""
    tb, frames = exc.__traceback__, []
    while tb is not None:
        frames.append(tb.tb_frame.f_code.co_filename)
        tb = tb.tb_next
    parsed = any(pathlib.Path(f).name == "argparse.py" for f in frames)
    why = (" from argparse (it parsed jaxne's own command line, sys.argv)" if parsed else "")
    return ValidationError(f"scenario.build: {where} called sys.exit({exc.code!r}){why}, so no "
                           "problem was built. Fix: a build file runs inside jaxne: return the "
                           "jaxne.Problem instead of exiting, and keep command-line parsing under "
                           "`if __name__ == \"__main__\":`")
