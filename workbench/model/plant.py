"""The plant, declared once: the pendulum (5) with every entry point of the effect library.

:func:`plant` assembles the pendulum on the velocity-controlled carriage (5) with any
set of effects of an effect library (:mod:`workbench.model.effects`), each at its entry point:

``"joint_torque"``
    the torque tau enters (1) as tau_R = -tau/(m a^2);
``"parameters"``
    the nominal parameters of (5) as the effect changes them (e.g. T1, a);
``"command"``
    the input path from the commanded velocity to the velocity loop (3), with the
    effect's own states appended to ``[alpha, alpha_dot, x, x_dot]``;
``"input_signal"``
    a dead time d of the command; the ODE does not contain it, the simulators apply it
    (:attr:`Plant.shift_index` is its place in ``theta``): the simulated rig
    (:func:`workbench.sim.rig.plant_step`) integrates the ZOH input delayed exactly,
    the identification simulator (:mod:`workbench.ident.fitting.simulate`) the interval
    average of the delayed input;
``"measurement"``
    the sensors, ``y = [alpha_measured, x_measured]``.

The same :class:`Plant` serves the simulated rig (the truth of the closed loop) and the
grey-box identification (:func:`workbench.ident.fitting.model.pendulum_model` wraps it); the
controller and observer keep the nominal design model (5) without effects.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from collections.abc import Iterable

import casadi as ca

from workbench.errors import ParameterError
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import PARAM_NAMES
from workbench.model.symbolic import (
    STATE_NAMES, disturbance_acceleration, joint_torque, rhs, symbols,
)


@dataclass(frozen=True)
class Plant:
    """The plant with a set of effects, as named CasADi functions.

    Attributes
    ----------
    f : casadi.Function
        ``f(X[nx], u, p[7], theta[n_theta]) -> Xdot[nx]``: the state derivative; ``p`` the
        nominal parameters (:data:`~workbench.model.params.PARAM_NAMES`), modified inside
        by the ``"parameters"`` effects; ``u`` the command as it reaches the input path
        (after any dead time).
    h : casadi.Function
        ``h(X[nx], p, theta) -> y[2]``: the measured ``[alpha, x]`` (sensor effects).
    tau_R : casadi.Function
        ``tau_R(X[nx], p, theta) -> tau_R``: the joint torques as the disturbance
        acceleration of (5) [rad/s^2], with the effective parameters.
    effects : tuple of str
    state_names : tuple of str
        ``alpha, alpha_dot, x, x_dot`` then ``<effect>.z<j>`` for each effect state.
    theta_layout : tuple of (str, str)
        ``(effect, parameter)`` of every entry of ``theta``
        (same order as :func:`workbench.model.symbolic.effect_vector_layout`).
    shift_index : int or None
        Index into ``theta`` of the input dead time [s], None without one.
    """

    f: ca.Function
    h: ca.Function
    tau_R: ca.Function
    effects: tuple[str, ...]
    state_names: tuple[str, ...]
    theta_layout: tuple[tuple[str, str], ...]
    shift_index: int | None = None

    @property
    def nx(self) -> int:
        """Number of plant states (4 plus the effects' own)."""
        return len(self.state_names)

    @property
    def n_theta(self) -> int:
        return len(self.theta_layout)


def plant(effect_names: Iterable[str], library: EffectLibrary = DEFAULT_LIBRARY) -> Plant:
    """The pendulum (5) with the given effects (cached per tuple of names and library).

    Parameters
    ----------
    effect_names : iterable of str
        Effects of ``library``, e.g. ``tuple(params.effects)``.
    library : EffectLibrary
        Where the effects are looked up (e.g. ``params.library``).

    Raises
    ------
    ParameterError
        An unknown effect, or more than one input dead time.
    """
    return _plant(tuple(effect_names), library)


@lru_cache(maxsize=None)
def _plant(names: tuple[str, ...], library: EffectLibrary) -> Plant:
    effs = [library.get(n) for n in names]
    s = symbols()
    layout = tuple((n, ps.name) for n, e in zip(names, effs) for ps in e.params)
    theta = ca.SX.sym("theta", len(layout))

    def th(name):
        return {pn: theta[i] for i, (en, pn) in enumerate(layout) if en == name}

    z = ca.SX.sym("z", sum(e.n_states for e in effs))
    X4 = s.X
    Xa = ca.vertcat(X4, z)
    pd = {n: s.p[i] for i, n in enumerate(PARAM_NAMES)}
    for n, e in zip(names, effs):
        if e.entry == "parameters":
            pd = e.modify_params(pd, th(n))
    p_eff = ca.vertcat(*[pd[n] for n in PARAM_NAMES])
    # joint torques through the shared symbolic function (it skips other entries)
    tau = joint_torque(names, library)(s.alpha, s.alpha_dot, theta)
    tau_R = disturbance_acceleration()(tau, p_eff)
    u_eff = s.u
    zdots = []
    k = 0
    for n, e in zip(names, effs):
        if e.entry == "command":
            zk = z[k:k + e.n_states]
            u_eff, zd = e.command(u_eff, X4, zk, pd, th(n))
            zdots.append(zd)
            k += e.n_states
    xdot4 = rhs()(X4, u_eff, tau_R, p_eff)
    xdot = ca.vertcat(xdot4, *zdots) if zdots else xdot4
    al, xx = s.alpha, s.x
    for n, e in zip(names, effs):
        if e.entry == "measurement":
            al, xx = e.measure(al, xx, th(n))
    f = ca.Function("f", [Xa, s.u, s.p, theta], [xdot], ["X", "u", "p", "theta"], ["Xdot"])
    h = ca.Function("h", [Xa, s.p, theta], [ca.vertcat(al, xx)], ["X", "p", "theta"], ["y"])
    tr = ca.Function("tau_R", [Xa, s.p, theta], [tau_R], ["X", "p", "theta"], ["tau_R"])
    shift = [i for i, (en, pn) in enumerate(layout) if library.get(en).entry == "input_signal"]
    if len(shift) > 1:
        raise ParameterError(f"at most one input time shift per model; got "
                             f"{[layout[i] for i in shift]}")
    extra = tuple(f"{n}.z{j}" for n, e in zip(names, effs) for j in range(e.n_states))
    return Plant(f=f, h=h, tau_R=tr, effects=names, state_names=STATE_NAMES + extra,
                 theta_layout=layout, shift_index=shift[0] if shift else None)


def rk4(f: ca.Function, X: ca.SX, u: ca.SX, p: ca.SX, theta: ca.SX, h: float | ca.SX,
        n_sub: int) -> ca.SX:
    """``n_sub`` classical Runge-Kutta steps of ``X' = f(X, u, p, theta)`` over ``h`` [s]
    with ``u`` held.

    The one integration rule of the rig (:mod:`workbench.sim.rig`) and of identification
    (:mod:`workbench.ident.fitting.simulate`), so the two differ only where a model does.

    Parameters
    ----------
    f : casadi.Function
        The plant's right-hand side ``f(X, u, p, theta)``.
    X : casadi.SX, shape (nx,)
        State at the start of the step.
    u : casadi.SX
        Held input [m/s].
    p : casadi.SX, shape (n_p,)
        Nominal parameters.
    theta : casadi.SX, shape (n_theta,)
        Effect parameters.
    h : float or casadi.SX
        Step length [s] (symbolic for a switching instant).
    n_sub : int
        Sub-steps.

    Returns
    -------
    casadi.SX, shape (nx,)
        State at the end of the step.
    """
    hs = h / n_sub
    for _ in range(n_sub):
        k1 = f(X, u, p, theta)
        k2 = f(X + hs / 2 * k1, u, p, theta)
        k3 = f(X + hs / 2 * k2, u, p, theta)
        k4 = f(X + hs * k3, u, p, theta)
        X = X + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return X


__all__ = ["Plant", "plant", "rk4"]
