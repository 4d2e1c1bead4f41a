"""Library of physical effects that can be part of the model.

An effect has a name, a one-line physical meaning, parameters with units, bounds and
defaults, and its CasADi term(s). The foundation provides the joint friction of the
paper's (2), split into its viscous and its dry (Coulomb, smoothed by tanh) part; the
model-versus-measurement loop adds further effects to the same registry.

A user adds an effect by subclassing :class:`Effect` and calling
:func:`register_effect`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca

from workbench.errors import ParameterError
from workbench.model.params import EffectParamSpec


@dataclass(frozen=True)
class Effect:
    """Base class of a physical effect.

    Subclasses set the class attributes and override the hook(s) of their entry point.
    Currently the entry point ``"joint_torque"`` is supported: the effect adds a torque
    ``tau`` [N m] that opposes the pendulum motion in (1).
    """

    name: ClassVar[str] = ""
    meaning: ClassVar[str] = ""
    entry: ClassVar[str] = "joint_torque"
    params: ClassVar[tuple[EffectParamSpec, ...]] = ()

    def joint_torque(self, alpha: ca.SX, alpha_dot: ca.SX, theta: dict[str, ca.SX]) -> ca.SX:
        """Joint torque of the effect [N m] (positive opposes positive alpha_dot)."""
        return ca.SX(0)


class JointViscous(Effect):
    name = "joint_viscous"
    meaning = "viscous damping in the pendulum joint, tau = b * alpha_dot"
    params = (EffectParamSpec("b", 2e-3, "N m s/rad", 0.0, 10.0, "viscous friction coefficient"),)

    def joint_torque(self, alpha, alpha_dot, theta):
        return theta["b"] * alpha_dot


class JointCoulomb(Effect):
    name = "joint_coulomb"
    meaning = "dry (Coulomb) friction in the joint, smoothed: tau = m_R0 tanh(alpha_dot/epsilon)"
    params = (
        EffectParamSpec("m_R0", 1e-2, "N m", 0.0, 10.0, "amplitude of the dry friction torque"),
        EffectParamSpec("epsilon", 0.05, "rad/s", 1e-6, 10.0,
                        "steepness of the smoothed sign at alpha_dot = 0"),
    )

    def joint_torque(self, alpha, alpha_dot, theta):
        return theta["m_R0"] * ca.tanh(alpha_dot / theta["epsilon"])


_REGISTRY: dict[str, Effect] = {}


def register_effect(effect: Effect) -> Effect:
    """Add an effect instance to the library (its ``name`` must be new)."""
    if not effect.name:
        raise ParameterError(f"effect {effect!r} has no name")
    if effect.name in _REGISTRY and type(_REGISTRY[effect.name]) is not type(effect):
        raise ParameterError(f"an effect named {effect.name!r} is already registered")
    _REGISTRY[effect.name] = effect
    return effect


def get_effect(name: str) -> Effect:
    """The registered effect called ``name``.

    Raises
    ------
    ParameterError
        No such effect; the message lists the known ones.
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ParameterError(
            f"unknown effect {name!r}; known effects: {sorted(_REGISTRY)}") from None


def effect_names() -> list[str]:
    """Names of all registered effects."""
    return sorted(_REGISTRY)


for _e in (JointViscous(), JointCoulomb()):
    register_effect(_e)
