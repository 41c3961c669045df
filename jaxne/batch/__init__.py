"""The batch layer the verbs share (Monte Carlo, sweeps, tuning): what each sample draws, the
batched rollout on the problem's own solver, the device mesh, and a batch's results.

Every name here is public; the verbs (:func:`jaxne.montecarlo.montecarlo`,
:func:`jaxne.sweeps.sweep`, :func:`jaxne.tune.tune`) are built on them, and so can a user's own
study be::

    cfg, t1 = jaxne.batch.MCConfig(), 10.0
    loop, y0, x_star = jaxne.batch.setup(problem, t1, cfg, jaxne.solve_ne(problem.game).x)
    dists, mus = jaxne.batch.sample_batch(problem, key, np.arange(64), t1, cfg)
    out = jaxne.batch.batch_rollout(loop, y0, x_star, problem.gains, dists, mus,
                                    np.linspace(0.0, t1, 21), t1, problem.options)
"""

from ._draws import MCConfig as MCConfig
from ._draws import sample_batch as sample_batch
from ._options import StudyOptions as StudyOptions
from ._rollout import batch_rollout as batch_rollout
from ._rollout import setup as setup
from ._stats import MCResult as MCResult

__all__ = ["MCConfig", "MCResult", "StudyOptions", "batch_rollout", "sample_batch", "setup"]
