"""Gain tuning by gradient through differentiable rollouts (optax), validated on held-out seeds.

- :mod:`jaxne.tune._options`: :class:`TuneOptions`, the numerical choices of a tuning run;
- :mod:`jaxne.tune._loss`: the fair default loss, :func:`evaluate_gains` (score any gain set on
  the held-out samples), the compiled training program;
- :mod:`jaxne.tune._train`: :func:`tune`, penalty training with validation selection under a
  peak-control limit, steps projected along the limit where it binds
  (:mod:`jaxne.tune._projection`);
- :mod:`jaxne.tune._sensitivity`: :func:`sensitivity`, which parameter sets the pace;
- :mod:`jaxne.tune._pareto`: :func:`pareto`, tuned loss against peak-control limits;
- the verb ``jaxne tune``: :func:`compute` (a :class:`TuneStudy`, nothing written),
  :func:`write` (its files) and :meth:`TuneStudy.table` (what the command line prints).

Rollouts for training use the smooth sign ``tanh(e/epsilon)`` (``jnp.sign`` has zero
derivative and a jump's effect on a trajectory is missing from autodiff, diffrax issue 363);
every evaluation uses the exact sgn, on samples never trained on.
"""

from ._loss import evaluate_gains as evaluate_gains
from ._options import TuneOptions as TuneOptions
from ._pareto import pareto as pareto
from ._report import write as write
from ._sensitivity import sensitivity as sensitivity
from ._study import TuneStudy as TuneStudy
from ._study import compute as compute
from ._table import sensitivity_table as sensitivity_table
from ._table import table as table
from ._train import PEAK_SLACK as PEAK_SLACK
from ._train import TuneResult as TuneResult
from ._train import tune as tune

__all__ = ["TuneOptions", "TuneResult", "TuneStudy", "compute", "evaluate_gains", "pareto",
           "sensitivity", "tune", "write"]
