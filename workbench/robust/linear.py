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

import control as ct
import numpy as np

from workbench.design.derive import functions
from workbench.errors import DomainError, OptionError
from workbench.model import symbolic

#: Default frozen angles of the linearised analysis [rad].
DEFAULT_ANGLES: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6)
_C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])


def _check_angle(alpha) -> float:
    a = float(alpha)
    if not (math.isfinite(a) and abs(a) < math.pi / 2):
        raise DomainError(f"angle alpha = {alpha!r} rad: the gains divide by cos(alpha); "
                          "expected |alpha| < pi/2")
    return a


def plant_matrices(alpha: float, params) -> tuple[np.ndarray, np.ndarray]:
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


def controller_ss(alpha: float, params, compensation: str = "observer") -> ct.StateSpace:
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
    A_O = np.asarray(f["A_O"](a, p).full())
    b_O = np.asarray(f["b_O"](a, p).full()).ravel()
    H_O = np.asarray(f["H_O"](a, p).full())
    k_R, _k_V, k_S, _H = (np.asarray(v.full()).ravel() for v in f["gains"](a, p))
    Tf = params.design["derivative_filter"]
    c = 1.0 if compensation == "observer" else 0.0
    CO = np.zeros((2, 5))
    CO[0, 0] = CO[1, 2] = 1.0
    # u = K_u [xhat; z]
    K_u = np.zeros(6)
    K_u[:4] = -k_R
    K_u[4] = c * (k_S[0] + k_S[1] / Tf)
    K_u[5] = -c * k_S[1] / Tf
    Ac = np.zeros((6, 6))
    Ac[:5, :5] = A_O - H_O @ CO
    Ac[5, 4], Ac[5, 5] = 1 / Tf, -1 / Tf
    Ac[:5, :] += np.outer(b_O, K_u)
    Bc = np.zeros((6, 2))
    Bc[:5] = H_O
    return ct.ss(Ac, Bc, K_u[None, :], np.zeros((1, 2)))


def loop_transfer(alpha: float, params, loop: str = "observer") -> ct.StateSpace:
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
        k_R = np.asarray(functions()["gains"](_check_angle(alpha), params.vector())[0].full()).ravel()
        return ct.ss(A, b[:, None], k_R[None, :], 0)
    P = ct.ss(A, b[:, None], _C, np.zeros((2, 1)))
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


def closed_loop_stable(alpha: float, params, loop: str, T2: float = 0.0) -> bool:
    """Whether the linearised closed loop is stable, optionally with a second-order
    velocity loop ``T1 T2 x''' + T1 x'' + x' = u`` (``actuator_second_order``).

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
    A, b = plant_matrices(alpha, params)
    if T2 > 0:
        # states [alpha, alpha_dot, x, x_dot, x_ddot]: x_ddot' = ((u - x_dot)/T1 - x_ddot)/T2
        T1, a = params.plant["T1"], params.plant["a"]
        Aa = np.zeros((5, 5))
        Aa[0, 1] = 1
        Aa[1, 0] = A[1, 0]
        Aa[1, 4] = math.cos(alpha) / a
        Aa[2, 3] = 1
        Aa[3, 4] = 1
        Aa[4, 3] = -1 / (T1 * T2)
        Aa[4, 4] = -1 / T2
        ba = np.zeros(5)
        ba[4] = 1 / (T1 * T2)
        A, b = Aa, ba
    n = A.shape[0]
    Cm = np.zeros((2, n))
    Cm[0, 0] = Cm[1, 2] = 1.0
    if loop == "state_feedback":
        k_R = np.asarray(functions()["gains"](_check_angle(alpha), params.vector())[0].full()).ravel()
        K = np.zeros(n)
        K[:4] = k_R
        Acl = A - np.outer(b, K)
    else:
        C = controller_ss(alpha, params, loop)
        Acl = np.block([[A, np.outer(b, C.C.ravel())], [C.B @ Cm, C.A]])
    return bool(np.max(np.linalg.eigvals(Acl).real) < 0)


def lag_margin(params, loop: str = "observer", angles=DEFAULT_ANGLES, upper: float = 1.0,
               rtol: float = 1e-3) -> dict[str, float]:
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
        lo, hi = 0.0, upper
        while hi - lo > rtol * max(hi, 1e-6):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if closed_loop_stable(a, params, loop, mid) else (lo, mid)
        vals.append(lo)
    return {"alpha": [float(a) for a in angles], "value": vals, "min": float(min(vals))}


def linear_delay_margins(params, angles=DEFAULT_ANGLES) -> dict:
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


__all__ = ["DEFAULT_ANGLES", "closed_loop_stable", "controller_ss", "delay_margin", "lag_margin",
           "linear_delay_margins", "loop_transfer", "plant_matrices"]
