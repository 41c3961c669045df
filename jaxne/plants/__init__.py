"""Euler-Lagrange plants: the interface (regressor by autodiff), the USV and a two-link arm."""

from .arm import TwoLinkArm as TwoLinkArm
from .arm import arm_parameters as arm_parameters
from .base import ELPlant as ELPlant
from .usv import TABLE_I as TABLE_I
from .usv import TABLE_I_PRINTED as TABLE_I_PRINTED
from .usv import USV3DOF as USV3DOF

__all__ = ["ELPlant", "TABLE_I", "TwoLinkArm", "USV3DOF"]
