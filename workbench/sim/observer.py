"""Runtime of the combined state and disturbance observer (26) at the sample time.

Continuous observer, with the DERIVED matrices and gains of :mod:`workbench.design`::

    xhat' = A_O(alpha) xhat + b_O(alpha) u + H_O(alpha) [alpha - alpha_hat, x - x_hat]

(column 0 of H_O multiplies the angle error). It is discretised exactly over the sample
time Ts with u (zero-order hold) and the measurements alpha, x held over the sample and
the schedule frozen at the measured alpha: the observer is then the affine ODE
xhat' = M xhat + d with M = A_O - H_O C, whose solution over one sample is
xhat + Ts phi_1(M Ts) (M xhat + d), phi_1(X) = sum_j X^j / (j+1)!. The series is summed
to degree :data:`TAYLOR_DEGREE` (Horner form); with all eigenvalues of M at s_O the
truncation error is far below rounding for |s_O| Ts < 1 (tests compare with scipy's
expm to 1e-12). A classical RK4 step would be the degree-4 truncation of the same series;
with the defective five-fold eigenvalue its relative error per sample is about 1e-7 on
random states.

Validity for all angles (the swing-up). The design domain |alpha| < pi/2 belongs to the
*controller* gains (which divide by cos(alpha)); the observer's matrices contain only
si(alpha) and cos(alpha), which are finite everywhere, and ``functions().H_O`` is
finite for every alpha (checked on a grid over [-2 pi, 2 pi] in tests/test_sim.py). In
the error coordinates e = x_O - xhat the A_O(2,1) term and the h21 gain combine to
g si(alpha)/a - (3 s_O^2 + g si(alpha)/a) = -3 s_O^2 exactly, so the error dynamics are
block triangular with the constant pendulum block (eigenvalues s_O, s_O, s_O) and the
constant carriage block (s_O, s_O), coupled only through -cos(alpha)/(a T1) e_xdot,
which decays with the carriage block. Hence the observer converges for any angle
history, which supports the paper's remark that it is applicable during swing-up.
Because (26) uses A_O(alpha) xhat with alpha measured, the sampled form of
``g si(alpha)/a alpha_hat + h21 (alpha - alpha_hat)`` equals ``g sin(alpha)/a +
3 s_O^2 (alpha - alpha_hat)``: shifting alpha and alpha_hat together by 2 pi (the
controller wraps the angle into (-pi, pi]) leaves the observer unchanged.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca

from workbench.design.derive import functions
from workbench.model.symbolic import observer_measurement_matrix


@lru_cache(maxsize=None)
def observer_ode() -> ca.Function:
    """``observer_ode(xhat, u, alpha_m, x_m, p) -> xhat_dot`` with the schedule at alpha_m."""
    f = functions()
    xh = ca.SX.sym("xhat", 5)
    u = ca.SX.sym("u")
    al = ca.SX.sym("alpha_m")
    xm = ca.SX.sym("x_m")
    p = ca.SX.sym("p", f.A_O.size1_in(1))
    A_O = f.A_O(al, p)
    b_O = f.b_O(al, p)
    H_O = f.H_O(al, p)
    innov = ca.vertcat(al - xh[0], xm - xh[2])   # column 0: angle error (derived layout)
    rhs = ca.mtimes(A_O, xh) + b_O * u + ca.mtimes(H_O, innov)
    return ca.Function("observer_ode", [xh, u, al, xm, p], [rhs],
                       ["xhat", "u", "alpha_m", "x_m", "p"], ["xhat_dot"])


#: Degree of the truncated series of phi_1 (exact to rounding for |s_O| Ts < 1).
TAYLOR_DEGREE = 12


@lru_cache(maxsize=None)
def observer_step() -> ca.Function:
    """``observer_step(xhat, u, alpha_m, x_m, h, p) -> xhat_next``: exact ZOH step over h."""
    ode = observer_ode()
    xh = ca.SX.sym("xhat", 5)
    u = ca.SX.sym("u")
    al = ca.SX.sym("alpha_m")
    xm = ca.SX.sym("x_m")
    h = ca.SX.sym("h")
    p = ca.SX.sym("p", ode.size1_in(4))
    # A_O, b_O, H_O are evaluated once: the schedule is frozen over the sample
    f = functions()
    A_O, b_O, H_O = f.A_O(al, p), f.b_O(al, p), f.H_O(al, p)
    drive = b_O * u + ca.mtimes(H_O, ca.vertcat(al, xm))
    # xhat' = M xhat + drive with M = A_O - H_O C (C picks alpha_hat and x_hat)
    C = ca.DM(observer_measurement_matrix())
    M = A_O - ca.mtimes(H_O, C)

    r = ca.mtimes(M, xh) + drive
    w = r
    for j in range(TAYLOR_DEGREE, 0, -1):      # Horner: phi_1(M h) r
        w = r + ca.mtimes(M, w) * (h / (j + 1))
    nxt = xh + h * w
    return ca.Function("observer_step", [xh, u, al, xm, h, p], [nxt],
                       ["xhat", "u", "alpha_m", "x_m", "h", "p"], ["xhat_next"])


__all__ = ["TAYLOR_DEGREE", "observer_ode", "observer_step"]
