"""The batch layer the verbs share (Monte Carlo, sweeps, tuning): what each sample draws
(:func:`sample_batch`, within an :class:`MCConfig`), what every sampled rollout of a problem
shares and the batched rollout on the problem's own solver (:class:`Batch`), how a study is
chunked, resumed and spread over devices or an executor (:class:`StudyOptions`), and a batch's
results (:class:`MCResult`). The verbs (:func:`jaxne.montecarlo.montecarlo`,
:func:`jaxne.sweeps.sweep`, :func:`jaxne.tune.tune`) are built on them, and so can a user's own
study be::

    t1 = 10.0
    b = jaxne.batch.Batch.of(problem, t1)            # the loop, y0, the NE, the save grid
    dists, mus = jaxne.batch.sample_batch(problem, jax.random.PRNGKey(0), np.arange(64), t1)
    out = b.rollout(problem.gains, dists, mus)       # out["error"]: (64, T) relative errors
"""

from ._draws import MCConfig as MCConfig
from ._draws import sample_batch as sample_batch
from ._options import StudyOptions as StudyOptions
from ._rollout import Batch as Batch
from ._stats import MCResult as MCResult

__all__ = ["Batch", "MCConfig", "MCResult", "StudyOptions", "sample_batch"]
