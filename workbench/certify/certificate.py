"""Certificates for a range of alpha: the entry points :func:`certify`,
:func:`paper_claim_check` and :func:`range_map`.

For the controller's closed loop A_R(alpha) = A - b k_R^T (3.1, (17)-(18)) and the
observer's error dynamics A_Ocl(alpha) (4.1, (30)-(31)), :func:`certify` searches a
constant P > 0 with

    A(alpha)^T P + P A(alpha) <= -2 gamma P    for every |alpha| <= alpha_max

by an LMI (cvxpy, Clarabel; :mod:`workbench.certify.lmi`), turns the solver's P into a
proof over the continuum of alpha by the method explained in
:mod:`workbench.certify.family`, and accepts it only when the solver-free check of
:mod:`workbench.certify.check` passes. V = x^T P x then proves the decay rate
gamma + margin for arbitrary (also fast) variation of alpha inside the range, since
dV/dt = x^T (A^T P + P A) x holds at every instant whatever alpha(t) does; the statement
calls it exponential stability only when that rate is at least 1 % of the design pole's
(|s_R|, |s_O|: :func:`workbench.certify.text.stability_words`).

The largest range (bisection on alpha_max) and the largest decay rate for a range
(bisection on gamma) re-solve one cvxpy problem per shape; an infeasible range is
answered with the best margin found and, when the dual LMI succeeds, a proof that no
common quadratic Lyapunov function exists.

This module checks the arguments, runs the search of :mod:`workbench.certify.engine`
and assembles the result objects of :mod:`workbench.certify.results`, with the words
of :mod:`workbench.certify.text`.

>>> from workbench.certify import certify
>>> cert = certify("observer", alpha_max=1.0, gamma=1.0)
>>> cert.status
<CertificateStatus.CERTIFIED: 'certified'>
"""

from __future__ import annotations

import math
from datetime import datetime, timezone
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from workbench import __version__
from workbench.certify.engine import ALPHA_TOL, GAMMA_TOL, Attempt, Engine
from workbench.certify.family import (
    DEFAULT_KAPPA, SYSTEMS, TOL_REL, AffineFamily, default_cells, resolve_method, scale_matrices,
    system_family,
)
from workbench.certify.lmi_kinds import COMMON_LYAPUNOV, LMIKind
from workbench.certify.proofs import verify_lyapunov
from workbench.certify.results import Certificate, PaperClaim, RangeMap
from workbench.certify.text import (
    METHOD_TEXT, SYMMETRY_TEXT, design_rate, failure_statement, paper_claim_statement,
)
from workbench.design import ALPHA_LIMIT
from workbench.errors import DomainError, InputTypeError, OptionError
from workbench.model.params import Parameters
from workbench.status import CertificateStatus
from workbench.validate import check_params, is_integer, is_real


# ----------------------------------------------------------------- input checks
def _check_system(system: Any) -> str:
    if system not in SYSTEMS:
        raise OptionError(f"unknown system {system!r}; expected one of {list(SYSTEMS)}")
    return system


def check_alpha_max(alpha_max: Any) -> float:
    """Validate a range half-width: a finite number with 0 < alpha_max < pi/2 [rad].

    Parameters
    ----------
    alpha_max : object
        The value to check [rad].

    Returns
    -------
    float

    Raises
    ------
    InputTypeError
        Not a number.
    DomainError
        Not finite, <= 0, or at or beyond pi/2 (cos(alpha) = 0: gains singular).
    """
    if not is_real(alpha_max):
        raise InputTypeError(f"alpha_max must be a number [rad], got {alpha_max!r}")
    a = float(alpha_max)
    if not math.isfinite(a):
        raise DomainError(f"alpha_max = {alpha_max!r} is not finite")
    if a <= 0:
        raise DomainError(f"alpha_max = {a!r} rad must be > 0 (the range is |alpha| <= alpha_max)")
    if a >= ALPHA_LIMIT:
        raise DomainError(
            f"alpha_max = {a!r} rad is outside the design domain |alpha| < pi/2 = "
            f"{ALPHA_LIMIT:.6f} rad: at cos(alpha) = 0 the gains k_R1, k_R2 are singular")
    return a


def _check_gamma(gamma: Any) -> float:
    if not is_real(gamma):
        raise InputTypeError(f"gamma must be a number [1/s], got {gamma!r}")
    g = float(gamma)
    if not math.isfinite(g) or g < 0:
        raise DomainError(f"gamma = {gamma!r} 1/s must be a finite number >= 0")
    return g


def _params(params):
    return check_params(params, Parameters)


# ----------------------------------------------------------------- assembling
def _eigen_curve(family: AffineFamily, P: np.ndarray, gamma: float, alpha_max: float,
                 d: np.ndarray):
    """lambda_max(A^T P + P A + 2 gamma P) and the local decay rate on a grid a bit beyond."""
    a_ext = min(1.25 * alpha_max, ALPHA_LIMIT - 1e-3)
    alpha = np.linspace(-a_ext, a_ext, 241)
    A = family.evaluate(alpha)
    M = np.swapaxes(A, 1, 2) @ P + P @ A + 2 * gamma * P
    max_eig = np.linalg.eigvalsh((M + np.swapaxes(M, 1, 2)) / 2)[:, -1]
    # the generalised eigenvalue in the scaled coordinates (exact congruence), where P is
    # far better conditioned: L^-1 (D M D) L^-T with D P D = L L^T
    Pt = P * d[:, None] * d[None, :]
    L = np.linalg.cholesky(Pt)
    At = scale_matrices(A, d)
    Mt = np.swapaxes(At, 1, 2) @ Pt + Pt @ At
    Li = np.linalg.inv(L)
    G = Li @ Mt @ Li.T
    rate = -np.linalg.eigvalsh((G + np.swapaxes(G, 1, 2)) / 2)[:, -1] / 2
    return alpha, max_eig, rate


def _statement(kind: LMIKind, system: str, matrix: str, at: Attempt, limit: dict,
               params: Parameters) -> str:
    if at.certified:
        # the checker re-derives this text from the file's values (check_certificate)
        return kind.statement(system, matrix, at.alpha_max, at.gamma, at.check.margin, at.P,
                              limit, rate_of_design=design_rate(system, params.design),
                              solver_status=at.solver_status)
    detail = ("; ".join(at.check.reasons)
              if at.status == CertificateStatus.INACCURATE and at.check is not None
              else at.message)
    return failure_statement(at.status, at.alpha_max, at.gamma,
                             math.nan if at.check is None else at.check.margin, limit,
                             at.solver_status, at.t, detail)


def _build(engine: Engine, system: str, at: Attempt, limit: dict, params) -> Certificate:
    fam = engine.family
    chk = at.check
    P = at.P
    if P is not None:
        alpha, max_eig, rate = _eigen_curve(fam, P, at.gamma, at.alpha_max, at.scaling)
        lam = np.linalg.eigvalsh(P)
        cond = float(lam[-1] / lam[0]) if lam[0] > 0 else math.inf
    else:
        alpha, max_eig, rate, cond = np.zeros(0), np.zeros(0), np.zeros(0), math.nan
    limit = dict(limit)
    limit.setdefault("kappa", engine.kappa)
    return Certificate(
        system=system, matrix=SYSTEMS[system][0], states=SYSTEMS[system][1],
        alpha_max=float(at.alpha_max), P=P, gamma=float(at.gamma), method=engine.method,
        method_details={"description": METHOD_TEXT[engine.method], "cells": int(at.edges.size - 1),
                        "grid": [float(x) for x in at.edges],
                        "scaling": [float(x) for x in at.scaling],
                        "monomials": [list(m) for m in fam.monomials],
                        "tolerance_rel": TOL_REL,
                        "symmetry": SYMMETRY_TEXT},
        margin=float(chk.margin) if chk is not None else math.nan,
        status=at.status,
        statement=_statement(engine.kind, system, SYSTEMS[system][0], at, limit, params),
        checks=list(chk.checks) if chk is not None else [],
        solver={**engine.kind.solver(),
                "status": at.solver_status, "t_normalised": at.t, "kappa": engine.kappa,
                "solves": engine.solves, "problem": "built once per shape, re-solved"
                if not engine.naive else "rebuilt per solve"},
        params=params, cond_P=cond, alpha=alpha, max_eig=max_eig, local_rate=rate, limit=limit,
        history=list(engine.history),
        timestamp=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        workbench_version=__version__, kind=engine.kind)


def certify(system: str, params: Parameters | None = None, alpha_max: float | None = None,
            maximize: bool = False, gamma: float | None = None, *, method: str = "auto",
            cells: int | None = None, kappa: float = DEFAULT_KAPPA, prove_limit: bool = True,
            alpha_tol: float = ALPHA_TOL, gamma_tol: float = GAMMA_TOL,
            kind: LMIKind = COMMON_LYAPUNOV) -> Certificate:
    """Find and check a common quadratic Lyapunov function for a range of alpha.

    Parameters
    ----------
    system : {"controller", "observer"}
        A_R(alpha) = A - b k_R^T or the observer error matrix A_Ocl(alpha).
    params : Parameters, optional
        Default set when omitted.
    alpha_max : float, optional
        Range |alpha| <= alpha_max [rad], 0 < alpha_max < pi/2.
    maximize : bool
        Instead of ``alpha_max``: the largest certified range (bisection to
        ``alpha_tol``) at decay rate ``gamma`` (default 0).
    gamma : float, optional
        Decay rate [1/s] to certify. With ``alpha_max`` and no ``gamma``: the largest
        certified decay rate for that range (bisection to ``gamma_tol``).
    method : {"auto", "polytope", "grid-chord"}
        How the continuum of alpha is covered (see :mod:`workbench.certify.family`);
        ``"auto"``: exact polytope for the observer (one monomial), grid-chord for the
        controller.
    cells : int, optional
        Cells of [0, alpha_max].
    kappa : float
        Bound on cond(P) in the scaled coordinates (normalisation of the SDP).
    prove_limit : bool
        Also try to prove, by the dual LMI, where no common P exists.
    alpha_tol : float
        Tolerance of the bisection on alpha_max [rad] (with ``maximize``).
    gamma_tol : float
        Tolerance of the bisection on gamma [1/s] (with ``alpha_max`` and no ``gamma``).
    kind : LMIKind
        The kind of LMI to solve and prove (default the common quadratic Lyapunov
        function, :data:`~workbench.certify.lmi_kinds.COMMON_LYAPUNOV`).

    Returns
    -------
    Certificate
        ``status == CertificateStatus.CERTIFIED`` only when the independent check passed; otherwise
        the statement says why (infeasible with the best margin, inaccurate solve, or
        solver failure) and nothing may be written.

    Raises
    ------
    OptionError
        Unknown system or method, both or neither of ``alpha_max`` and ``maximize``.
    DomainError
        ``alpha_max`` <= 0 or >= pi/2, or ``gamma`` < 0.
    """
    system = _check_system(system)
    prm = _params(params)
    if not isinstance(maximize, bool):
        raise InputTypeError(f"maximize must be True or False, got {maximize!r}")
    if maximize and alpha_max is not None:
        raise OptionError(f"give either alpha_max (got {alpha_max!r}) or maximize=True, not both")
    if not maximize and alpha_max is None:
        raise OptionError("give alpha_max [rad] or maximize=True")
    a = None if alpha_max is None else check_alpha_max(alpha_max)
    g = None if gamma is None else _check_gamma(gamma)
    engine = Engine(system_family(system, prm), method=method, cells=cells, kappa=kappa,
                    kind=kind)
    if maximize:
        best, last, limit = engine.maximal_range(g or 0.0, tol=alpha_tol, prove_limit=prove_limit)
        at = best if best is not None else last
    elif g is None:
        best, last, limit = engine.decay_rate(a, tol=gamma_tol, prove_limit=prove_limit)
        at = best if best is not None else last
    else:
        at = engine.attempt(a, g)
        limit = {}
        if (at.status == CertificateStatus.INFEASIBLE and prove_limit
                and engine.nonexistence(a, g)):
            limit["alpha_nonexistence"] = a
    limit["kappa"] = engine.kappa
    return _build(engine, system, at, limit, prm)


def paper_claim_check(params: Parameters | None = None, alpha_max: float = 1.0,
                      system: str = "controller", points: int = 801,
                      lmi: Certificate | None = None) -> PaperClaim:
    """Check the paper's claims: (18) A_R + A_R^T < 0 (P = I) and a P_O for (30)-(31).

    Parameters
    ----------
    params : Parameters, optional
    alpha_max : float
        Range |alpha| <= alpha_max [rad] of the claim (the paper gives none).
    system : {"controller", "observer"}
    points : int
        Samples of the reported curve lambda_max(A + A^T) on [-alpha_max, alpha_max].
    lmi : Certificate, optional
        A certificate already computed for this system, parameters and range (else
        :func:`certify` is called with gamma = 0).

    Returns
    -------
    PaperClaim
        ``identity_holds`` is a proof over the range (same method as the
        certificates); when false the worst sampled angle is a counterexample.
        ``lmi`` answers whether some other constant P works (the paper's P_O claim gives
        no matrix; one is searched).
    """
    system = _check_system(system)
    prm = _params(params)
    a = check_alpha_max(alpha_max)
    if not is_integer(points) or points < 3:
        raise OptionError(f"points must be an integer >= 3, got {points!r}")
    fam = system_family(system, prm)
    alpha = np.linspace(-a, a, points)
    A = fam.evaluate(alpha)
    curve = np.linalg.eigvalsh(A + np.swapaxes(A, 1, 2))[:, -1]
    k = int(np.argmax(curve[points // 2:])) + points // 2      # A is even: report alpha >= 0
    method = resolve_method(fam, "auto")
    cells = default_cells(fam, method)
    edges = np.linspace(0.0, a, cells + 1)
    edges[-1] = a
    ident = verify_lyapunov(fam, np.eye(fam.n), a, 0.0, method, edges)
    if lmi is None:
        lmi = certify(system, prm, alpha_max=a, gamma=0.0)
    k_alpha, k_eig = float(alpha[k]), float(curve[k])
    return PaperClaim(system=system, alpha_max=a, identity_holds=ident.ok, max_eig=k_eig,
                      worst_alpha=k_alpha, alpha=alpha, eig_curve=curve,
                      identity_check=ident, lmi=lmi,
                      statement=paper_claim_statement(system, a, ident.ok, k_eig, k_alpha,
                                                      lmi.ok, lmi.statement))


def range_map(system: str, parameter: str, values: ArrayLike, params: Parameters | None = None,
              gamma_fraction: float = 0.5, **kwargs: Any) -> RangeMap:
    """Certified alpha_max, and the decay rate on a fraction of it, against s_R or s_O.

    The SDP of each shape is built once and re-solved for every value.

    Parameters
    ----------
    system : {"controller", "observer"}
    parameter : {"s_R", "s_O"}
    values : array_like, shape (M,)
        Values of the parameter [1/s] (negative).
    params : Parameters, optional
        The other parameters (default set).
    gamma_fraction : float
        The decay rate is certified on |alpha| <= gamma_fraction x alpha_max.
    **kwargs
        Passed to :func:`certify` (``cells``, ``kappa``, ...).

    Returns
    -------
    RangeMap
    """
    system = _check_system(system)
    if parameter not in ("s_R", "s_O"):
        raise OptionError(f"parameter must be 's_R' or 's_O', got {parameter!r}")
    if not (isinstance(gamma_fraction, (int, float)) and 0 < gamma_fraction <= 1):
        raise OptionError(f"gamma_fraction must lie in (0, 1], got {gamma_fraction!r}")
    prm = _params(params)
    vals = np.asarray(values, dtype=float)
    am, an, lb, gm, ga = [], [], [], [], []
    kw = {k: v for k, v in kwargs.items() if k != "prove_limit"}
    for v in vals:
        p = prm.replace(**{parameter: float(v)})
        c = certify(system, p, maximize=True, **kwargs)
        am.append(c.alpha_max if c.ok else math.nan)
        an.append(c.limit.get("alpha_nonexistence") or math.nan)
        lb.append(c.limit.get("limited_by", ""))
        if c.ok:
            a = gamma_fraction * c.alpha_max
            d = certify(system, p, alpha_max=a, prove_limit=False, **kw)
            gm.append(d.gamma if d.ok else math.nan)
            ga.append(a)
        else:
            gm.append(math.nan)
            ga.append(math.nan)
    return RangeMap(system, parameter, vals, np.array(am), np.array(an), lb, np.array(gm),
                    np.array(ga), float(gamma_fraction))


__all__ = ["certify", "check_alpha_max", "paper_claim_check", "range_map"]
