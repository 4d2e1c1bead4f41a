"""Grey-box models for the model-versus-measurement loop.

A :class:`GreyBoxModel` is declared by a few CasADi functions: the state derivative
``f(X, u, p, theta)``, the measured outputs ``h(X, p, theta)``, the names of states,
inputs and outputs, the nominal parameters ``p`` and the effect parameters ``theta``
(the points where effects enter). :func:`pendulum_model` declares the paper's pendulum
on the velocity-controlled carriage (5) with any set of effects of
:mod:`workbench.model.effects`; it wraps the one plant declaration
:func:`workbench.model.plant.plant` that the simulated rig uses too.

:func:`point_mass_equivalent` maps a physical pendulum (mass, centre-of-mass distance,
inertia) onto the point-mass model through its effective length.
"""

from __future__ import annotations

from collections.abc import Iterable

import math
from dataclasses import dataclass, field
import threading
from functools import lru_cache

import casadi as ca

from workbench.errors import ParameterError
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import PARAM_NAMES, Parameters
from workbench.model.plant import plant


@dataclass(frozen=True)
class GreyBoxModel:
    """A model declared in CasADi.

    Attributes
    ----------
    f : casadi.Function
        ``(X[nx], u, p[np], theta[nth]) -> Xdot[nx]``.
    h : casadi.Function
        ``(X[nx], p[np], theta[nth]) -> y[ny]``, the measured outputs.
    state_names, input_names, output_names, param_names : tuple of str
    theta_layout : tuple of (str, str)
        ``(effect, parameter)`` of every entry of ``theta``.
    shift_index : int or None
        Index into ``theta`` of an input time shift [s] (dead time) the simulator
        applies to the sampled input; None if the model has none.
    effects : tuple of str
        Effect names in the model.
    max_step : float or None
        Largest Runge-Kutta sub-step [s] its effects need (the smallest ``max_step`` of
        :class:`workbench.model.effects.Effect`); None: one step per sample will do.
    library : EffectLibrary
        The library its effects come from.
    """

    f: ca.Function
    h: ca.Function
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    param_names: tuple[str, ...]
    theta_layout: tuple[tuple[str, str], ...]
    shift_index: int | None = None
    effects: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default_factory=tuple)
    max_step: float | None = None
    library: EffectLibrary = field(default=DEFAULT_LIBRARY, compare=False, repr=False)

    def substeps(self, dt: float) -> int:
        """Runge-Kutta sub-steps per sample interval ``dt`` [s]: 1, or enough that none
        is longer than :attr:`max_step`."""
        if self.max_step is None:
            return 1
        return max(1, math.ceil(dt / self.max_step * (1 - 1e-9)))

    @property
    def nx(self) -> int:
        return len(self.state_names)

    @property
    def ny(self) -> int:
        return len(self.output_names)

    def theta_index(self, effect: str, param: str) -> int:
        """Position of an effect parameter in ``theta``."""
        try:
            return self.theta_layout.index((effect, param))
        except ValueError:
            raise ParameterError(f"{effect}.{param} is not a parameter of this model "
                                 f"(effects {list(self.effects)})") from None


def pendulum_model(effect_names: Iterable[str],
                   library: EffectLibrary = DEFAULT_LIBRARY) -> GreyBoxModel:
    """The pendulum (5) with the given effects, as a :class:`GreyBoxModel`.

    Parameters
    ----------
    effect_names : iterable of str
        Effects of ``library``; each enters at its entry point (joint torque, nominal
        parameters, input path with its own states, input signal, measurement).
    library : EffectLibrary
        Where the effects are looked up (e.g. ``params.library``).

    Returns
    -------
    GreyBoxModel
        States ``[alpha, alpha_dot, x, x_dot]`` plus the effects' own states,
        input ``u``, outputs ``[alpha, x]`` as measured.
    """
    return _pendulum_model(tuple(effect_names), library)


def _pendulum_model(names: tuple[str, ...], library: EffectLibrary) -> GreyBoxModel:
    # one build per effect set, also when the ranking's threads ask at once
    with _BUILD_LOCK:
        return _built_model(names, library)


_BUILD_LOCK = threading.Lock()


@lru_cache(maxsize=None)
def _built_model(names: tuple[str, ...], library: EffectLibrary) -> GreyBoxModel:
    # the one plant declaration (workbench.model.plant) serves the rig and identification
    pl = plant(names, library)
    steps = [library.get(n).max_step for n in names if library.get(n).max_step is not None]
    return GreyBoxModel(f=pl.f, h=pl.h, state_names=pl.state_names, input_names=("u",),
                        output_names=("alpha", "x"), param_names=PARAM_NAMES,
                        theta_layout=pl.theta_layout, shift_index=pl.shift_index,
                        effects=names, max_step=min(steps) if steps else None,
                        library=library)


def point_mass_equivalent(m_p: float, l_c: float, inertia_cm: float) -> dict[str, float]:
    """Point-mass pendulum equivalent to a physical pendulum.

    A rigid arm of mass ``m_p`` with its centre of mass at ``l_c`` from the pivot and
    inertia ``inertia_cm`` about the centre of mass has ``J = m_p l_c^2 + I`` about the
    pivot; ``J alpha'' = m_p l_c (g sin(alpha) + cos(alpha) x'') - tau``. The point mass
    ``m`` at ``a`` obeys the same equation when ``a = J/(m_p l_c)`` and
    ``m = J/a^2`` (so ``m a^2 = J`` and ``m a = m_p l_c``).

    Parameters
    ----------
    m_p : float
        Mass of the arm [kg].
    l_c : float
        Pivot to centre of mass [m].
    inertia_cm : float
        Inertia about the centre of mass [kg m^2] (>= 0).

    Returns
    -------
    dict
        ``a`` [m], ``m`` [kg], ``J`` [kg m^2].
    """
    for name, v in (("m_p", m_p), ("l_c", l_c)):
        if not v > 0:
            raise ParameterError(f"{name} = {v!r} must be positive")
    if not inertia_cm >= 0:
        raise ParameterError(f"inertia_cm = {inertia_cm!r} kg m^2 must be >= 0")
    J = m_p * l_c ** 2 + inertia_cm
    a = J / (m_p * l_c)
    return {"a": a, "m": J / a ** 2, "J": J}


def physical_pendulum_params(m_p: float, l_c: float, inertia_cm: float, b: float | None = None,
                             g: float = 9.81, base: Parameters | None = None) -> Parameters:
    """A parameter set for a physical pendulum, optionally with viscous joint friction.

    Parameters
    ----------
    m_p, l_c, inertia_cm : float
        See :func:`point_mass_equivalent`.
    b : float, optional
        Viscous joint friction [N m s/rad]; the set's effects are then exactly
        ``joint_viscous`` (None: no effects).
    g : float
        Gravitational acceleration [m/s^2].
    base : Parameters, optional
        Set to start from (default: the built-in one).
    """
    pm = point_mass_equivalent(m_p, l_c, inertia_cm)
    base = Parameters.default() if base is None else base
    mapping = base.to_mapping()
    mapping["plant"].update(a=pm["a"], m=pm["m"], g=g)
    mapping["effects"] = {} if b is None else {"joint_viscous": {"b": b}}
    return Parameters.from_mapping(mapping, origin="physical pendulum")


__all__ = ["GreyBoxModel", "pendulum_model", "physical_pendulum_params",
           "point_mass_equivalent"]
