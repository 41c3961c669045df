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


def test_every_public_object_has_a_docstring():
    missing = [name for name, obj in _public() if not (inspect.getdoc(obj) or "").strip()]
    assert not missing, missing


def test_readme_game_snippets_run():
    """The README's Python code of "A game in a few lines" and "Problems, rollouts and your own
    scenarios", run as written: the loop reaches the NE and the gradient is finite."""
    import pathlib
    import re

    import numpy as np

    text = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = text[text.index("## A game in a few lines"):text.index("## What you see on bad input")]
    code = "\n".join(re.findall(r"```python\n(.*?)```", section, re.S))
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    traj, ne, grad = scope["traj"], scope["ne"], np.asarray(scope["grad"])
    assert ne.certificate.ok(1e-8, 1e-7)
    assert traj.status == "ok" and float(traj.error_to(ne.x)[-1]) < 1e-2
    assert grad.shape == (4,) and np.all(np.isfinite(grad)) and np.abs(grad).max() > 0
