"""Model: the symbolic CasADi model, the parameter set and the physical-effect library."""

from workbench.model.effects import DEFAULT_LIBRARY, Effect, EffectLibrary
from workbench.model.params import PARAM_NAMES, Parameters, load_params
from workbench.model.symbolic import (
    STATE_NAMES, STATE_UNITS, joint_torque, output, plant_rhs, quasi_linear, rhs, si,
)

__all__ = ["DEFAULT_LIBRARY", "Effect", "EffectLibrary", "PARAM_NAMES", "Parameters",
           "STATE_NAMES", "STATE_UNITS", "joint_torque", "load_params", "output",
           "plant_rhs", "quasi_linear", "rhs", "si"]
