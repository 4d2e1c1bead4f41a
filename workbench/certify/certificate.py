"""Stability certificates: common quadratic Lyapunov functions over a range of alpha.

For the controller's closed loop A_R(alpha) = A - b k_R^T (3.1, (17)-(18)) and the
observer's error dynamics A_Ocl(alpha) (4.1, (30)-(31)), :func:`certify` searches a
constant P > 0 with

    A(alpha)^T P + P A(alpha) <= -2 gamma P    for every |alpha| <= alpha_max

by an LMI (cvxpy, Clarabel; :mod:`workbench.certify.lmi`), turns the solver's P into a
proof over the continuum of alpha by the method explained in
:mod:`workbench.certify.family`, and accepts it only when the solver-free check of
:mod:`workbench.certify.check` passes. V = x^T P x then proves exponential stability
with decay rate gamma + margin for arbitrary (also fast) variation of alpha inside the
range, since dV/dt = x^T (A^T P + P A) x holds at every instant whatever alpha(t) does.

The largest range (bisection on alpha_max) and the largest decay rate for a range
(bisection on gamma) re-solve one cvxpy problem per shape; an infeasible range is
answered with the best margin found and, when the dual LMI succeeds, a proof that no
common quadratic Lyapunov function exists.

>>> from workbench.certify import certify
>>> cert = certify("observer", alpha_max=1.0, gamma=1.0)
>>> cert.status
'certified'
"""

from __future__ import annotations

import json
import math
import textwrap
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from workbench import __version__
from workbench.certify.check import (
    CERTIFICATE_FORMAT, DEFAULT_KAPPA, METHOD_TEXT, LyapunovCheck, canonical_digest, certified_statement, check_certificate,
    SYMMETRY_TEXT, frozen_alpha_bound, verify_lyapunov,
    verify_nonexistence,
)
from workbench.certify.family import (
    SYSTEMS, TOL_REL, AffineFamily, default_cells, discretise, power_of_two_scaling, resolve_method,
    scale_matrices, system_family,
)
from workbench.design import ALPHA_LIMIT
from workbench.errors import DomainError, InputTypeError, OptionError, OutputExistsError
from workbench.files import atomic_write_text, to_jsonable
from workbench.model.params import Parameters
from workbench.validate import check_params, is_integer, is_real

#: Open bound of the design domain [rad] (the gains divide by cos(alpha)).
#: Bisection tolerances: alpha_max [rad], gamma [1/s].
ALPHA_TOL = 1e-3
GAMMA_TOL = 1e-3
#: Smallest range tried when the bisection finds nothing [rad].
ALPHA_MIN = 1e-3

STATUSES = ("certified", "infeasible", "inaccurate", "solver_failure")



# ----------------------------------------------------------------- results
@dataclass
class Certificate:
    """A stability certificate, or the statement why none was found.

    Attributes
    ----------
    system : str
        ``"controller"`` (A_R) or ``"observer"`` (A_Ocl).
    matrix : str
        ``"A_R"`` or ``"A_Ocl"``.
    states : tuple of str
        State order of P.
    alpha_max : float
        Half-width of the range |alpha| <= alpha_max [rad].
    P : numpy.ndarray or None, shape (n, n)
        Lyapunov matrix (the best one found when not certified).
    gamma : float
        Decay rate [1/s] imposed in A^T P + P A <= -2 gamma P.
    method : str
        ``"polytope"`` or ``"grid-chord"``.
    method_details : dict
        ``grid`` (cell edges, rad), ``cells``, ``scaling`` (powers of two),
        ``monomials``, ``description``, ``tolerance_rel``.
    margin : float
        Verified extra decay rate [1/s]: A^T P + P A <= -2 (gamma + margin) P; the best
        margin found (negative) when not certified.
    status : str
        One of :data:`STATUSES`.
    statement : str
        The claim in words (or why there is none).
    checks : list of dict
        The independent checks run (name, passed, detail).
    solver : dict
        Solver name, status, kappa, normalised margin t, number of solves.
    params : Parameters
    cond_P : float
        Condition number of P (original coordinates).
    alpha : numpy.ndarray, shape (N,)
        Angles [rad] of the eigenvalue curve (a little beyond the range).
    max_eig : numpy.ndarray, shape (N,)
        lambda_max(A^T P + P A + 2 gamma P) at ``alpha`` (original coordinates).
    local_rate : numpy.ndarray, shape (N,)
        Local decay rate [1/s] of V at ``alpha``: -lambda_max(P^-1/2 (A^T P + P A) P^-1/2)/2,
        the largest r with A^T P + P A <= -2 r P (coordinate-free; >= gamma + margin
        inside the range).
    limit : dict
        What bounds the result: ``alpha_nonexistence`` (rad) / ``gamma_nonexistence``
        (1/s) when a dual certificate proves that no common P exists beyond, and
        ``limited_by``: ``"lmi"`` (the LMI with the given cells), ``"kappa"`` (a larger
        bound on cond(D P D) would help), ``"domain"`` (|alpha| < pi/2 reached) or
        ``"conditioning"`` (nothing certified even for the smallest range).
    history : list of dict
        Every attempt of the bisections (alpha_max, gamma, status, margin).
    timestamp : str
        UTC time of the computation (ISO 8601).
    workbench_version : str
    """

    system: str
    matrix: str
    states: tuple[str, ...]
    alpha_max: float
    P: np.ndarray | None
    gamma: float
    method: str
    method_details: dict[str, Any]
    margin: float
    status: str
    statement: str
    checks: list[dict[str, Any]]
    solver: dict[str, Any]
    params: Any
    cond_P: float
    alpha: np.ndarray
    max_eig: np.ndarray
    local_rate: np.ndarray = field(default_factory=lambda: np.zeros(0))
    limit: dict[str, Any] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)
    timestamp: str = ""
    workbench_version: str = ""

    @property
    def ok(self) -> bool:
        """True when the certificate is proven (status ``"certified"``)."""
        return self.status == "certified"

    @property
    def decay_rate(self) -> float:
        """Proven decay rate gamma + margin [1/s] (nan when not certified)."""
        return self.gamma + self.margin if self.ok else math.nan

    def to_dict(self) -> dict[str, Any]:
        """The JSON layout of a certificate file (with its digest).

        Raises
        ------
        OptionError
            The certificate is not proven (nothing to write).
        """
        if not self.ok:
            raise OptionError(f"no certificate to write: status {self.status!r}: {self.statement}")
        d = {
            "format": CERTIFICATE_FORMAT,
            "system": self.system,
            "matrix": self.matrix,
            "states": list(self.states),
            "alpha_max": float(self.alpha_max),
            "alpha_max_deg": math.degrees(self.alpha_max),
            "P": [[float(v) for v in row] for row in self.P],
            "gamma": float(self.gamma),
            "margin": float(self.margin),
            "margin_units": "1/s",
            "decay_rate": float(self.gamma + self.margin),
            "cond_P": float(self.cond_P),
            "statement": self.statement,
            "method": to_jsonable(self.method_details) | {"name": self.method},
            "solver": to_jsonable(self.solver),
            "status": self.status,
            "checks": to_jsonable(self.checks),
            "limit": to_jsonable(self.limit),
            "params": self.params.to_mapping(),
            "params_digest": self.params.digest(),
            "timestamp": self.timestamp,
            "workbench_version": self.workbench_version,
        }
        d["digest"] = canonical_digest(d)
        return d

    def write(self, path) -> Path:
        """Write the certificate as JSON, atomically, only if the independent check passes.

        Raises
        ------
        OutputExistsError
            The file exists (a certificate is never overwritten).
        OptionError
            Not certified, or the independent check of the serialised file fails (the
            reasons are given).
        """
        p = Path(path)
        if p.exists():
            raise OutputExistsError(f"{str(p)!r} exists; refusing to overwrite a certificate")
        data = self.to_dict()
        res = check_certificate(json.loads(json.dumps(data)))
        if not res.ok:
            raise OptionError("the independent check rejects the certificate, not written: "
                              + "; ".join(res.reasons))
        atomic_write_text(p, json.dumps(data, indent=2, allow_nan=False) + "\n")
        return p

    def summary(self) -> str:
        """A few lines for the terminal."""
        head = (f"{self.system} ({self.matrix}): {self.status}")
        lines = [head] + ["  " + s for s in textwrap.wrap(self.statement, 94)]
        if self.P is not None and self.ok:
            lines.append(f"  method {self.method} ({self.method_details.get('cells')} cells), "
                         f"gamma = {self.gamma:.6g} 1/s, margin = {self.margin:.3g} 1/s, "
                         f"cond(P) = {self.cond_P:.3g}, solver {self.solver.get('status')}")
        return "\n".join(lines)


@dataclass
class PaperClaim:
    """The paper's stability claims checked: P = I for (18), a P_O for (31).

    Attributes
    ----------
    system : str
    alpha_max : float
        Range |alpha| <= alpha_max [rad] of the claim.
    identity_holds : bool
        P = I is proven to work on the whole range (rigorous, same method as the
        certificates); false means the claim fails (see ``worst_alpha``).
    max_eig : float
        Largest eigenvalue of A + A^T on the sample grid (units 1/s, mixed state units).
    worst_alpha : float
        Angle [rad] (>= 0; A is even in alpha) where it occurs.
    alpha : numpy.ndarray, shape (N,)
    eig_curve : numpy.ndarray, shape (N,)
        lambda_max(A(alpha) + A(alpha)^T) at ``alpha``.
    identity_check : LyapunovCheck
    lmi : Certificate
        A common P found by LMI (gamma = 0) for the same range, or the statement why not.
    statement : str
    """

    system: str
    alpha_max: float
    identity_holds: bool
    max_eig: float
    worst_alpha: float
    alpha: np.ndarray
    eig_curve: np.ndarray
    identity_check: LyapunovCheck
    lmi: Certificate
    statement: str

    def to_dict(self) -> dict[str, Any]:
        return {"system": self.system, "alpha_max": self.alpha_max,
                "identity_holds": self.identity_holds, "max_eig_A_plus_AT": self.max_eig,
                "worst_alpha": self.worst_alpha, "lmi_status": self.lmi.status,
                "lmi_P": None if self.lmi.P is None or not self.lmi.ok else self.lmi.P.tolist(),
                "statement": self.statement}


# ----------------------------------------------------------------- input checks
def _check_system(system: Any) -> str:
    if system not in SYSTEMS:
        raise OptionError(f"unknown system {system!r}; expected one of {list(SYSTEMS)}")
    return system


def check_alpha_max(alpha_max: Any) -> float:
    """Validate a range half-width: a finite number with 0 < alpha_max < pi/2 [rad].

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


# ----------------------------------------------------------------- the engine
@dataclass
class Attempt:
    """One solve plus its independent check."""

    alpha_max: float
    gamma: float
    status: str
    P: np.ndarray | None
    check: LyapunovCheck | None
    edges: np.ndarray
    scaling: np.ndarray
    solver_status: str
    t: float | None
    message: str = ""

    def record(self) -> dict[str, Any]:
        return {"alpha_max": self.alpha_max, "gamma": self.gamma, "status": self.status,
                "cells": int(self.edges.size - 1),
                "solver_status": self.solver_status,
                "margin": None if self.check is None else self.check.margin}


class Engine:
    """Solve, check and bisect for one family; the SDP of each shape is built once.

    Parameters
    ----------
    family : AffineFamily
    method : {"auto", "polytope", "grid-chord"}
    cells : int, optional
        Cells of [0, alpha_max] (default :func:`default_cells`).
    kappa : float
        Bound on cond(P) in scaled coordinates (normalisation of the SDP).
    naive : bool
        Rebuild the cvxpy problem at every solve (benchmark baseline).
    max_cells : int, optional
        The grid-chord method doubles the cells up to this number when an attempt fails
        only because of the chord remainder (the LMI at the grid points alone is
        feasible). Default: 2 x ``cells``.
    """

    def __init__(self, family: AffineFamily, method: str = "auto", cells: int | None = None,
                 kappa: float = DEFAULT_KAPPA, naive: bool = False,
                 max_cells: int | None = None):
        self.family = family
        self.method = resolve_method(family, method)
        if cells is None:
            cells = default_cells(family, self.method)
        if not is_integer(cells) or cells < 1:
            raise OptionError(f"cells must be a positive integer, got {cells!r}")
        self.cells = int(cells)
        if not (isinstance(kappa, (int, float)) and math.isfinite(kappa) and kappa > 1):
            raise OptionError(f"kappa must be a number > 1, got {kappa!r}")
        self.kappa = float(kappa)
        self.naive = naive
        # one doubling by default: 4x costs about twice the time for ~1e-3 rad more
        self.max_cells = 2 * self.cells if max_cells is None else int(max_cells)
        self.current_cells = self.cells
        self.history: list[dict[str, Any]] = []
        self.solves = 0
        #: verified dual certificates by (alpha_max, gamma), stored in the certificate's limit
        self.proofs: dict[tuple[float, float], dict[str, Any]] = {}

    # -- one attempt ----------------------------------------------------------
    def _solve(self, V, W, R, g, kappa: float | None = None):
        from workbench.certify.lmi import lyapunov_problem, solve_lmi_naive

        self.solves += 1
        kappa = self.kappa if kappa is None else kappa
        if self.naive:
            return solve_lmi_naive(V, W, R, g, kappa)
        return lyapunov_problem(self.family.n, V.shape[0], W.shape[0]).solve(V, W, R, g, kappa)

    def _feasible_with_larger_kappa(self, alpha_max: float, gamma: float, cells: int) -> bool:
        """Does the solver find t > 0 when cond(D P D) may be 100 times larger? (a diagnosis)"""
        from workbench.certify.lmi import normalised_data

        disc = discretise(self.family, alpha_max, self.method, cells)
        V, W, R, g = normalised_data(disc, power_of_two_scaling(disc.V), gamma)
        if self.method != "grid-chord":
            W, R = W[:0], R[:, :0]
        t = self._solve(V, W, R, g, 100 * self.kappa).t
        return t is not None and t > 0

    def attempt(self, alpha_max: float, gamma: float) -> Attempt:
        """Solve and check once; grid-chord refines the cells while only the remainder fails.

        Within a bisection the cell count only grows (``self.current_cells``): the steps
        after a refinement start from the refined grid instead of failing again first.
        """
        cells = self.current_cells
        while True:
            at, grid_t = self._attempt(alpha_max, gamma, cells)
            if (at.status != "infeasible" or self.method != "grid-chord"
                    or 2 * cells > self.max_cells or not (grid_t is not None and grid_t > 0)):
                break
            cells *= 2
            self.current_cells = cells
        self.history.append(at.record())
        return at

    def _attempt(self, alpha_max: float, gamma: float, cells: int) -> tuple[Attempt, float | None]:
        from workbench.certify.lmi import normalised_data

        fam = self.family
        disc = discretise(fam, alpha_max, self.method, cells)
        d = power_of_two_scaling(disc.V)
        V, W, R, g = normalised_data(disc, d, gamma)
        if self.method != "grid-chord":      # no remainder terms: corners are the samples
            W, R = W[:0], R[:, :0]
        sol = self._solve(V, W, R, g)
        if sol.P is None or not np.all(np.isfinite(sol.P)):
            at = Attempt(alpha_max, gamma, "solver_failure", None, None, disc.edges, d,
                         sol.status, None, sol.message or "no finite P returned")
        else:
            P = sol.P / (d[:, None] * d[None, :])          # D^-1 P~ D^-1, exact
            # the inequality is homogeneous in P: normalise to lambda_min(P) = 1 (P >= I)
            lam0 = float(np.linalg.eigvalsh((P + P.T) / 2.0)[0])
            P = P / lam0 if lam0 > 0 else P
            P = (P + P.T) / 2.0
            chk = verify_lyapunov(fam, P, alpha_max, gamma, self.method, disc.edges, d)
            if chk.ok:
                status = "certified"
            elif sol.t is not None and sol.t > 0 and sol.status.startswith("optimal"):
                status = "inaccurate"      # the solver claims a margin the check does not find
            elif sol.status.startswith("optimal"):
                status = "infeasible"
            else:
                status = "solver_failure"
            at = Attempt(alpha_max, gamma, status, P, chk, disc.edges, d, sol.status, sol.t)
        grid_t = None
        if at.status == "infeasible" and self.method == "grid-chord" and 2 * cells <= self.max_cells:
            # is the LMI at the grid points alone feasible? (same problem, remainder off)
            grid_t = self._solve(V, W, np.zeros_like(R), g).t
        return at, grid_t

    # -- dual -----------------------------------------------------------------
    def nonexistence(self, alpha_max: float, gamma: float) -> bool:
        """True when a dual certificate proves no common P for |alpha| <= alpha_max."""
        from workbench.certify.lmi import NonexistenceLMI, nonexistence_problem

        fam = self.family
        m = max(self.cells + 1, 33)
        alphas = np.linspace(0.0, alpha_max, m)
        A = fam.evaluate(alphas)
        d = power_of_two_scaling(A)
        As = scale_matrices(A, d)
        c = 1.0 / np.max(np.linalg.norm(As, 2, axis=(1, 2)))
        prob = NonexistenceLMI(fam.n, m) if self.naive else nonexistence_problem(fam.n, m)
        Z, s, _st = prob.solve(As * c, 2 * gamma * c)
        self.solves += 1
        if Z is None or s is None or not s > 0:
            return False
        ok = verify_nonexistence(fam, alphas, Z, gamma, d).ok
        if ok:
            self.proofs[(float(alpha_max), float(gamma))] = {
                "alpha": [float(v) for v in alphas], "Z": np.asarray(Z, dtype=float).tolist(),
                "gamma": float(gamma), "scaling": [float(v) for v in d]}
        return ok

    # -- bisections -------------------------------------------------------------
    def maximal_range(self, gamma: float, tol: float = ALPHA_TOL, prove_limit: bool = True):
        """Largest certified alpha_max at decay rate ``gamma`` (bisection to ``tol``).

        Returns
        -------
        best : Attempt or None
            The certified attempt at the largest range (None: nothing certified).
        last : Attempt
            The last failed attempt (for the statement), or ``best``.
        limit : dict
        """
        lo, hi = 0.0, ALPHA_LIMIT
        best, last = None, None
        self.current_cells = self.cells
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            at = self.attempt(mid, gamma)
            if at.status == "certified":
                lo, best = mid, at
            else:
                hi, last = mid, at
        if best is None:
            at = self.attempt(min(ALPHA_MIN, tol), gamma)
            if at.status == "certified":
                best = at
            else:
                last = at
        if hi >= ALPHA_LIMIT:
            by = "domain"
        elif self._feasible_with_larger_kappa(hi if best is not None else last.alpha_max, gamma,
                                              int(last.edges.size - 1)):
            by = "kappa"
        elif best is None:
            by = "conditioning"
        else:
            by = "lmi"
        limit: dict[str, Any] = {"limited_by": by, "bisection_bracket": [lo, hi], "tolerance": tol}
        if prove_limit and hi < ALPHA_LIMIT:
            a_non = self._dual_bisect_alpha(lo, hi, gamma, tol)
            limit["alpha_nonexistence"] = a_non
            if a_non is not None:
                limit["alpha_nonexistence_proof"] = self.proofs[(float(a_non), float(gamma))]
        return best, last or best, limit

    def _dual_bisect_alpha(self, lo: float, hi: float, gamma: float, tol: float):
        """Smallest alpha (to ``tol``) above ``lo`` where non-existence is proven, or None."""
        a, step = hi, 4 * tol
        while not self.nonexistence(a, gamma):
            if a >= ALPHA_LIMIT - tol:
                return None
            lo, a = a, min(a + step, ALPHA_LIMIT - tol / 2)
            step *= 2
        while a - lo > tol:
            mid = 0.5 * (lo + a)
            if self.nonexistence(mid, gamma):
                a = mid
            else:
                lo = mid
        return a

    def decay_rate(self, alpha_max: float, tol: float = GAMMA_TOL, prove_limit: bool = True):
        """Largest certified gamma for |alpha| <= alpha_max (bisection to ``tol`` [1/s]).

        The upper end of the bisection is the frozen-alpha bound
        min_alpha (-max Re eig A(alpha)), which no common P can beat.
        """
        self.current_cells = self.cells
        first = self.attempt(alpha_max, 0.0)
        limit: dict[str, Any] = {}
        if first.status != "certified":
            if prove_limit and self.nonexistence(alpha_max, 0.0):
                limit["alpha_nonexistence"] = alpha_max
            return None, first, limit
        frozen = frozen_alpha_bound(self.family, alpha_max)
        hi = frozen * 1.01 + tol
        lo, best, last = 0.0, first, None
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            at = self.attempt(alpha_max, mid)
            if at.status == "certified":
                lo, best = mid, at
            else:
                hi, last = mid, at
        # the bound cond(D P D) <= kappa is what stops the bisection when relaxing it helps
        active = self._feasible_with_larger_kappa(alpha_max, hi, int(best.edges.size - 1))
        limit.update({"frozen_alpha_bound": frozen, "bisection_bracket": [lo, hi],
                      "tolerance": tol, "limited_by": "kappa" if active else "lmi"})
        if prove_limit:
            g = hi
            if self.nonexistence(alpha_max, g):
                top = g
                while top - lo > tol:
                    mid = 0.5 * (lo + top)
                    if self.nonexistence(alpha_max, mid):
                        top = mid
                    else:
                        lo = mid
                limit["gamma_nonexistence"] = top
                limit["gamma_nonexistence_proof"] = self.proofs[(float(alpha_max), float(top))]
            else:
                limit["gamma_nonexistence"] = None
        return best, last or best, limit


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


def _statement(system: str, matrix: str, at: Attempt, limit: dict) -> str:
    a = at.alpha_max
    rng = f"|alpha| <= {a:.4f} rad ({math.degrees(a):.2f} deg)"
    if at.status == "certified":
        # the checker re-derives this text from the file's values (check.certified_statement)
        return certified_statement(system, matrix, a, at.gamma, at.check.margin, at.P, limit)
    margin = "n/a" if at.check is None or not math.isfinite(at.check.margin) else \
        f"{at.check.margin:.4g} 1/s"
    gam = f" with decay rate {at.gamma:.4g} 1/s" if at.gamma > 0 else ""
    if at.status == "infeasible":
        proof = limit.get("alpha_nonexistence")
        if proof is not None and proof <= a:
            return (f"no common quadratic Lyapunov function{gam} for {rng}: none exists "
                    f"(proven by a dual certificate on the range); best margin found {margin}.")
        s = (f"no common quadratic Lyapunov function{gam} for {rng} was found (best margin "
             f"found {margin}, searched with cond(D P D) <= {limit.get('kappa', DEFAULT_KAPPA):.3g}); "
             f"non-existence is not proven")
        if limit.get("limited_by") == "conditioning":
            s += ("; even the smallest range fails: the frozen closed loop is so far from "
                  "normal (repeated eigenvalue) that any Lyapunov matrix is too ill-conditioned "
                  "for a numerical proof")
        elif proof is not None:
            s += f" (it is for |alpha| <= {proof:.4f} rad, dual certificate)"
        return s + "."
    if at.status == "inaccurate":
        why = "; ".join(at.check.reasons) if at.check else at.message
        return (f"inaccurate solve for {rng}: the solver (status {at.solver_status}) reported "
                f"a positive margin t = {at.t:.3g} but the independent check rejects its P: "
                f"{why}. No certificate.")
    return (f"solver failure for {rng}: status {at.solver_status}"
            + (f" ({at.message})" if at.message else "") + ". No certificate.")


def _build(engine: Engine, system: str, at: Attempt, limit: dict, params) -> Certificate:
    import cvxpy as cp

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
        status=at.status, statement=_statement(system, SYSTEMS[system][0], at, limit),
        checks=list(chk.checks) if chk is not None else [],
        solver={"name": "CLARABEL", "interface": f"cvxpy {cp.__version__}",
                "status": at.solver_status, "t_normalised": at.t, "kappa": engine.kappa,
                "solves": engine.solves, "problem": "built once per shape, re-solved"
                if not engine.naive else "rebuilt per solve"},
        params=params, cond_P=cond, alpha=alpha, max_eig=max_eig, local_rate=rate, limit=limit,
        history=list(engine.history),
        timestamp=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        workbench_version=__version__)


def certify(system: str, params=None, alpha_max: float | None = None, maximize: bool = False,
            gamma: float | None = None, *, method: str = "auto", cells: int | None = None,
            kappa: float = DEFAULT_KAPPA, prove_limit: bool = True,
            alpha_tol: float = ALPHA_TOL, gamma_tol: float = GAMMA_TOL) -> Certificate:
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

    Returns
    -------
    Certificate
        ``status == "certified"`` only when the independent check passed; otherwise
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
    engine = Engine(system_family(system, prm), method=method, cells=cells, kappa=kappa)
    if maximize:
        best, last, limit = engine.maximal_range(g or 0.0, tol=alpha_tol, prove_limit=prove_limit)
        at = best if best is not None else last
    elif g is None:
        best, last, limit = engine.decay_rate(a, tol=gamma_tol, prove_limit=prove_limit)
        at = best if best is not None else last
    else:
        at = engine.attempt(a, g)
        limit = {}
        if at.status == "infeasible" and prove_limit and engine.nonexistence(a, g):
            limit["alpha_nonexistence"] = a
    limit["kappa"] = engine.kappa
    return _build(engine, system, at, limit, prm)


def paper_claim_check(params=None, alpha_max: float = 1.0, system: str = "controller",
                      points: int = 801, lmi: Certificate | None = None) -> PaperClaim:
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
    name = "(18) A_R + A_R^T < 0" if system == "controller" else "P_O = I in (31)"
    verdict = ("holds (proven on the whole range)" if ident.ok else
               f"fails: lambda_max(A + A^T) = {curve[k]:.4g} > 0 at alpha = {alpha[k]:.4f} rad")
    other = ("a common P found by LMI: " + lmi.statement if lmi.ok
             else "no other constant P either: " + lmi.statement)
    return PaperClaim(system=system, alpha_max=a, identity_holds=ident.ok, max_eig=float(curve[k]),
                      worst_alpha=float(alpha[k]), alpha=alpha, eig_curve=curve,
                      identity_check=ident, lmi=lmi,
                      statement=f"Paper claim {name} for |alpha| <= {a:.4f} rad {verdict}. {other}")


@dataclass
class RangeMap:
    """Certified range and decay rate against one design parameter.

    Attributes
    ----------
    system : str
    parameter : str
        ``"s_R"`` or ``"s_O"`` [1/s].
    values : numpy.ndarray, shape (M,)
    alpha_max : numpy.ndarray, shape (M,)
        Largest certified range [rad] (nan: none).
    alpha_nonexistence : numpy.ndarray, shape (M,)
        Range from which no common P exists (dual proof) [rad] (nan: not proven / none).
    limited_by : list of str
        What ends each range bisection (see :attr:`Certificate.limit`).
    gamma : numpy.ndarray, shape (M,)
        Largest certified decay rate [1/s] on |alpha| <= ``gamma_alpha``.
    gamma_alpha : numpy.ndarray, shape (M,)
        Range used for ``gamma`` [rad]: ``gamma_fraction`` x ``alpha_max``.
    gamma_fraction : float
    """

    system: str
    parameter: str
    values: np.ndarray
    alpha_max: np.ndarray
    alpha_nonexistence: np.ndarray
    limited_by: list[str]
    gamma: np.ndarray
    gamma_alpha: np.ndarray
    gamma_fraction: float

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("system", "parameter", "values", "alpha_max",
                                              "alpha_nonexistence", "limited_by", "gamma",
                                              "gamma_alpha", "gamma_fraction")}


def range_map(system: str, parameter: str, values, params=None,
              gamma_fraction: float = 0.5, **kwargs) -> RangeMap:
    """Certified alpha_max, and the decay rate on a fraction of it, against s_R or s_O.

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

    The SDP of each shape is built once and re-solved for every value.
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


__all__ = ["ALPHA_LIMIT", "Attempt", "Certificate", "DEFAULT_KAPPA", "Engine", "PaperClaim",
           "RangeMap", "STATUSES", "certify", "check_alpha_max", "paper_claim_check",
           "range_map"]
