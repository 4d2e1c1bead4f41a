"""The symbolic pendulum model, declared once in CasADi.

State ``X = [alpha, alpha_dot, x, x_dot]`` (rad, rad/s, m, m/s), input ``u`` (the
commanded carriage velocity, m/s), disturbance acceleration ``tau_R = -tau/(m a^2)``
(rad/s^2), parameter vector ``p`` in the order :data:`~workbench.model.params.PARAM_NAMES`
(``g, a, m, T1, s_R, s_O, k_E``).

Exported :class:`casadi.Function` objects (all built once and cached):

``rhs(X, u, tau_R, p) -> Xdot``
    The nonlinear model (5), from the angular-momentum balance (1) and the velocity
    loop (3).
``output(X, p) -> y``
    The controlled output (4), ``y = x - a sin(alpha)``.
``disturbance_acceleration(tau, p) -> tau_R``
    The joint torque as the disturbance acceleration of (5), ``tau_R = -tau/(m a^2)``.
``quasi_linear(alpha, p) -> (A, b, e, c)``
    The exact quasi-linear form (6)-(10): ``Xdot = A(alpha) X + b(alpha) u + e tau_R``
    and ``y = c(alpha)^T X``, with ``si(alpha) = sin(alpha)/alpha`` evaluated exactly at
    ``alpha = 0``.
``si(alpha)``
    The function si with its removable singularity handled exactly (value and all
    derivatives).

:func:`plant_rhs` adds the torques of the physical effects in a parameter set (e.g.
the friction (2)) to (5); it is the "truth" of the simulated rig.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING
from collections.abc import Iterable

import casadi as ca
import numpy as np

from workbench.errors import ParameterError
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import PARAM_NAMES

if TYPE_CHECKING:      # annotations only
    from workbench.model.params import Parameters

STATE_NAMES: tuple[str, ...] = ("alpha", "alpha_dot", "x", "x_dot")
#: States of the combined state and disturbance observer (25): the plant states and the
#: disturbance acceleration tau_R = -tau/(m a^2) of (5), modelled as constant.
OBSERVER_STATES: tuple[str, ...] = STATE_NAMES + ("tau_R",)
#: Measured states, in the row order of the observer's C_O (and the column order of H_O).
MEASURED_STATES: tuple[str, str] = ("alpha", "x")
STATE_UNITS: tuple[str, ...] = ("rad", "rad/s", "m", "m/s")

# Below this |alpha| si uses its Taylor series (truncation error < 1e-26 there);
# above it sin(alpha)/alpha has full relative accuracy and so do its derivatives.
SI_SWITCH = 0.1


def si_expr(alpha: ca.SX | ca.MX) -> ca.SX | ca.MX:
    """si(alpha) = sin(alpha)/alpha as a CasADi expression, exact at alpha = 0.

    Parameters
    ----------
    alpha : casadi.SX or casadi.MX
        Angle [rad].

    Returns
    -------
    casadi.SX or casadi.MX
        si(alpha), with si(0) = 1, si'(0) = 0, si''(0) = -1/3.
    """
    a2 = alpha * alpha
    # Horner form of sum_k (-1)^k alpha^(2k) / (2k+1)!, k = 0..6
    taylor = 1 - a2 / 6 * (1 - a2 / 20 * (1 - a2 / 42 * (1 - a2 / 72 * (
        1 - a2 / 110 * (1 - a2 / 156)))))
    # if_else evaluates both branches, but wraps each in if_else_zero, so the
    # 0/0 of the unused branch at alpha = 0 never reaches the value or a derivative.
    return ca.if_else(ca.fabs(alpha) < SI_SWITCH, taylor, ca.sin(alpha) / alpha)


@dataclass(frozen=True)
class Symbols:
    """The CasADi symbols of the model (one set, shared by every derivation)."""

    alpha: ca.SX
    alpha_dot: ca.SX
    x: ca.SX
    x_dot: ca.SX
    X: ca.SX
    u: ca.SX
    tau_R: ca.SX
    p: ca.SX
    g: ca.SX
    a: ca.SX
    m: ca.SX
    T1: ca.SX
    s_R: ca.SX
    s_O: ca.SX
    k_E: ca.SX
    S: ca.SX  # placeholder for si(alpha) in the derivations
    C: ca.SX  # placeholder for cos(alpha) in the derivations



def observer_measurement_matrix() -> np.ndarray:
    """C_O of (25), shape (2, 5): picks :data:`MEASURED_STATES` from :data:`OBSERVER_STATES`.

    >>> observer_measurement_matrix()
    array([[1., 0., 0., 0., 0.],
           [0., 0., 1., 0., 0.]])
    """
    C = np.zeros((len(MEASURED_STATES), len(OBSERVER_STATES)))
    for row, name in enumerate(MEASURED_STATES):
        C[row, OBSERVER_STATES.index(name)] = 1.0
    return C

@lru_cache(maxsize=None)
def symbols() -> Symbols:
    """The model's symbols (created once)."""
    alpha, alpha_dot, x, x_dot = (ca.SX.sym(n) for n in STATE_NAMES)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    named = {n: p[i] for i, n in enumerate(PARAM_NAMES)}
    return Symbols(alpha=alpha, alpha_dot=alpha_dot, x=x, x_dot=x_dot,
                   X=ca.vertcat(alpha, alpha_dot, x, x_dot), u=ca.SX.sym("u"),
                   tau_R=ca.SX.sym("tau_R"), p=p, S=ca.SX.sym("si_alpha"),
                   C=ca.SX.sym("cos_alpha"), **named)


def nonlinear_rhs_expr(sym: Symbols) -> ca.SX:
    """The right-hand side (5) as an SX expression in the model symbols."""
    xdd = (sym.u - sym.x_dot) / sym.T1                         # velocity loop (3)
    # (1) divided by m a^2, with tau_R = -tau / (m a^2)
    add = (sym.g / sym.a) * ca.sin(sym.alpha) + ca.cos(sym.alpha) * xdd / sym.a + sym.tau_R
    return ca.vertcat(sym.alpha_dot, add, sym.x_dot, xdd)


def quasi_linear_raw(sym: Symbols) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """A, b, e, c of (6)-(10) in the placeholders S = si(alpha), C = cos(alpha).

    The derivations (gains, transfer functions) work on these rational expressions;
    :func:`substitute_angle` turns a result into a function of alpha.
    """
    g, a, T1, S, C = sym.g, sym.a, sym.T1, sym.S, sym.C
    A = ca.SX(4, 4)
    A[0, 1] = 1
    A[1, 0] = g / a * S
    A[1, 3] = -C / (a * T1)
    A[2, 3] = 1
    A[3, 3] = -1 / T1
    b = ca.vertcat(0, C / (a * T1), 0, 1 / T1)
    e = ca.vertcat(0, 1, 0, 0)
    c = ca.vertcat(-a * S, 0, 1, 0)
    return A, b, e, c


def substitute_angle(expr: ca.SX, sym: Symbols | None = None) -> ca.SX:
    """Replace the placeholders S, C by si(alpha), cos(alpha)."""
    sym = symbols() if sym is None else sym
    return ca.substitute(expr, ca.vertcat(sym.S, sym.C),
                         ca.vertcat(si_expr(sym.alpha), ca.cos(sym.alpha)))


@lru_cache(maxsize=None)
def si() -> ca.Function:
    """``si(alpha)`` as a CasADi Function."""
    al = ca.SX.sym("alpha")
    return ca.Function("si", [al], [si_expr(al)], ["alpha"], ["si"])


@lru_cache(maxsize=None)
def rhs() -> ca.Function:
    """``rhs(X, u, tau_R, p) -> Xdot``: the nonlinear model (5)."""
    s = symbols()
    return ca.Function("rhs", [s.X, s.u, s.tau_R, s.p], [nonlinear_rhs_expr(s)],
                       ["X", "u", "tau_R", "p"], ["Xdot"])


@lru_cache(maxsize=None)
def output() -> ca.Function:
    """``output(X, p) -> y``: the horizontal position of the end mass (4) [m]."""
    s = symbols()
    return ca.Function("output", [s.X, s.p], [s.x - s.a * ca.sin(s.alpha)], ["X", "p"], ["y"])


@lru_cache(maxsize=None)
def quasi_linear() -> ca.Function:
    """``quasi_linear(alpha, p) -> (A, b, e, c)``: the exact quasi-linear form (6)-(10)."""
    s = symbols()
    A, b, e, c = (substitute_angle(M, s) for M in quasi_linear_raw(s))
    return ca.Function("quasi_linear", [s.alpha, s.p], [A, b, e, c],
                       ["alpha", "p"], ["A", "b", "e", "c"])


@lru_cache(maxsize=None)
def disturbance_acceleration() -> ca.Function:
    """``disturbance_acceleration(tau, p) -> tau_R``: tau_R = -tau / (m a^2) of (5) [rad/s^2]."""
    s = symbols()
    tau = ca.SX.sym("tau")
    return ca.Function("disturbance_acceleration", [tau, s.p], [-tau / (s.m * s.a ** 2)],
                       ["tau", "p"], ["tau_R"])


def effect_vector_layout(effects: dict[str, dict[str, float]],
                         library: EffectLibrary = DEFAULT_LIBRARY) -> list[tuple[str, str]]:
    """Order of the effect-parameter vector ``theta``: (effect, parameter) pairs (the
    effects looked up in ``library``)."""
    return [(name, ps.name) for name in effects for ps in library.get(name).params]


@lru_cache(maxsize=None)
def _joint_torque_cached(names: tuple[str, ...], library: EffectLibrary) -> ca.Function:
    s = symbols()
    layout = [(n, ps.name) for n in names for ps in library.get(n).params]
    theta = ca.SX.sym("theta", len(layout))
    tau = ca.SX(0)
    for name in names:
        eff = library.get(name)
        if eff.entry != "joint_torque":
            continue
        th = {pn: theta[i] for i, (en, pn) in enumerate(layout) if en == name}
        tau = tau + eff.joint_torque(s.alpha, s.alpha_dot, th)
    return ca.Function("joint_torque", [s.alpha, s.alpha_dot, theta], [tau],
                       ["alpha", "alpha_dot", "theta"], ["tau"])


def joint_torque(effect_names: Iterable[str],
                 library: EffectLibrary = DEFAULT_LIBRARY) -> ca.Function:
    """``joint_torque(alpha, alpha_dot, theta) -> tau`` [N m] of the given effects (of
    ``library``).

    ``theta`` holds the parameters of *all* the given effects (layout of
    :func:`effect_vector_layout`); effects that do not act at the joint contribute no
    torque here (their other entry points are applied by the grey-box models of
    :mod:`workbench.ident`).
    """
    return _joint_torque_cached(tuple(effect_names), library)


@lru_cache(maxsize=None)
def _plant_rhs_cached(names: tuple[str, ...], library: EffectLibrary) -> ca.Function:
    other = [(n, library.get(n).entry) for n in names
             if library.get(n).entry != "joint_torque"]
    if other:
        # never drop an effect silently: the four-state rig has no place for these
        raise ParameterError(
            "plant_rhs applies joint-torque effects only; "
            + ", ".join(f"{n!r} enters at {e!r}" for n, e in other)
            + ": use workbench.model.plant.plant (every entry point) for these effects")
    s = symbols()
    tau_fn = _joint_torque_cached(names, library)
    theta = ca.SX.sym("theta", tau_fn.size1_in(2))
    tau = tau_fn(s.alpha, s.alpha_dot, theta)
    xdot = rhs()(s.X, s.u, disturbance_acceleration()(tau, s.p), s.p)
    return ca.Function("plant_rhs", [s.X, s.u, s.p, theta], [xdot],
                       ["X", "u", "p", "theta"], ["Xdot"])


def plant_rhs(effect_names: Iterable[str],
              library: EffectLibrary = DEFAULT_LIBRARY) -> ca.Function:
    """``plant_rhs(X, u, p, theta) -> Xdot``: (5) with tau_R from the effects' torques
    (the effects of ``library``)."""
    return _plant_rhs_cached(tuple(effect_names), library)


def effect_vector(params: Parameters) -> "list[float]":
    """The numeric ``theta`` of a :class:`~workbench.model.params.Parameters` set."""
    return [params.effects[n][k] for n, k in effect_vector_layout(params.effects, params.library)]


__all__ = ["MEASURED_STATES", "OBSERVER_STATES", "SI_SWITCH", "STATE_NAMES", "STATE_UNITS",
           "Symbols", "disturbance_acceleration", "effect_vector", "effect_vector_layout",
           "joint_torque", "nonlinear_rhs_expr", "observer_measurement_matrix", "output",
           "plant_rhs", "quasi_linear", "quasi_linear_raw", "rhs", "si", "si_expr",
           "substitute_angle", "symbols"]
