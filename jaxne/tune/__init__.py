"""Gain tuning by gradient through differentiable rollouts (optax), validated on held-out seeds.

- :mod:`jaxne.tune.loss`: the fair default loss, :func:`evaluate_gains` (score any gain set on
  the held-out samples), the compiled training program;
- :mod:`jaxne.tune.train`: :func:`tune`, penalty training with validation selection under a
  peak-control limit, steps projected along the limit where it binds;
- :mod:`jaxne.tune.sensitivity`: :func:`sensitivity`, which parameter sets the pace;
- :mod:`jaxne.tune.pareto`: :func:`pareto`, tuned loss against peak-control limits.

Rollouts for training use the smooth sign ``tanh(e/epsilon)`` (``jnp.sign`` has zero
derivative and a jump's effect on a trajectory is missing from autodiff, diffrax issue 363);
every evaluation uses the exact sgn, on samples never trained on.
"""

from .loss import evaluate_gains as evaluate_gains
from .pareto import pareto as pareto
from .report import sensitivity_table as sensitivity_table
from .report import tune_and_report as tune_and_report
from .sensitivity import sensitivity as sensitivity
from .train import PEAK_SLACK as PEAK_SLACK
from .train import TuneResult as TuneResult
from .train import tune as tune

__all__ = ["PEAK_SLACK", "TuneResult", "evaluate_gains", "pareto", "sensitivity", "sensitivity_table", "tune",
           "tune_and_report"]
