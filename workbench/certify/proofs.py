"""The mathematics of the solver-free checks: a Lyapunov matrix against A(alpha) on a
range, and a dual certificate that no common one exists.

Nothing here imports cvxpy or calls an SDP solver: the checks rebuild A(alpha) from the
parameter set with the workbench's exported CasADi functions
(:func:`workbench.design.evaluate`), take the P of the certificate as given, and test

* P = P^T exactly and P > 0 (Cholesky and eigenvalues, in the power-of-two scaled
  coordinates z = D^-1 x, where congruence with D is exact);
* the Lyapunov inequality A(alpha)^T P + P A(alpha) + 2 gamma P < 0 for every
  |alpha| <= alpha_max, by the method stated in the certificate (see
  :mod:`workbench.certify.family` for why each method is a proof): the polytope
  method at the corners of the theta boxes of its cells, the grid-chord method at its
  grid points plus the proven chord-error remainder.

Each eigenvalue test carries a tolerance of :data:`~workbench.certify.family.TOL_REL`
times ||A|| ||P|| (Frobenius norms), far above the floating-point error of forming the
matrices and of the symmetric eigenvalue solver.

:func:`verify_nonexistence` checks the dual certificate that no common quadratic
Lyapunov function exists at given sample angles. The kinds of LMI
(:mod:`workbench.certify.lmi_kinds`) prove their candidates with these functions, and the
certificate checker (:mod:`workbench.certify.check`) re-runs them on a file's numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from workbench.certify.family import (
    TOL_REL, AffineFamily, box_corners, chord_error_bounds, scale_matrices, theta_box,
)
from workbench.protocol import ResultProtocol

#: The methods :func:`verify_lyapunov` proves by.
CHECKABLE_METHODS = ("polytope", "grid-chord")


def is_finite_number(v: Any) -> bool:
    """True for an int or float (not a bool) that is finite (a certificate's number).

    Parameters
    ----------
    v : object

    Returns
    -------
    bool

    Examples
    --------
    >>> is_finite_number(1.5), is_finite_number(True), is_finite_number(10 ** 400)
    (True, False, False)
    """
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:          # an integer beyond the floating-point range
        return False


def rel_close(a: Any, b: float, rtol: float) -> bool:
    """True when ``a`` is a finite number within ``rtol`` (relative) of ``b``.

    Parameters
    ----------
    a : object
        A certificate's value.
    b : float
        The re-derived value.
    rtol : float
        Relative tolerance.

    Returns
    -------
    bool
    """
    return is_finite_number(a) and abs(float(a) - b) <= rtol * max(abs(b), 1e-300)


@dataclass
class LyapunovCheck(ResultProtocol):
    """Result of :func:`verify_lyapunov`.

    Attributes
    ----------
    ok : bool
        Every check passed: P > 0 and the inequality holds on the whole range.
    reasons : list of str
        Why not, one line per failed check (empty when ``ok``).
    checks : list of dict
        ``{"name", "passed", "detail"}`` for every check run.
    margin : float
        Proven extra decay rate [1/s]: A^T P + P A <= -2 (gamma + margin) P on the
        range; negative when the inequality is violated (the best P then misses by it).
    bound : float
        Upper bound of lambda_max(D (A^T P + P A + 2 gamma P) D) over the range
        (scaled coordinates, tolerance included); < 0 when ``ok``.
    worst_alpha : float
        Angle [rad] (in [0, alpha_max]) of the cell with the largest bound.
    cell_bounds : numpy.ndarray, shape (C,)
        The bound per cell.
    cond_P : float
        Condition number of P in the scaled coordinates.
    """

    ok: bool
    reasons: list[str]
    checks: list[dict[str, Any]]
    margin: float
    bound: float
    worst_alpha: float
    cell_bounds: np.ndarray
    cond_P: float

    def to_dict(self) -> dict[str, Any]:
        """The fields by name (``cell_bounds`` as a list)."""
        return {"ok": bool(self.ok), "reasons": list(self.reasons), "checks": list(self.checks),
                "margin": self.margin, "bound": self.bound, "worst_alpha": self.worst_alpha,
                "cell_bounds": np.asarray(self.cell_bounds).tolist(), "cond_P": self.cond_P}

    def text(self) -> str:
        """One line per check run: ``[ok]`` or ``[FAIL]``, its name and detail."""
        return "\n".join(f"[{'ok' if c['passed'] else 'FAIL'}] {c['name']}: {c['detail']}"
                         for c in self.checks)

    def plot(self, ax: Any = None) -> Any:
        """The bound per cell (:func:`workbench.certify.plots.plot_cell_bounds`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.certify.plots import plot_cell_bounds

        return plot_cell_bounds(self, ax=ax)


def _check(checks: list, reasons: list, name: str, passed: bool, detail: str) -> bool:
    checks.append({"name": name, "passed": bool(passed), "detail": detail})
    if not passed:
        reasons.append(f"{name}: {detail}")
    return bool(passed)


def _lmax_sym(M: np.ndarray) -> np.ndarray:
    return np.linalg.eigvalsh((M + np.swapaxes(M, -1, -2)) / 2.0)[..., -1]


def verify_lyapunov(family: AffineFamily, P: ArrayLike, alpha_max: float, gamma: float, method: str,
                    edges: ArrayLike, scaling: ArrayLike | None = None,
                    tol_rel: float = TOL_REL) -> LyapunovCheck:
    """Check V = x^T P x against A(alpha) on |alpha| <= alpha_max without an SDP solver.

    Parameters
    ----------
    family : AffineFamily
        A(alpha) (for the design's systems from :func:`system_family`).
    P : array_like, shape (n, n)
        Lyapunov matrix in the original coordinates (units of the states).
    alpha_max : float
        Half-width of the range [rad].
    gamma : float
        Decay rate [1/s] in A^T P + P A + 2 gamma P < 0.
    method : {"polytope", "grid-chord"}
    edges : array_like, shape (C + 1,)
        Cell edges / grid points; must start at 0 and end at ``alpha_max``.
    scaling : array_like, shape (n,), optional
        Powers of two d of the coordinates z = D^-1 x used for the arithmetic
        (all ones when omitted).
    tol_rel : float
        Relative tolerance of each eigenvalue test, times ||A|| ||P|| (default
        :data:`~workbench.certify.family.TOL_REL`).

    Returns
    -------
    LyapunovCheck
    """
    checks: list[dict[str, Any]] = []
    reasons: list[str] = []
    n = family.n
    fail = LyapunovCheck(False, reasons, checks, -math.inf, math.inf, math.nan,
                         np.zeros(0), math.inf)
    P = np.asarray(P, dtype=float)
    if P.shape != (n, n) or not np.all(np.isfinite(P)):
        _check(checks, reasons, "P shape", False,
               f"P must be a finite {n}x{n} matrix for the {family.name}, got shape {P.shape}")
        return fail
    if not _check(checks, reasons, "P symmetric", np.array_equal(P, P.T),
                  "P == P^T exactly" if np.array_equal(P, P.T) else
                  f"P is not symmetric (max |P - P^T| = {np.max(np.abs(P - P.T)):.3g})"):
        return fail
    d = np.ones(n) if scaling is None else np.asarray(scaling, dtype=float)
    m_, _e = np.frexp(d) if d.shape == (n,) else (None, None)
    if not _check(checks, reasons, "scaling", d.shape == (n,) and np.all(d > 0)
                  and np.all(np.isfinite(d)) and np.all(m_ == 0.5),
                  f"scaling must be {n} positive powers of two, got {d.tolist()}"
                  if not (d.shape == (n,) and np.all(m_ == 0.5) and np.all(d > 0))
                  else "diagonal powers of two (exact congruence)"):
        return fail
    Pt = P * d[:, None] * d[None, :]                   # D P D, exact
    lam_P = np.linalg.eigvalsh(Pt)
    try:
        np.linalg.cholesky(Pt)
        chol = True
    except np.linalg.LinAlgError:
        chol = False
    pd_ok = chol and lam_P[0] > tol_rel * np.linalg.norm(Pt)
    if not _check(checks, reasons, "P positive definite", pd_ok,
                  f"Cholesky succeeds, eigenvalues of D P D in [{lam_P[0]:.6g}, {lam_P[-1]:.6g}]"
                  if pd_ok else f"P is not positive definite: smallest eigenvalue of D P D "
                  f"is {lam_P[0]:.6g}" + ("" if chol else " (Cholesky fails)")):
        return fail
    cond = float(lam_P[-1] / lam_P[0])
    e = np.asarray(edges, dtype=float).ravel()
    cover = (e.size >= 2 and np.all(np.isfinite(e)) and e[0] == 0.0 and e[-1] == alpha_max
             and np.all(np.diff(e) > 0) and alpha_max < math.pi / 2)
    if not _check(checks, reasons, "range covered", cover,
                  f"{e.size - 1} cells cover [0, {alpha_max!r}] (A is even in alpha)" if cover
                  else f"the cells must increase from 0 to alpha_max = {alpha_max!r} < pi/2; got "
                  f"{e.size} edges from {float(e[0]) if e.size else None!r} to "
                  f"{float(e[-1]) if e.size else None!r}"):
        return fail
    derr = family.decomposition_error(np.concatenate([e, -e, np.linspace(0, alpha_max, 97)]))
    if not _check(checks, reasons, "affine decomposition", derr < 1e-10,
                  f"A0 + sum theta_k A_k matches the exported CasADi function to {derr:.2g}"):
        return fail
    nP = np.linalg.norm(Pt)
    if method == "polytope":
        lo, hi = theta_box(family.monomials, e)
        K = family.K
        corners = box_corners(K)
        th = np.where(corners[None], hi[:, None, :], lo[:, None, :])        # (C, 2^K, K)
        V = scale_matrices(family.at_theta(th.reshape(th.shape[0] * th.shape[1], K)), d)
        M = np.swapaxes(V, 1, 2) @ Pt + Pt @ V + 2 * gamma * Pt
        tol = tol_rel * (2 * np.linalg.norm(V, axis=(1, 2)) * nP + 2 * gamma * nP)
        lam = _lmax_sym(M) + tol
        cell = lam.reshape(e.size - 1, -1).max(axis=1)
        desc = (f"A^T P + P A + 2 gamma P < 0 at all {V.shape[0]} corners of the theta boxes "
                f"of {e.size - 1} cell(s)")
    elif method == "grid-chord":
        A = scale_matrices(family.evaluate(e), d)
        M = np.swapaxes(A, 1, 2) @ Pt + Pt @ A + 2 * gamma * Pt
        tol = tol_rel * (2 * np.linalg.norm(A, axis=(1, 2)) * nP + 2 * gamma * nP)
        # the chord argument is about the affine form; add its measured distance from the
        # CasADi values at the grid points (Weyl: |lambda change| <= 2 ||P|| ||dA||)
        dA = np.linalg.norm(A - scale_matrices(family.affine(e), d), 2, axis=(1, 2))
        lam = _lmax_sym(M) + tol + 2 * np.linalg.norm(Pt, 2) * dA
        ebar, sign = chord_error_bounds(family.monomials, e)
        W = scale_matrices(family.A * sign[:, None, None], d)
        MW = -(np.swapaxes(W, 1, 2) @ Pt + Pt @ W)
        tau = np.maximum(0.0, _lmax_sym(MW)) + tol_rel * 2 * np.linalg.norm(W, axis=(1, 2)) * nP
        cell = np.maximum(lam[:-1], lam[1:]) + ebar @ tau
        desc = (f"max over the two grid points of each of {e.size - 1} cells plus the proven "
                f"chord remainder sum_k ebar_k tau_k < 0")
    else:
        _check(checks, reasons, "method", False,
               f"unknown method {method!r}; expected one of {list(CHECKABLE_METHODS)}")
        return fail
    bound = float(cell.max())
    worst = int(np.argmax(cell))
    margin = -bound / (2 * lam_P[-1])
    ok = bound < 0
    _check(checks, reasons, "Lyapunov inequality", ok,
           f"{desc}: largest bound {bound:.6g} (scaled), proven decay rate "
           f"gamma + margin = {gamma + margin:.6g} 1/s" if ok else
           f"violated: bound {bound:.6g} >= 0 on the cell [{e[worst]:.6g}, {e[worst + 1]:.6g}] rad "
           f"(margin {margin:.6g} 1/s)")
    return LyapunovCheck(ok=ok, reasons=reasons, checks=checks, margin=float(margin),
                         bound=bound, worst_alpha=float(0.5 * (e[worst] + e[worst + 1])),
                         cell_bounds=cell, cond_P=cond)


@dataclass
class NonexistenceCheck(ResultProtocol):
    """Result of :func:`verify_nonexistence`.

    Attributes
    ----------
    ok : bool
        The dual certificate proves that no common P >= 0, P != 0 exists.
    lam_min : float
        Smallest eigenvalue of sum_j (A_j Z_j + Z_j A_j^T + 2 gamma Z_j), scaled
        coordinates, after the tolerance (> 0 when ``ok``).
    reasons : list of str
    """

    ok: bool
    lam_min: float
    reasons: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The fields by name."""
        return {"ok": bool(self.ok), "lam_min": self.lam_min, "reasons": list(self.reasons)}


def verify_nonexistence(family: AffineFamily, alpha: ArrayLike, Z: ArrayLike, gamma: float,
                        scaling: ArrayLike | None = None,
                        tol_rel: float = TOL_REL) -> NonexistenceCheck:
    """Check a dual certificate that no common quadratic Lyapunov function exists.

    If Z_j >= 0 and S = sum_j (A_j Z_j + Z_j A_j^T + 2 gamma Z_j) > 0, then any P >= 0,
    P != 0 with A_j^T P + P A_j + 2 gamma P <= 0 for all j would give
    0 < <P, S> = sum_j <A_j^T P + P A_j + 2 gamma P, Z_j> <= 0.

    Parameters
    ----------
    family : AffineFamily
    alpha : array_like, shape (m,)
        Sample angles [rad] (A_j = A(alpha_j) from the exported function).
    Z : array_like, shape (m, n, n)
        Dual matrices in the scaled coordinates; projected onto the PSD cone first.
    gamma : float
    scaling : array_like, shape (n,), optional
        Powers of two of the scaled coordinates.
    tol_rel : float
        Relative tolerance of the test, times sum 2 ||A|| ||Z|| (default
        :data:`~workbench.certify.family.TOL_REL`).

    Returns
    -------
    NonexistenceCheck
    """
    n = family.n
    d = np.ones(n) if scaling is None else np.asarray(scaling, dtype=float)
    Z = np.asarray(Z, dtype=float)
    A = scale_matrices(family.evaluate(alpha), d)
    if Z.shape != A.shape or not np.all(np.isfinite(Z)):
        return NonexistenceCheck(False, -math.inf, [f"Z must have shape {A.shape}"])
    Zs = (Z + np.swapaxes(Z, 1, 2)) / 2
    w, U = np.linalg.eigh(Zs)
    Zp = (U * np.maximum(w, 0.0)[:, None, :]) @ np.swapaxes(U, 1, 2)   # PSD projection
    S = A @ Zp + Zp @ np.swapaxes(A, 1, 2) + 2 * gamma * Zp
    Ssum = S.sum(axis=0)
    tol = tol_rel * float(np.sum(2 * np.linalg.norm(A, axis=(1, 2)) * np.linalg.norm(Zp, axis=(1, 2))
                                 + 2 * gamma * np.linalg.norm(Zp, axis=(1, 2))))
    lam = float(np.linalg.eigvalsh((Ssum + Ssum.T) / 2)[0] - tol)
    ok = lam > 0 and float(np.trace(Zp.sum(axis=0))) > 0
    return NonexistenceCheck(ok, lam, [] if ok else [
        f"the dual matrix sum is not positive definite (lambda_min - tol = {lam:.3g})"])


def frozen_alpha_bound(family: AffineFamily, alpha_max: float) -> float:
    """min over 65 angles in [0, alpha_max] of -max Re eig A(alpha) [1/s]: no common P beats it.

    Parameters
    ----------
    family : AffineFamily
    alpha_max : float
        Range [rad].

    Returns
    -------
    float
        The bound on any common decay rate [1/s].
    """
    eig = np.linalg.eigvals(family.evaluate(np.linspace(0.0, alpha_max, 65)))
    return float(np.min(-eig.real.max(axis=1)))


__all__ = ["CHECKABLE_METHODS", "LyapunovCheck", "NonexistenceCheck", "frozen_alpha_bound",
           "is_finite_number", "rel_close", "verify_lyapunov", "verify_nonexistence"]
