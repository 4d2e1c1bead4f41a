"""The digital controller: gain-scheduled tracking law, compensation selector, filter.

Tracking law (Sect. 3 and 4.2), all gains from ``workbench.design.functions().gains``
scheduled on the measured angle::

    u = -k_R(alpha)^T xhat + u_FF + u_DC
    u_FF = sum_j k_Vj(alpha) y_d^(j),  j = 0..3                    (21), (24)
    u_DC = k_S0(alpha) tau + k_S1(alpha) dtau/dt                     (37)

The disturbance source ``tau`` is chosen by one selector input ``mode`` (index into
:data:`MODES`): no compensation, the observer's estimate tau_R_hat, the GP prediction
mu_GP(alpha_dot_hat), or (for tests) an oracle that knows the true tau_R. Its time
derivative is the low-pass-filtered differentiation of the selected signal, the same
for every source: dtau = (tau - z) / T_f with the filter state z' = (tau - z) / T_f,
discretised exactly (z_next = z + (1 - exp(-Ts/T_f)) (tau - z)).

The gains divide by cos(alpha); the schedule uses the measured angle wrapped into
(-pi, pi] and clipped to |alpha| <= ``alpha_clip`` (< pi/2) so the law stays finite
while a run is declared diverged beyond pi/2 (see :mod:`workbench.sim.loop`).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import TYPE_CHECKING
from collections.abc import Sequence

import casadi as ca

from workbench.design.derive import functions

if TYPE_CHECKING:      # annotations only
    import numpy as np

#: Compensation sources, in the order of the ``mode`` selector value.
MODES: tuple[str, ...] = ("none", "observer", "gp", "oracle")


def wrap_angle(alpha: ca.SX | np.ndarray | float) -> ca.SX | np.ndarray | float:
    """alpha wrapped into [-pi, pi) (SX or numpy): alpha - 2 pi round(alpha / (2 pi))."""
    return alpha - 2 * math.pi * ca.floor(alpha / (2 * math.pi) + 0.5)


@lru_cache(maxsize=None)
def tracking_law() -> ca.Function:
    """``tracking_law(xhat, alpha_s, yd, tau, dtau, p) -> (u, u_fb, u_ff, u_dc)``.

    Parameters (of the returned function)
    -------------------------------------
    xhat : (4,) estimated state, angle wrapped [rad, rad/s, m, m/s]
    alpha_s : scheduling angle [rad], |alpha_s| < pi/2
    yd : (4,) y_d and its first three derivatives [m, m/s, m/s^2, m/s^3]
    tau, dtau : disturbance acceleration [rad/s^2] and its derivative [rad/s^3]
    p : (7,) parameter vector
    """
    g = functions().gains
    xh = ca.SX.sym("xhat", 4)
    al = ca.SX.sym("alpha_s")
    yd = ca.SX.sym("yd", 4)
    tau = ca.SX.sym("tau")
    dtau = ca.SX.sym("dtau")
    p = ca.SX.sym("p", g.size1_in(1))
    k_R, k_V, k_S, _H = g(al, p)
    u_fb = -ca.dot(k_R, xh)
    u_ff = ca.dot(k_V, yd)
    u_dc = k_S[0] * tau + k_S[1] * dtau
    return ca.Function("tracking_law", [xh, al, yd, tau, dtau, p],
                       [u_fb + u_ff + u_dc, u_fb, u_ff, u_dc],
                       ["xhat", "alpha_s", "yd", "tau", "dtau", "p"],
                       ["u", "u_fb", "u_ff", "u_dc"])


def select(mode: ca.SX, options: Sequence[ca.SX | float]) -> ca.SX:
    """The option whose index equals ``mode`` (SX); others never reach the value.

    ``if_else`` wraps each branch in if_else_zero, so a non-finite value in an option
    that is not selected does not leak into the result.
    """
    out = ca.SX(0)
    for i, val in enumerate(options):
        out = out + ca.if_else(mode == i, val, 0)
    return out


def derivative_filter(tau: ca.SX, z: ca.SX, Ts: ca.SX | float,
                      Tf: ca.SX | float) -> tuple[ca.SX, ca.SX]:
    """Low-pass-filtered differentiation: returns (dtau, z_next) (SX)."""
    dtau = (tau - z) / Tf
    z_next = z + (1 - ca.exp(-Ts / Tf)) * (tau - z)
    return dtau, z_next


__all__ = ["MODES", "derivative_filter", "select", "tracking_law", "wrap_angle"]
