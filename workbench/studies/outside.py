"""Effects the library does not have, for the truth simulator only.

They are a second library, :data:`OUTSIDE_LIBRARY`, never part of the default one (so
the diagnose loop never has them as candidates): :func:`workbench.studies.truth.truth_run`
gives the truth's parameter set the model's library with the one outside effect added
(``library.with_effects``), and the model's set keeps the library it had. They test the
verdict "something is missing that the library does not name". Each class carries its
truth value (``magnitudes``) and the kinds of run that excite it (``excited_in``), as the
library's effects do.

``carriage_ripple``
    a carriage force that ripples with the carriage position (cogging of a linear
    drive, a wavy rail): ``x'' = (u - x')/T1 + A sin(2 pi x / lam)``;
``belt_resonance``
    a compliant belt between the velocity-controlled motor and the carriage: the motor
    velocity ``v_m`` follows (3), the carriage is a lightly damped mass on a spring
    behind it, ``x'' = w^2 (x_m - x) + 2 zeta w (v_m - x')``, ``w = 2 pi f_r``;
``joint_cogging``
    a joint torque periodic in the angle (a magnetic encoder or a cable on the hub),
    ``tau = A sin(n alpha)`` with ``n = 6``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.errors import ParameterError
from workbench.model.effects import Effect, EffectLibrary, EffectParamSpec


class CarriageRipple(Effect):
    name = "carriage_ripple"
    meaning = "a carriage force periodic in the carriage position, A sin(2 pi x / lam)"
    entry = "command"
    needs = "input"
    params = (EffectParamSpec("A", 0.5, "m/s^2", 0.0, 100.0, "ripple acceleration"),
              EffectParamSpec("lam", 0.05, "m", 1e-3, 10.0, "ripple period along the rail"))
    null = {"A": 0.0}
    excited_in = ("hanging", "upright_none", "upright_observer")
    magnitudes = ({"A": 0.5, "lam": 0.05}, {"A": 0.5, "lam": 0.05})

    def command(self, u, X, z, p, theta):
        return u + p["T1"] * theta["A"] * ca.sin(2 * np.pi * X[2] / theta["lam"]), ca.SX(0, 1)


class BeltResonance(Effect):
    name = "belt_resonance"
    meaning = "a compliant belt between motor and carriage (resonance f_r, damping zeta)"
    entry = "command"
    needs = "input"
    n_states = 2  # motor velocity v_m, belt stretch x_m - x
    params = (EffectParamSpec("f_r", 8.0, "Hz", 0.5, 200.0, "belt resonance frequency"),
              EffectParamSpec("zeta", 0.1, "1", 1e-3, 2.0, "belt damping ratio"))
    # the balancing loop loses the pendulum behind this belt: open loop only
    excited_in = ("hanging",)
    magnitudes = ({"f_r": 8.0, "zeta": 0.1}, {"f_r": 8.0, "zeta": 0.1})

    def command(self, u, X, z, p, theta):
        w = 2 * np.pi * theta["f_r"]
        v_m, stretch = z[0], z[1]
        xdd = w ** 2 * stretch + 2 * theta["zeta"] * w * (v_m - X[3])
        zdot = ca.vertcat((u - v_m) / p["T1"], v_m - X[3])
        # the command of (3) that gives the carriage acceleration xdd
        return X[3] + p["T1"] * xdd, zdot


class JointCogging(Effect):
    name = "joint_cogging"
    meaning = "a joint torque periodic in the angle, A sin(6 alpha)"
    entry = "joint_torque"
    params = (EffectParamSpec("A", 0.003, "N m", 0.0, 1.0, "cogging torque amplitude"),)
    null = {"A": 0.0}
    excited_in = ("hanging", "freeswing")
    magnitudes = ({"A": 0.003}, {"A": 0.003})

    def joint_torque(self, alpha, alpha_dot, theta):
        return theta["A"] * ca.sin(6 * alpha)


#: the effects outside the default library
OUTSIDE_LIBRARY = EffectLibrary([CarriageRipple(), BeltResonance(), JointCogging()])

#: the outside effects, with their truth values (each class's clear magnitude, the one
#: value the calibration uses) and the kinds of run that excite them (``excited_in``)
OUTSIDE: dict[str, tuple[Effect, dict[str, float], tuple[str, ...]]] = {
    e.name: (e, e.test_values(0), e.excited_in) for e in OUTSIDE_LIBRARY.effects()}


def outside_effect(name: str) -> tuple[Effect, dict[str, float], tuple[str, ...]]:
    """``(effect, truth values, kinds that excite it)`` of an outside effect.

    Raises
    ------
    ParameterError
        Unknown name.
    """
    if name not in OUTSIDE:
        raise ParameterError(f"outside effect = {name!r}; expected one of {sorted(OUTSIDE)}")
    return OUTSIDE[name]


__all__ = ["OUTSIDE", "OUTSIDE_LIBRARY", "BeltResonance", "CarriageRipple", "JointCogging",
           "outside_effect"]
