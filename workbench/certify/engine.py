"""The certificate search: solve the LMI, check the solver's P independently, bisect.

An :class:`Engine` serves one affine family A(alpha) and one kind of LMI
(:class:`~workbench.certify.lmi_kinds.LMIKind`, default the common Lyapunov function).
:meth:`Engine.attempt` solves the kind's SDP for a range and a decay rate (the problem of
each shape is built once and re-solved with new data), turns the solver's P into a proof
by the kind's solver-free :meth:`~workbench.certify.lmi_kinds.LMIKind.prove` and
classifies the outcome as a :class:`~workbench.status.CertificateStatus`.
:meth:`Engine.nonexistence` does the same for the kind's dual LMI (a proof that no common
P exists). The largest range
(:meth:`Engine.maximal_range`), the largest decay rate (:meth:`Engine.decay_rate`) and
where non-existence begins are all found by the one :func:`bisect`.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Any, Callable, Generic, TypeVar

import numpy as np

from workbench.certify.family import (
    DEFAULT_KAPPA, AffineFamily, default_cells, discretise, power_of_two_scaling, resolve_method,
    scale_matrices,
)
from workbench.certify.lmi_kinds import COMMON_LYAPUNOV, LMIKind
from workbench.certify.proofs import LyapunovCheck, frozen_alpha_bound
from workbench.design import ALPHA_LIMIT
from workbench.errors import OptionError
from workbench.status import CertificateStatus, LimitedBy
from workbench.validate import is_integer

#: Bisection tolerances: alpha_max [rad], gamma [1/s].
ALPHA_TOL = 1e-3
GAMMA_TOL = 1e-3
#: Smallest range tried when the bisection finds nothing [rad].
ALPHA_MIN = 1e-3

T = TypeVar("T")


@dataclass(frozen=True)
class Bracket(Generic[T]):
    """The end of a bisection: ``accept`` holds at ``lo`` and fails at ``hi``.

    Attributes
    ----------
    lo, hi : float
        The final bracket, ``hi - lo <= tol``.
    at_lo, at_hi : object or None
        The probe's result at ``lo`` and at ``hi`` (None: that end was never probed, it
        is the initial one).
    """

    lo: float
    hi: float
    at_lo: T | None = None
    at_hi: T | None = None


def bisect(probe: Callable[[float], T], lo: float, hi: float, tol: float,
           accept: Callable[[T], bool] = bool, *, rtol: float = 0.0) -> Bracket[T]:
    """Bisect [lo, hi] to a width <= ``tol`` for a test that holds below a threshold.

    Parameters
    ----------
    probe : callable
        ``probe(x)`` computes the result at x (an attempt, a proof).
    lo, hi : float
        Initial bracket; ``lo`` is taken to pass and ``hi`` to fail (neither is probed).
    tol : float
        Final width of the bracket.
    accept : callable
        ``accept(probe(x))`` is true when x passes (default: the result's truth value).
    rtol : float
        Relative width: with ``rtol > 0`` the bisection stops at a width
        <= max(``tol``, ``rtol`` |hi|) (default 0: ``tol`` alone).

    Returns
    -------
    Bracket
        The final ``lo`` (passing) and ``hi`` (failing), with the probe's results there.

    Examples
    --------
    >>> b = bisect(lambda x: x * x <= 2.0, 0.0, 2.0, 1e-6)
    >>> round(b.lo, 5), b.at_lo
    (1.41421, True)
    """
    at_lo = at_hi = None
    while hi - lo > (max(tol, rtol * abs(hi)) if rtol else tol):
        mid = 0.5 * (lo + hi)
        res = probe(mid)
        if accept(res):
            lo, at_lo = mid, res
        else:
            hi, at_hi = mid, res
    return Bracket(lo, hi, at_lo, at_hi)


@dataclass
class Attempt:
    """One solve plus its independent check.

    Attributes
    ----------
    alpha_max : float
        Range |alpha| <= alpha_max [rad].
    gamma : float
        Decay rate [1/s].
    status : CertificateStatus
    P : numpy.ndarray or None, shape (n, n)
        The solver's P (original coordinates, lambda_min(P) = 1), None when none.
    check : LyapunovCheck or None
        The independent check of P.
    edges : numpy.ndarray, shape (cells + 1,)
        Cell edges of [0, alpha_max], in rad.
    scaling : numpy.ndarray, shape (n,)
        Powers of two of the diagonal scaling D.
    solver_status : str
    t : float or None
        The solver's normalised margin.
    message : str
        The solver's message on a failure.
    """

    alpha_max: float
    gamma: float
    status: CertificateStatus
    P: np.ndarray | None
    check: LyapunovCheck | None
    edges: np.ndarray
    scaling: np.ndarray
    solver_status: str
    t: float | None
    message: str = ""

    @property
    def certified(self) -> bool:
        """True when P passed the independent check."""
        return self.status == CertificateStatus.CERTIFIED

    def record(self) -> dict[str, Any]:
        """The attempt as an entry of :attr:`Certificate.history`."""
        return {"alpha_max": self.alpha_max, "gamma": self.gamma, "status": self.status,
                "cells": int(self.edges.size - 1),
                "solver_status": self.solver_status,
                "margin": None if self.check is None else self.check.margin}


def _certified(at: Attempt) -> bool:
    return at.certified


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
    kind : LMIKind
        The kind of LMI searched and proven (default
        :data:`~workbench.certify.lmi_kinds.COMMON_LYAPUNOV`).
    """

    def __init__(self, family: AffineFamily, method: str = "auto", cells: int | None = None,
                 kappa: float = DEFAULT_KAPPA, naive: bool = False,
                 max_cells: int | None = None, kind: LMIKind = COMMON_LYAPUNOV):
        if not isinstance(kind, LMIKind):
            raise OptionError(f"kind must be an LMIKind, got {kind!r}")
        self.kind = kind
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
        self.solves += 1
        kappa = self.kappa if kappa is None else kappa
        if self.naive:
            return self.kind.naive(V, W, R, g, kappa)
        return self.kind.problem(self.family.n, V.shape[0], W.shape[0]).solve(V, W, R, g, kappa)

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

        Parameters
        ----------
        alpha_max : float
            Range |alpha| <= alpha_max [rad].
        gamma : float
            Decay rate [1/s].

        Returns
        -------
        Attempt
        """
        cells = self.current_cells
        while True:
            at, grid_t = self._attempt(alpha_max, gamma, cells)
            if (at.status != CertificateStatus.INFEASIBLE or self.method != "grid-chord"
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
            at = Attempt(alpha_max, gamma, CertificateStatus.SOLVER_FAILURE, None, None,
                         disc.edges, d, sol.status, None, sol.message or "no finite P returned")
        else:
            P = sol.P / (d[:, None] * d[None, :])          # D^-1 P~ D^-1, exact
            # the inequality is homogeneous in P: normalise to lambda_min(P) = 1 (P >= I)
            lam0 = float(np.linalg.eigvalsh((P + P.T) / 2.0)[0])
            P = P / lam0 if lam0 > 0 else P
            P = (P + P.T) / 2.0
            chk = self.kind.prove(fam, P, alpha_max, gamma, self.method, disc.edges, d)
            if chk.ok:
                status = CertificateStatus.CERTIFIED
            elif sol.t is not None and sol.t > 0 and sol.status.startswith("optimal"):
                # the solver claims a margin the check does not find
                status = CertificateStatus.INACCURATE
            elif sol.status.startswith("optimal"):
                status = CertificateStatus.INFEASIBLE
            else:
                status = CertificateStatus.SOLVER_FAILURE
            at = Attempt(alpha_max, gamma, status, P, chk, disc.edges, d, sol.status, sol.t)
        grid_t = None
        if (at.status == CertificateStatus.INFEASIBLE and self.method == "grid-chord"
                and 2 * cells <= self.max_cells):
            # is the LMI at the grid points alone feasible? (same problem, remainder off)
            grid_t = self._solve(V, W, np.zeros_like(R), g).t
        return at, grid_t

    # -- dual -----------------------------------------------------------------
    def nonexistence(self, alpha_max: float, gamma: float) -> bool:
        """True when a dual certificate proves no common P for |alpha| <= alpha_max.

        Parameters
        ----------
        alpha_max : float
            Range [rad].
        gamma : float
            Decay rate [1/s].

        Returns
        -------
        bool
            The verified proof is kept in :attr:`proofs` (always False for a kind without
            a dual LMI).
        """
        dual = self.kind.dual
        if dual is None:
            return False
        fam = self.family
        m = max(self.cells + 1, 33)
        alphas = np.linspace(0.0, alpha_max, m)
        A = fam.evaluate(alphas)
        d = power_of_two_scaling(A)
        As = scale_matrices(A, d)
        c = 1.0 / np.max(np.linalg.norm(As, 2, axis=(1, 2)))
        if self.naive:
            Z, s, _st = dual.naive(As * c, 2 * gamma * c)
        else:
            Z, s, _st = dual.problem(fam.n, m).solve(As * c, 2 * gamma * c)
        self.solves += 1
        if Z is None or s is None or not s > 0:
            return False
        ok = dual.prove(fam, alphas, Z, gamma, d).ok
        if ok:
            self.proofs[(float(alpha_max), float(gamma))] = {
                "alpha": [float(v) for v in alphas], "Z": np.asarray(Z, dtype=float).tolist(),
                "gamma": float(gamma), "scaling": [float(v) for v in d]}
        return ok

    # -- bisections -------------------------------------------------------------
    def maximal_range(self, gamma: float, tol: float = ALPHA_TOL, prove_limit: bool = True
                      ) -> tuple[Attempt | None, Attempt, dict[str, Any]]:
        """Largest certified alpha_max at decay rate ``gamma`` (bisection to ``tol``).

        Parameters
        ----------
        gamma : float
            Decay rate [1/s].
        tol : float
            Tolerance of the bisection [rad].
        prove_limit : bool
            Also bisect, by the dual LMI, where no common P exists.

        Returns
        -------
        best : Attempt or None
            The certified attempt at the largest range (None: nothing certified).
        last : Attempt
            The last failed attempt (for the statement), or ``best``.
        limit : dict
        """
        self.current_cells = self.cells
        br = bisect(lambda a: self.attempt(a, gamma), 0.0, ALPHA_LIMIT, tol, accept=_certified)
        lo, hi, best, last = br.lo, br.hi, br.at_lo, br.at_hi
        if best is None:
            at = self.attempt(min(ALPHA_MIN, tol), gamma)
            if at.certified:
                best = at
            else:
                last = at
        if hi >= ALPHA_LIMIT:
            by = LimitedBy.DOMAIN
        elif self._feasible_with_larger_kappa(hi if best is not None else last.alpha_max, gamma,
                                              int(last.edges.size - 1)):
            by = LimitedBy.KAPPA
        elif best is None:
            by = LimitedBy.CONDITIONING
        else:
            by = LimitedBy.LMI
        limit: dict[str, Any] = {"limited_by": by, "bisection_bracket": [lo, hi], "tolerance": tol}
        if prove_limit and hi < ALPHA_LIMIT:
            a_non = self._dual_bisect_alpha(lo, hi, gamma, tol)
            limit["alpha_nonexistence"] = a_non
            if a_non is not None:
                limit["alpha_nonexistence_proof"] = self.proofs[(float(a_non), float(gamma))]
        return best, last if last is not None else best, limit

    def _dual_bisect_alpha(self, lo: float, hi: float, gamma: float, tol: float) -> float | None:
        """Smallest alpha (to ``tol``) above ``lo`` where non-existence is proven, or None."""
        a, step = hi, 4 * tol
        # widen the bracket until non-existence is proven at its top (or the domain ends)
        while not self.nonexistence(a, gamma):
            if a >= ALPHA_LIMIT - tol:
                return None
            lo, a = a, min(a + step, ALPHA_LIMIT - tol / 2)
            step *= 2
        return bisect(lambda x: self.nonexistence(x, gamma), lo, a, tol, accept=operator.not_).hi

    def decay_rate(self, alpha_max: float, tol: float = GAMMA_TOL, prove_limit: bool = True
                   ) -> tuple[Attempt | None, Attempt, dict[str, Any]]:
        """Largest certified gamma for |alpha| <= alpha_max (bisection to ``tol`` [1/s]).

        The upper end of the bisection is the frozen-alpha bound
        min_alpha (-max Re eig A(alpha)), which no common P can beat.

        Parameters
        ----------
        alpha_max : float
            Range [rad].
        tol : float
            Tolerance of the bisection [1/s].
        prove_limit : bool
            Also bisect, by the dual LMI, the decay rate no common P reaches.

        Returns
        -------
        best : Attempt or None
            The certified attempt with the largest decay rate (None: not even gamma = 0).
        last : Attempt
            The last failed attempt, or ``best``.
        limit : dict
        """
        self.current_cells = self.cells
        first = self.attempt(alpha_max, 0.0)
        limit: dict[str, Any] = {}
        if not first.certified:
            if prove_limit and self.nonexistence(alpha_max, 0.0):
                limit["alpha_nonexistence"] = alpha_max
            return None, first, limit
        frozen = frozen_alpha_bound(self.family, alpha_max)
        br = bisect(lambda g: self.attempt(alpha_max, g), 0.0, frozen * 1.01 + tol, tol,
                    accept=_certified)
        lo, hi = br.lo, br.hi
        best = br.at_lo if br.at_lo is not None else first
        last = br.at_hi
        # the bound cond(D P D) <= kappa is what stops the bisection when relaxing it helps
        active = self._feasible_with_larger_kappa(alpha_max, hi, int(best.edges.size - 1))
        limit.update({"frozen_alpha_bound": frozen, "bisection_bracket": [lo, hi],
                      "tolerance": tol,
                      "limited_by": LimitedBy.KAPPA if active else LimitedBy.LMI})
        if prove_limit:
            if self.nonexistence(alpha_max, hi):
                top = bisect(lambda g: self.nonexistence(alpha_max, g), lo, hi, tol,
                             accept=operator.not_).hi
                limit["gamma_nonexistence"] = top
                limit["gamma_nonexistence_proof"] = self.proofs[(float(alpha_max), float(top))]
            else:
                limit["gamma_nonexistence"] = None
        return best, last if last is not None else best, limit


__all__ = ["ALPHA_MIN", "ALPHA_TOL", "Attempt", "Bracket", "Engine", "GAMMA_TOL", "bisect"]
