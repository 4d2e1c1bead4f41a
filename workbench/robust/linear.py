"""Margins of the linearised loop at frozen angles (python-control).

At a frozen angle alpha0 the design model is the quasi-linear system (6)-(10),
``X' = A(alpha0) X + b(alpha0) u``, measured ``y = [alpha, x]``. Two loops, both broken
at the plant input (where a dead time or an actuator lag sits):

state feedback
    ``u = -k_R(alpha0)^T X``: ``L(s) = k_R^T (sI - A)^-1 b``.
observer based
    the controller of the simulated rig: the combined state and disturbance observer
    ``xhat' = A_O xhat + b_O u + H_O (y - C xhat)`` (driven by its own command ``u``),
    the derivative filter ``z' = (tau_hat - z)/T_f`` and
    ``u = -k_R^T xhat[:4] + c (k_S0 tau_hat + k_S1 (tau_hat - z)/T_f)`` with c = 1 for the
    observer-based compensation (mode ``"observer"``) and c = 0 without compensation
    (mode ``"none"``); ``L(s) = -K(s) P(s)``.

:func:`ct.stability_margins` gives the phase margins pm_i at the gain crossovers w_i;
the delay margin is ``min_i pm_i / w_i`` (pm_i in rad, taken in [0, 2 pi)). The
continuous-time loops leave out the sampling: the zero-order hold of the digital loop
adds about Ts/2 of dead time, so a sampled loop tolerates about Ts/2 less.

:func:`lag_margin` finds by bisection the largest second time constant T2 of the velocity
loop (entry ``actuator_second_order``) for which the linearised closed loop stays
stable at every given angle.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING
from collections.abc import Sequence

import control as ct
import numpy as np

from workbench.certify.engine import bisect
from workbench.design.derive import functions
from workbench.errors import DomainError, OptionError
from workbench.model import symbolic
import casadi as ca
from workbench.model.plant import plant
from workbench.sim.controller import derivative_filter, tracking_law

if TYPE_CHECKING:      # annotations only
    from workbench.model.params import Parameters

#: Default frozen angles of the linearised analysis [rad].
DEFAULT_ANGLES: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6)


def _check_angle(alpha) -> float:
    a = float(alpha)
    if not (math.isfinite(a) and abs(a) < math.pi / 2):
        raise DomainError(f"angle alpha = {alpha!r} rad: the gains divide by cos(alpha); "
                          "expected |alpha| < pi/2")
    return a


def plant_matrices(alpha: float, params: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """A(alpha) (4, 4) and b(alpha) (4,) of the design model (6)-(10) at a frozen angle.

    Parameters
    ----------
    alpha : float
        Frozen pendulum angle [rad], |alpha| < pi/2.
    params : Parameters
        The design model (controller, observer and nominal plant).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        A [1/s, 1/s^2 entries as in (6)], shape (4, 4); b, shape (4,).
    """
    A, b, _e, _c = symbolic.quasi_linear()(_check_angle(alpha), params.vector())
    return np.asarray(A.full()), np.asarray(b.full()).ravel()


def frozen_matrices(alpha: float, params: Parameters, effects: Sequence[str] = (),
                    theta: Sequence[float] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A(alpha), b(alpha) and C of the plant with ``effects`` at a frozen angle.

    The extended linearisation of :func:`workbench.model.plant.plant`'s ``f`` at
    ``X0 = [alpha, 0, ...]``, ``u = 0``: the angle's column is ``f(X0, 0) / alpha`` (the
    state-dependent coefficient, e.g. (g/a) si(alpha); at alpha = 0 its limit, the
    Jacobian column), every other column and ``b`` the Jacobian; ``C`` the Jacobian of
    the measurement ``h``. Without effects this is :func:`plant_matrices` (tested).

    Parameters
    ----------
    alpha : float
        Frozen angle [rad], |alpha| < pi/2.
    params : Parameters
        Nominal values.
    effects : sequence of str
        Effects of the plant (e.g. ``("actuator_second_order",)``), of ``params.library``.
    theta : sequence of float
        Their parameters in the plant's ``theta_layout`` order.

    Returns
    -------
    (ndarray (nx, nx), ndarray (nx,), ndarray (2, nx))
    """
    a = _check_angle(alpha)
    P = plant(tuple(effects), params.library)
    X0 = np.zeros(P.nx)
    X0[0] = a
    fx, J, b, C = (np.asarray(v.full()) for v in
                   _frozen_function(P)(X0, params.vector(), list(theta)))
    A = J.copy()
    if a != 0.0:
        A[:, 0] = fx.ravel() / a
    return A, b.ravel(), C


_FROZEN: dict = {}


def _frozen_function(P) -> ca.Function:
    """``(X, p, theta) -> (f, df/dX, df/du, dh/dX)`` at ``u = 0``, built once per plant."""
    if P.effects not in _FROZEN:
        X = ca.SX.sym("X", P.nx)
        u = ca.SX.sym("u")
        p = ca.SX.sym("p", P.f.size1_in(2))
        th = ca.SX.sym("theta", P.n_theta)
        xdot = P.f(X, u, p, th)
        outs = (xdot, ca.jacobian(xdot, X), ca.jacobian(xdot, u), ca.jacobian(P.h(X, p, th), X))
        _FROZEN[P.effects] = ca.Function("frozen", [X, p, th],
                                         [ca.substitute(e, u, 0) for e in outs])
    return _FROZEN[P.effects]


def controller_ss(alpha: float, params: Parameters,
                  compensation: str = "observer") -> ct.StateSpace:
    """The digital controller as a continuous system ``y = [alpha, x] -> u`` at alpha.

    States: the observer's 5 and the derivative filter's 1.

    Parameters
    ----------
    alpha : float
        Frozen pendulum angle [rad], |alpha| < pi/2.
    params : Parameters
        The design model (controller, observer and nominal plant).
    compensation : {"none", "observer"}
        Whether the observer's disturbance estimate is compensated.
    """
    if compensation not in ("none", "observer"):
        raise OptionError(f"compensation {compensation!r}: the linearised loop has "
                          "'none' or 'observer'")
    a = _check_angle(alpha)
    f = functions()
    p = params.vector()
    A_O = np.asarray(f.A_O(a, p).full())
    b_O = np.asarray(f.b_O(a, p).full()).ravel()
    H_O = np.asarray(f.H_O(a, p).full())
    K_u, z_row = _law_rows(a, p, params.design["sample_time"],
                           params.design["derivative_filter"], compensation == "observer")
    # observer (driven by its own u) and filter state z, both linear in [xhat; z]
    Ac = np.zeros((6, 6))
    Ac[:5, :5] = A_O - H_O @ symbolic.observer_measurement_matrix()
    Ac[5] = z_row
    Ac[:5, :] += np.outer(b_O, K_u)
    Bc = np.zeros((6, 2))
    Bc[:5] = H_O
    return ct.ss(Ac, Bc, K_u[None, :], np.zeros((1, 2)))


def _law_rows(a: float, p, Ts: float, Tf: float, compensate: bool):
    """``u = K_u [xhat; z]`` and ``z' = z_row [xhat; z]`` at a frozen angle, from the
    simulated rig's tracking law and derivative filter (``y_d = 0``); without
    compensation the law gets tau = dtau = 0."""
    xz = ca.SX.sym("xz", 6)
    # the filter's continuous form: z' = dtau = (tau - z)/T_f
    dtau, _z_next = derivative_filter(xz[4], xz[5], Ts, Tf)
    c = 1.0 if compensate else 0.0
    u = tracking_law()(xz[:4], a, np.zeros(4), c * xz[4], c * dtau, p)[0]
    rows = ca.Function("law_rows", [xz], [ca.jacobian(u, xz), ca.jacobian(dtau, xz)])
    K_u, z_row = (np.asarray(v.full()).ravel() for v in rows(np.zeros(6)))
    return K_u, z_row


def loop_transfer(alpha: float, params: Parameters, loop: str = "observer") -> ct.StateSpace:
    """Open-loop ``L(s)`` broken at the plant input, for ``1 + L = 0``.

    Parameters
    ----------
    alpha : float
        Frozen pendulum angle [rad], |alpha| < pi/2.
    params : Parameters
        The design model (controller, observer and nominal plant).
    loop : {"state_feedback", "none", "observer"}
        State feedback, or the observer-based loop without / with compensation.
    """
    A, b = plant_matrices(alpha, params)
    if loop == "state_feedback":
        k_R = np.asarray(functions().gains(_check_angle(alpha), params.vector())[0].full()).ravel()
        return ct.ss(A, b[:, None], k_R[None, :], 0)
    C = frozen_matrices(alpha, params)[2]
    P = ct.ss(A, b[:, None], C, np.zeros((2, 1)))
    return -ct.series(P, controller_ss(alpha, params, loop))


def delay_margin(L: ct.StateSpace) -> dict[str, float]:
    """Delay margin [s] of ``1 + L`` from its phase margins at every gain crossover.

    Parameters
    ----------
    L : control.StateSpace
        Open-loop transfer (SISO), e.g. from :func:`loop_transfer`.

    Returns
    -------
    dict
        ``delay_margin_s``, ``phase_margin_deg`` and ``crossover_rad_s`` of the crossover
        that limits, ``gain_margin`` (python-control's).
    """
    with np.errstate(all="ignore"):        # polynomial evaluation far from crossover
        gm, pm, _sm, _wpc, wgc, _wms = ct.stability_margins(L, returnall=True)
    pm = np.atleast_1d(np.asarray(pm, float))
    wgc = np.atleast_1d(np.asarray(wgc, float))
    ok = np.isfinite(pm) & np.isfinite(wgc) & (wgc > 0)
    if not ok.any():
        return {"delay_margin_s": math.inf, "phase_margin_deg": math.inf,
                "crossover_rad_s": None, "gain_margin": None}
    dm = np.mod(np.deg2rad(pm[ok]), 2 * math.pi) / wgc[ok]
    i = int(np.argmin(dm))
    gmv = np.atleast_1d(np.asarray(gm, float))
    return {"delay_margin_s": float(dm[i]), "phase_margin_deg": float(pm[ok][i]),
            "crossover_rad_s": float(wgc[ok][i]),
            "gain_margin": float(np.min(gmv)) if gmv.size else None}


def closed_loop_stable(alpha: float, params: Parameters, loop: str, T2: float = 0.0) -> bool:
    """Whether the linearised closed loop is stable, optionally with a second-order
    velocity loop ``T1 T2 x''' + T1 x'' + x' = u`` (``actuator_second_order``, taken
    from the declared plant by :func:`frozen_matrices`).

    Parameters
    ----------
    alpha : float
        Frozen pendulum angle [rad], |alpha| < pi/2.
    params : Parameters
        The design model (controller, observer and nominal plant).
    loop : {"state_feedback", "none", "observer"}
        State feedback, or the observer-based loop without / with compensation.
    T2 : float
        Second time constant of the velocity loop [s]; 0: first-order loop (none).
    """
    if T2 > 0:
        A, b, Cm = frozen_matrices(alpha, params, ("actuator_second_order",), (T2,))
    else:
        A, b, Cm = frozen_matrices(alpha, params)
    n = A.shape[0]
    if loop == "state_feedback":
        k_R = np.asarray(functions().gains(_check_angle(alpha), params.vector())[0].full()).ravel()
        K = np.zeros(n)
        K[:4] = k_R
        Acl = A - np.outer(b, K)
    else:
        C = controller_ss(alpha, params, loop)
        Acl = np.block([[A, np.outer(b, C.C.ravel())], [C.B @ Cm, C.A]])
    return bool(np.max(np.linalg.eigvals(Acl).real) < 0)


def lag_margin(params: Parameters, loop: str = "observer", angles: Sequence[float] = DEFAULT_ANGLES,
               upper: float = 1.0, rtol: float = 1e-3) -> dict[str, float]:
    """Largest T2 [s] of a second-order velocity loop with a stable linearised loop.

    Bisection over T2 in (0, upper] at every angle; the result is the smallest over the
    angles (``upper`` when the loop is stable up to it).

    Parameters
    ----------
    params : Parameters
        The design model (controller, observer and nominal plant).
    loop : {"state_feedback", "none", "observer"}
        State feedback, or the observer-based loop without / with compensation.
    angles : sequence of float
        Frozen angles [rad].
    upper : float
        Upper end of the search [s].
    rtol : float
        Relative tolerance of the bisection [-].

    Returns
    -------
    dict
        ``alpha`` [rad], ``value`` (T2 per angle [s]), ``min`` [s].
    """
    vals = []
    for a in angles:
        if closed_loop_stable(a, params, loop, upper):
            vals.append(upper)
            continue
        # width <= max(rtol 1e-6, rtol hi) is rtol max(hi, 1e-6) exactly (rounding is monotone)
        vals.append(bisect(lambda T2: closed_loop_stable(a, params, loop, T2), 0.0, upper,
                           rtol * 1e-6, rtol=rtol).lo)
    return {"alpha": [float(a) for a in angles], "value": vals, "min": float(min(vals))}


def linear_delay_margins(params: Parameters, angles: Sequence[float] = DEFAULT_ANGLES) -> dict:
    """Delay margins of the state-feedback and the observer-based loops at each angle.

    Parameters
    ----------
    params : Parameters
        The design model (controller, observer and nominal plant).
    angles : sequence of float
        Frozen angles [rad].

    Returns
    -------
    dict
        ``state_feedback`` and ``observer_based`` (``{"none": ..., "observer": ...}``),
        each ``{"alpha": [...], "value": [...], "min": ..., "details": [...]}``.
    """
    def table(loop):
        det = [delay_margin(loop_transfer(a, params, loop)) for a in angles]
        v = [d["delay_margin_s"] for d in det]
        return {"alpha": [float(a) for a in angles], "value": v, "min": float(min(v)),
                "details": det}

    return {"state_feedback": table("state_feedback"),
            "observer_based": {m: table(m) for m in ("none", "observer")}}


__all__ = ["DEFAULT_ANGLES", "closed_loop_stable", "controller_ss", "delay_margin",
           "frozen_matrices", "lag_margin",
           "linear_delay_margins", "loop_transfer", "plant_matrices"]
