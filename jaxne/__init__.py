"""jaxne: distributed NE seeking in coalition games among uncertain Euler-Lagrange agents.

Importing jaxne enables JAX's float64 mode (``jax_enable_x64``): the oracle, the certificates
and the closed loop all need it (in float32 the stiff closed loop takes 100x more steps and
gradients through it turn to NaN; certificates promise residuals of 1e-8). This is the one
place the flag is set; set ``JAXNE_NO_X64=1`` before importing to leave JAX's default alone.
"""

import os as _os

import jax as _jax

if not _os.environ.get("JAXNE_NO_X64"):
    _jax.config.update("jax_enable_x64", True)

from . import assumptions as assumptions  # noqa: E402
from . import disturbances as disturbances  # noqa: E402
from . import dynamics as dynamics  # noqa: E402
from . import errors as errors  # noqa: E402
from . import metrics as metrics  # noqa: E402
from . import plants as plants  # noqa: E402
from . import results as results  # noqa: E402
from . import scenarios as scenarios  # noqa: E402
from . import theory as theory  # noqa: E402
from . import trig as trig  # noqa: E402
from .certificate import Certificate as Certificate  # noqa: E402
from .certificate import certify as certify  # noqa: E402
from .dynamics import Actuators as Actuators  # noqa: E402
from .dynamics import ClosedLoop as ClosedLoop  # noqa: E402
from .dynamics import Communication as Communication  # noqa: E402
from .dynamics import Control as Control  # noqa: E402
from .dynamics import Gains as Gains  # noqa: E402
from .dynamics import LoopOptions as LoopOptions  # noqa: E402
from .dynamics import LoopState as LoopState  # noqa: E402
from .dynamics import Realism as Realism  # noqa: E402
from .dynamics import Sensing as Sensing  # noqa: E402
from .errors import JaxneError as JaxneError  # noqa: E402
from .game import CoalitionGame as CoalitionGame  # noqa: E402
from .graphs import Graph as Graph  # noqa: E402
from .integrate import Substepped as Substepped  # noqa: E402
from .integrate import rollout as rollout  # noqa: E402
from .oracle import NEResult as NEResult  # noqa: E402
from .oracle import solve_ne as solve_ne  # noqa: E402
from .problem import Problem as Problem  # noqa: E402
from .problem import Scene as Scene  # noqa: E402
from .results import load_trajectory as load_trajectory  # noqa: E402
from .simulate import SimulationOptions as SimulationOptions  # noqa: E402
from .simulate import Trajectory as Trajectory  # noqa: E402
from .simulate import simulate as simulate  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "Actuators",
    "Certificate",
    "ClosedLoop",
    "CoalitionGame",
    "Communication",
    "Control",
    "Realism",
    "Sensing",
    "Gains",
    "Graph",
    "JaxneError",
    "LoopOptions",
    "LoopState",
    "NEResult",
    "Problem",
    "Scene",
    "SimulationOptions",
    "Substepped",
    "Trajectory",
    "assumptions",
    "certify",
    "disturbances",
    "dynamics",
    "errors",
    "load_trajectory",
    "metrics",
    "plants",
    "results",
    "rollout",
    "scenarios",
    "simulate",
    "solve_ne",
    "theory",
    "trig",
]


def __getattr__(name: str):
    """The other submodules on first use (``jaxne.montecarlo.montecarlo``, ``jaxne.tune.tune``,
    ``jaxne.random_games``, ...) without an ``import jaxne.NAME``: importing them all with
    jaxne would load matplotlib, optax and cvxpy for every ``import jaxne``."""
    import importlib
    import importlib.util

    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
