"""Swing-up for a finite rail: the derived energy law, a rail-keeping term and a kick.

The derived energy law of :mod:`workbench.design.derive` (``functions().swingup``),

    v_E = -k_E (E_tilde / E_up) (dE_dot/dv) / m,   dE_dot/dv = m a cos(alpha) alpha_dot,

makes the energy error non-increasing, but alone it has two practical defects that this
module removes without changing the law itself:

1. **At rest it does nothing.** Hanging at alpha = -pi with alpha_dot = 0 gives
   dE_dot/dv = 0 and so v_E = 0 although E_tilde = -2 E_up. A *kick*, one period of
   ``v_kick(t) = A_k sin(2 pi t / T_k)`` for 0 <= t < T_k, sets the pendulum swinging;
   its velocity integral is zero, so the carriage is at rest again after the kick.
2. **The carriage drifts off a short rail.** The law acts on the acceleration only,
   so x and x_dot wander. A *rail-keeping* term ``v_rail = -w_x^2 x - 2 z_x w_x x_dot``
   pulls the carriage back to the centre.

Why the rail term does not stop the pumping. With the rail term the carriage obeys
x'' + 2 z_x w_x x' + w_x^2 x = v_E, so the total carriage acceleration is
v = G(s) v_E with G(s) = s^2 / (s^2 + 2 z_x w_x s + w_x^2), a second-order high-pass.
The energy input per swing is the cycle average of m a cos(alpha) alpha_dot v; v_E is in
phase with cos(alpha) alpha_dot (by construction), and at the swing frequency w the
high-pass passes it with gain |G(jw)| and phase lead phi(w) = pi - atan2(2 z_x w_x w,
w_x^2 - w^2), which lies in (0, pi/2) for every w > w_x. The average energy input is
therefore cos(phi) |G| > 0 times that of the pure energy law: pumping continues, only
slower. For the defaults (w_x = 0.8 rad/s, z_x = 1, small swings at sqrt(g/a) =
4.4 rad/s) the factor is ``pumping_factor(4.43, 0.8, 1.0)`` ~ 0.9. The swing frequency
falls towards 0 as the energy approaches E_up, and so does the factor, but there the
energy error is small already. :func:`pumping_factor` evaluates the factor;
``tests/test_sim.py`` checks the energy reaches the band and the carriage stays on the
rail in simulation.

3. **Friction leaves an energy deficit.** The law's pumping vanishes as E_tilde -> 0
   while the joint friction keeps draining energy, so E settles below E_up (about 7 %
   for the defaults: the pendulum then turns back ~0.4 rad short of upright, outside the
   hand-over band). The law is therefore aimed at E_up (1 + delta), i.e.
   v_E = -k_E (E_tilde/E_up - delta) (dE_dot/dv) / m; delta = 0 is the derived law
   unchanged. The hand-over happens on the way up, before the surplus matters.

All terms are summed and saturated at +-v_max; the carriage velocity command follows
from (45), u = T1 v + x_dot.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca

from workbench.design.derive import functions
from workbench.model.symbolic import symbols

#: Order of the swing-up settings vector ``q`` of :func:`swingup_rail`.
SWINGUP_SETTINGS: tuple[str, ...] = ("v_max", "rail_omega", "rail_zeta", "kick_accel",
                                     "kick_time", "energy_margin")


@lru_cache(maxsize=None)
def swingup_rail() -> ca.Function:
    """``swingup_rail(X, t, p, q) -> (v, u, v_E, v_rail, v_kick)``.

    Parameters (of the returned function)
    -------------------------------------
    X : (4,) state [alpha, alpha_dot, x, x_dot] (rad, rad/s, m, m/s), alpha from upright.
    t : time since the start of the swing-up [s] (for the kick).
    p : (7,) parameter vector (:data:`~workbench.model.params.PARAM_NAMES`).
    q : (6,) settings in the order :data:`SWINGUP_SETTINGS`: v_max [m/s^2],
        rail_omega w_x [rad/s], rail_zeta z_x [-], kick_accel A_k [m/s^2],
        kick_time T_k [s], energy_margin delta [-].

    Returns
    -------
    v : saturated carriage acceleration [m/s^2]
    u : carriage velocity command (45) [m/s]
    v_E, v_rail, v_kick : the unsaturated parts [m/s^2]
    """
    s = symbols()
    t = ca.SX.sym("t")
    q = ca.SX.sym("q", len(SWINGUP_SETTINGS))
    v_max, w_x, z_x, A_k, T_k, delta = (q[i] for i in range(len(SWINGUP_SETTINGS)))
    f = functions()
    # the derived (corrected) energy law, unsaturated (saturation acts on the sum), aimed
    # at E_up (1 + delta): with delta = 0 it is exactly functions().swingup's law
    _E, E_tilde = f.energy(s.X, s.p)
    dEdot_dv = f.energy_rate(s.X, 0, 0, s.p)[1]
    E_up = s.m * s.g * s.a
    v_E = -s.k_E * (E_tilde / E_up - delta) * dEdot_dv / s.m
    v_rail = -w_x ** 2 * s.x - 2 * z_x * w_x * s.x_dot
    v_kick = ca.if_else(ca.logic_and(t >= 0, t < T_k), A_k * ca.sin(2 * math.pi * t / T_k), 0)
    v = ca.fmin(ca.fmax(v_E + v_rail + v_kick, -v_max), v_max)
    u = s.T1 * v + s.x_dot                                               # (45)
    return ca.Function("swingup_rail", [s.X, t, s.p, q], [v, u, v_E, v_rail, v_kick],
                       ["X", "t", "p", "q"], ["v", "u", "v_E", "v_rail", "v_kick"])


def pumping_factor(omega: float, rail_omega: float, rail_zeta: float) -> float:
    """Cycle-averaged energy input with the rail term relative to the pure energy law.

    ``Re G(j omega)`` for G(s) = s^2 / (s^2 + 2 z w_x s + w_x^2): positive for every
    ``omega > rail_omega`` (pumping continues), negative below.

    Parameters
    ----------
    omega : float
        Swing frequency [rad/s].
    rail_omega, rail_zeta : float
        Natural frequency [rad/s] and damping ratio [-] of the rail-keeping loop.
    """
    jw = 1j * omega
    G = jw ** 2 / (jw ** 2 + 2 * rail_zeta * rail_omega * jw + rail_omega ** 2)
    return float(G.real)


__all__ = ["SWINGUP_SETTINGS", "pumping_factor", "swingup_rail"]
