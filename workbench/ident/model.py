"""Grey-box models for the model-versus-measurement loop.

A :class:`GreyBoxModel` is declared by a few CasADi functions: the state derivative
``f(X, u, p, theta)``, the measured outputs ``h(X, p, theta)``, the names of states,
inputs and outputs, the nominal parameters ``p`` and the effect parameters ``theta``
(the points where effects enter). :func:`pendulum_model` declares the paper's pendulum
on the velocity-controlled carriage (5) with any set of effects of
:mod:`workbench.model.effects`, built on :func:`workbench.model.symbolic.rhs` and
:func:`workbench.model.symbolic.joint_torque` (no second copy of the equations).

:func:`point_mass_equivalent` maps a physical pendulum (mass, centre-of-mass distance,
inertia) onto the point-mass model through its effective length.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca

from workbench.errors import ParameterError
from workbench.model.effects import get_effect
from workbench.model.params import PARAM_NAMES, Parameters
from workbench.model.symbolic import (
    STATE_NAMES, disturbance_acceleration, joint_torque, rhs, symbols,
)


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


def pendulum_model(effect_names) -> GreyBoxModel:
    """The pendulum (5) with the given effects, as a :class:`GreyBoxModel`.

    Parameters
    ----------
    effect_names : iterable of str
        Registered effects; each enters at its entry point (joint torque, nominal
        parameters, input path with its own states, input signal, measurement).

    Returns
    -------
    GreyBoxModel
        States ``[alpha, alpha_dot, x, x_dot]`` plus the effects' own states,
        input ``u``, outputs ``[alpha, x]`` as measured.
    """
    return _pendulum_model(tuple(effect_names))


@lru_cache(maxsize=None)
def _pendulum_model(names: tuple[str, ...]) -> GreyBoxModel:
    effs = [get_effect(n) for n in names]
    s = symbols()
    layout = tuple((n, ps.name) for n, e in zip(names, effs) for ps in e.params)
    theta = ca.SX.sym("theta", len(layout))

    def th(name):
        return {pn: theta[i] for i, (en, pn) in enumerate(layout) if en == name}

    n_extra = sum(e.n_states for e in effs)
    z = ca.SX.sym("z", n_extra)
    X4 = s.X
    Xa = ca.vertcat(X4, z)
    pd = {n: s.p[i] for i, n in enumerate(PARAM_NAMES)}
    for n, e in zip(names, effs):
        if e.entry == "parameters":
            pd = e.modify_params(pd, th(n))
    p_eff = ca.vertcat(*[pd[n] for n in PARAM_NAMES])
    # joint torques through the shared symbolic function (it skips other entries)
    tau = joint_torque(names)(s.alpha, s.alpha_dot, theta)
    u_eff = s.u
    zdots = []
    k = 0
    for n, e in zip(names, effs):
        if e.entry == "command":
            zk = z[k:k + e.n_states]
            u_eff, zd = e.command(u_eff, X4, zk, pd, th(n))
            zdots.append(zd)
            k += e.n_states
    xdot4 = rhs()(X4, u_eff, disturbance_acceleration()(tau, p_eff), p_eff)
    xdot = ca.vertcat(xdot4, *zdots) if zdots else xdot4
    al, xx = s.alpha, s.x
    for n, e in zip(names, effs):
        if e.entry == "measurement":
            al, xx = e.measure(al, xx, th(n))
    f = ca.Function("f", [Xa, s.u, s.p, theta], [xdot], ["X", "u", "p", "theta"], ["Xdot"])
    h = ca.Function("h", [Xa, s.p, theta], [ca.vertcat(al, xx)], ["X", "p", "theta"], ["y"])
    shift = [i for i, (en, pn) in enumerate(layout) if get_effect(en).entry == "input_signal"]
    if len(shift) > 1:
        raise ParameterError(f"at most one input time shift per model; got "
                             f"{[layout[i] for i in shift]}")
    extra_names = tuple(f"{n}.z{j}" for n, e in zip(names, effs) for j in range(e.n_states))
    return GreyBoxModel(f=f, h=h, state_names=STATE_NAMES + extra_names, input_names=("u",),
                        output_names=("alpha", "x"), param_names=PARAM_NAMES,
                        theta_layout=layout, shift_index=shift[0] if shift else None,
                        effects=names)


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
