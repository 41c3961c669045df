"""The game side: the reference NE (:func:`solve_ne`), what certifies it (:func:`certify`), the
paper's Assumptions 1-4 checked with their numbers (:func:`check_assumptions`), and Theorem 1's
sufficient gain bounds (:func:`gain_bounds`).

The oracle solves convex KKT programmes on cvxpy + clarabel (an active-set method first for
quadratic games); the certificate says how far its verdict reaches (``scope``: exact for a
quadratic game, proved from the cost's jaxpr; "global" for another cost only when its
convexity is proved from the jaxpr too and the sampled checks agree; "local" otherwise).
Nothing here simulates.
"""

from ._assumptions import check_assumptions as check_assumptions
from ._assumptions import slater_margins as slater_margins
from ._certificate import Certificate as Certificate
from ._certificate import certify as certify
from ._oracle import NEResult as NEResult
from ._oracle import solve_ne as solve_ne
from ._qp import CLARABEL_SETTINGS as CLARABEL_SETTINGS
from ._theory import gain_bounds as gain_bounds

__all__ = ["Certificate", "NEResult", "check_assumptions", "certify", "gain_bounds", "solve_ne"]
