"""jaxne: distributed NE seeking in coalition games among uncertain Euler-Lagrange agents.

The public API is what this module and its public subpackages list in ``__all__`` (the API
reference documents exactly that list; ``docs/architecture.md`` maps the private modules
behind it). Subpackages load on first use (``jaxne.montecarlo``, ``jaxne.tune``, ...), so that
``import jaxne`` does not load matplotlib, optax or cvxpy.

Importing jaxne enables JAX's float64 mode (``jax_enable_x64``): the oracle, the certificates
and the closed loop all need it (in float32 the stiff closed loop takes 100x more steps and
gradients through it turn to NaN; certificates promise residuals of 1e-8). This is the one
place the flag is set; set ``JAXNE_NO_X64=1`` before importing to leave JAX's default alone.
"""

import os as _os

import jax as _jax

if not _os.environ.get("JAXNE_NO_X64"):
    _jax.config.update("jax_enable_x64", True)

from . import disturbances as disturbances  # noqa: E402
from . import dynamics as dynamics  # noqa: E402
from . import equilibrium as equilibrium  # noqa: E402
from . import errors as errors  # noqa: E402
from . import metrics as metrics  # noqa: E402
from . import plants as plants  # noqa: E402
from . import scenarios as scenarios  # noqa: E402
from . import trig as trig  # noqa: E402
from ._game import CoalitionGame as CoalitionGame  # noqa: E402
from ._graphs import Graph as Graph  # noqa: E402
from ._integrate import Substepped as Substepped  # noqa: E402
from ._integrate import rollout as rollout  # noqa: E402
from ._options import SimulationOptions as SimulationOptions  # noqa: E402
from ._problem import Problem as Problem  # noqa: E402
from ._problem import Scene as Scene  # noqa: E402
from ._problem import simulate as simulate  # noqa: E402
from ._trajectory import Trajectory as Trajectory  # noqa: E402
from ._trajectory import load_trajectory as load_trajectory  # noqa: E402
from ._version import __version__ as __version__  # noqa: E402
from .dynamics import Actuators as Actuators  # noqa: E402
from .dynamics import ClosedLoop as ClosedLoop  # noqa: E402
from .dynamics import Communication as Communication  # noqa: E402
from .dynamics import Control as Control  # noqa: E402
from .dynamics import Gains as Gains  # noqa: E402
from .dynamics import LoopOptions as LoopOptions  # noqa: E402
from .dynamics import LoopState as LoopState  # noqa: E402
from .dynamics import Realism as Realism  # noqa: E402
from .dynamics import Sensing as Sensing  # noqa: E402
from .equilibrium import Certificate as Certificate  # noqa: E402
from .equilibrium import NEResult as NEResult  # noqa: E402
from .equilibrium import certify as certify  # noqa: E402
from .equilibrium import check_assumptions as check_assumptions  # noqa: E402
from .equilibrium import gain_bounds as gain_bounds  # noqa: E402
from .equilibrium import solve_ne as solve_ne  # noqa: E402
from .errors import JaxneError as JaxneError  # noqa: E402

#: The public subpackages loaded on first use (each lists its own public names in ``__all__``).
_LAZY = ("batch", "figures", "io", "montecarlo", "random_games", "run", "runtime", "sweeps", "tune")

__all__ = [
    # the game and its equilibrium
    "CoalitionGame", "Graph", "solve_ne", "NEResult", "certify", "Certificate",
    "check_assumptions", "gain_bounds",
    # the closed loop and its rollout
    "Problem", "Scene", "ClosedLoop", "LoopState", "Gains", "LoopOptions", "Realism",
    "Actuators", "Communication", "Control", "Sensing", "SimulationOptions", "Substepped",
    "rollout", "simulate", "Trajectory", "JaxneError",
    # subpackages
    "disturbances", "dynamics", "equilibrium", "errors", "metrics", "plants", "scenarios", "trig",
    *_LAZY,
]

#: Old module names (before the layout of docs/architecture.md) -> where their public names live.
_MOVED = {"theory": "equilibrium", "assumptions": "equilibrium", "oracle": "equilibrium",
          "certificate": "equilibrium", "results": "jaxne", "plots": "figures"}


def __getattr__(name: str):
    """The lazy subpackages on first use (``jaxne.montecarlo.montecarlo``, ``jaxne.tune.tune``,
    ...), and the first release's module names with a deprecation warning."""
    import importlib

    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    if name in _MOVED:
        import warnings

        home = _MOVED[name]
        warnings.warn(f"jaxne.{name} is deprecated: its public names are in "
                      f"{'jaxne' if home == 'jaxne' else 'jaxne.' + home}", DeprecationWarning,
                      stacklevel=2)
        return importlib.import_module(f".{home}", __name__) if home != "jaxne" else _self()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _self():
    import sys

    return sys.modules[__name__]
