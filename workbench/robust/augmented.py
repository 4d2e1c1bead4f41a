"""Certificates for the controller's loop with a second-order velocity loop (actuator lag).

The certificates of :mod:`workbench.certify` cover ``A_R(alpha) = A - b k_R^T`` of the
design model, whose velocity loop (3) is of first order. A truth with
``actuator_second_order`` adds the carriage acceleration as a state:
``T1 T2 x''' + T1 x'' + x' = u``. With the state ``[alpha, alpha_dot, x, x_dot, x_ddot]``
and ``u = -k_R^T X``, the closed loop is

    alpha_ddot = (g/a) si(alpha) alpha + (cos(alpha)/a) x_ddot
    x_ddot'    = (a_R(alpha)^T X - x_ddot) / T2

where ``a_R^T X = (u - x_dot)/T1`` is the fourth row of ``A_R``: the augmented family is
affine in the same monomials as ``A_R`` plus ``si`` and ``cos``, built from the
controller's family (no second derivation), and certified with the same engine; the
pendulum rows (g/a, 1/a and the integrators) are read off the declared plant with the
effect (:func:`workbench.robust.linear.frozen_matrices`). The standalone si(alpha) term
has no curvature bound for the grid-chord covering, so both families, with and without
the lag, are covered by the polytope method (box hull of the monomials per cell; more
conservative than the grid-chord ranges of ``workbench certify``, and slower).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from workbench.certify.engine import Engine
from workbench.certify.family import AffineFamily, system_family
from workbench.errors import DomainError
from workbench.robust.linear import frozen_matrices
from workbench.validate import is_real

if TYPE_CHECKING:      # annotations only
    from workbench.model.params import Parameters


def lag_family(params: Parameters, T2: float) -> AffineFamily:
    """The affine family of the state-feedback loop with a second-order velocity loop.

    Parameters
    ----------
    params : Parameters
        The design model (controller, observer and nominal plant).
    T2 : float
        Second time constant of the velocity loop [s], > 0.

    Raises
    ------
    DomainError
        ``T2`` is not a positive number [s].
    """
    if not (is_real(T2) and np.isfinite(T2) and T2 > 0):
        raise DomainError(f"T2 = {T2!r} s must be a positive number")
    base = system_family("controller", params)
    mons = list(base.monomials)
    for m in ((1, 0), (0, 1)):
        if m not in mons:
            mons.append(m)
    K = len(mons)
    A0 = np.zeros((5, 5))
    A = np.zeros((K, 5, 5))
    # the plant with the lag at alpha = 0 gives the coefficients of si and cos (both 1
    # there); at a second angle the rows must be exactly those monomials times them
    F0 = frozen_matrices(0.0, params, ("actuator_second_order",), (T2,))[0]
    F1 = frozen_matrices(0.7, params, ("actuator_second_order",), (T2,))[0]
    want = F0.copy()
    want[1, 0] *= np.sin(0.7) / 0.7
    want[1, 4] *= np.cos(0.7)
    if not np.allclose(F1[:4], want[:4], rtol=1e-12, atol=1e-12) or np.any(F0[1, 1:4]):
        raise DomainError("the plant with actuator_second_order is no longer of the form "
                          "alpha_ddot = c_1 si(alpha) alpha + c_2 cos(alpha) x_ddot that "
                          "lag_family assumes")
    A0[[0, 2, 3]] = F0[[0, 2, 3]]
    A[mons.index((1, 0)), 1, 0] = F0[1, 0]
    A[mons.index((0, 1)), 1, 4] = F0[1, 4]
    A0[4, :4] = base.A0[3] / T2
    A0[4, 4] = -1.0 / T2
    for k in range(base.K):
        A[k, 4, :4] = base.A[k][3] / T2
    return AffineFamily(name="controller+actuator_second_order", A0=A0, A=A,
                        monomials=tuple(mons),
                        states=("alpha", "alpha_dot", "x", "x_dot", "x_ddot"),
                        matrix_name="A_R with a second-order velocity loop")


def lag_certificate(params: Parameters, T2: float, tol: float = 1e-2) -> dict:
    """Largest range with a common quadratic Lyapunov function, with and without the lag.

    Parameters
    ----------
    params : Parameters
        The design model (controller, observer and nominal plant).
    T2 : float
        Second time constant of the velocity loop [s], > 0.
    tol : float
        Tolerance of the bisection over the range [rad].

    Returns
    -------
    dict
        ``T2``, ``alpha_max_nominal`` and ``alpha_max_with_lag`` [rad] (None: nothing
        certified), ``shrinks`` (bool), ``statement``.
    """
    out = {}
    for key, fam in (("alpha_max_nominal", system_family("controller", params)),
                     ("alpha_max_with_lag", lag_family(params, T2))):
        # the same covering for both, so a difference is the lag's, not the method's
        best, _last, _limit = Engine(fam, method="polytope").maximal_range(
            0.0, tol=tol, prove_limit=False)
        out[key] = None if best is None else float(best.alpha_max)
    nom, lag = out["alpha_max_nominal"], out["alpha_max_with_lag"]
    shrinks = lag is None or (nom is not None and lag < nom - tol)
    out.update(T2=float(T2), shrinks=bool(shrinks), statement=(
        f"with a second-order velocity loop (T2 = {1e3 * T2:.3g} ms) the state-feedback loop "
        + ("has no certified range" if lag is None else
           f"is certified on |alpha| <= {lag:.4f} rad") + " against "
        + ("none" if nom is None else f"{nom:.4f} rad") + " for the design model: the "
        f"certified range {'shrinks' if shrinks else 'does not shrink'} (decay rate 0, "
        f"polytope covering for both, bisection to {tol:g} rad)"))
    return out


__all__ = ["lag_certificate", "lag_family"]
