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

from .loss import (
                   HELDOUT_OFFSET,
                   PART_NAMES,
                   VALIDATION_OFFSET,
                   BatchLoss,
                   DefaultLoss,
                   default_loss,
                   evaluate_gains,
                   loss_and_gradient,
                   loss_parts,
                   training_loss,
                   with_parameters,
)
from .pareto import front_loss, pareto
from .sensitivity import COLUMNS, PARAMETER_NAMES, PartsAndPeak, sensitivity
from .train import PEAK_SLACK, TuneResult, default_optimizer, tune

__all__ = ["PEAK_SLACK", "BatchLoss", "COLUMNS", "DefaultLoss", "HELDOUT_OFFSET",
           "PARAMETER_NAMES",
           "PART_NAMES", "PartsAndPeak", "TuneResult", "VALIDATION_OFFSET", "default_loss",
           "default_optimizer",
           "evaluate_gains", "front_loss", "loss_and_gradient", "loss_parts", "pareto",
           "sensitivity", "training_loss", "tune", "with_parameters"]
