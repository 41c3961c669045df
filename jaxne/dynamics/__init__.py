"""The closed loop, one module per equation block of the paper (Section IV-A).

Public: the assembled loop (:class:`ClosedLoop`), its state, gains, outputs and options. The
equation blocks live in modules named after what they do, each with the paper's label in its
docstring (``controller``: EL_controller; ``auxiliary``: AuxSys; ``multipliers``: LagMulti;
``gradient_tracking``: TrackGrad; ``action_estimation``: EstAct), importable from there.
"""

from .action_estimation import estimate_actions as estimate_actions
from .auxiliary import ne_seeking_auxiliary as ne_seeking_auxiliary
from .closed_loop import ClosedLoop as ClosedLoop
from .closed_loop import LoopOutputs as LoopOutputs
from .closed_loop import stack_plants as stack_plants
from .controller import adaptive_el_controller as adaptive_el_controller
from .gradient_tracking import track_coalition_gradient as track_coalition_gradient
from .multipliers import coupling_multiplier_consensus as coupling_multiplier_consensus
from .multipliers import local_multiplier_flow as local_multiplier_flow
from .options import LoopOptions as LoopOptions
from .realism import Actuators as Actuators
from .realism import Communication as Communication
from .realism import Control as Control
from .realism import Realism as Realism
from .realism import Sensing as Sensing
from .state import GAIN_NAMES as GAIN_NAMES
from .state import LOOP_FACTOR_NAMES as LOOP_FACTOR_NAMES
from .state import PAPER_GAIN_NAMES as PAPER_GAIN_NAMES
from .state import FactoredGains as FactoredGains
from .state import Gains as Gains
from .state import LoopState as LoopState

__all__ = ["Actuators", "ClosedLoop", "Communication", "Control", "Gains", "LoopOptions", "LoopOutputs",
           "LoopState", "Realism", "Sensing"]
