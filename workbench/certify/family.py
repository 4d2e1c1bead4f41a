"""Affine families A(alpha) and rigorous bounds on their variation (no SDP solver here).

Why the guarantee holds between grid points
-------------------------------------------
Every derived matrix of the design depends on alpha only through si(alpha) =
sin(alpha)/alpha and cos(alpha). Expanding each entry of the SymPy closed form
(:func:`workbench.design.derive.compact_derivation`) into monomials gives the exact
affine form

    A(alpha) = A_0 + sum_k theta_k(alpha) A_k,    theta_k = si^i_k cos^j_k,

with constant matrices A_k(p) (a symbolic identity; :func:`system_family` also checks
it numerically against the exported CasADi function). Since si and cos are even,
A(-alpha) = A(alpha) and the range [-alpha_max, alpha_max] reduces to [0, alpha_max].
Two ways to cover the continuum are offered:

``"polytope"`` (vertex method)
    The range is cut into cells; on each cell every theta_k lies in an interval that is
    bounded rigorously (the monomials used here are monotone on [0, pi/2), see
    :func:`monotonicity`, so the end values bound them; otherwise interval
    arithmetic on si and cos is used). Because M(theta) = A(theta)^T P + P A(theta)
    + 2 gamma P is affine in theta, M <= 0 at the 2^K corners of each box implies
    M <= 0 on the box (every point of a box is a convex combination of its corners),
    hence on the curve. With one monomial (the observer: theta = cos) the box is the
    segment [cos(alpha_max), 1] itself, so the test is exact: necessary and sufficient.
``"grid-chord"`` (dense grid plus a proven bound on the variation)
    On a cell [l, u] of width h write alpha = (1 - s) l + s u. Then
    A(alpha) = (1 - s) A(l) + s A(u) - sum_k e_k(alpha) A_k with the chord error
    e_k = chord_k - theta_k, and |e_k| <= h^2/8 max_cell |theta_k''|. Each monomial
    used is convex or concave on [0, pi/2) (its sign of e_k is known) and |theta_k''|
    is monotone on the cell (see :func:`curvature_class`), so max |theta_k''| is a
    point value. Writing W_k = sigma_k A_k (sigma_k = +1 convex, -1 concave) and
    tau_k = max(0, lambda_max(-(W_k^T P + P W_k))):

        lambda_max(M(alpha)) <= max(lambda_max M(l), lambda_max M(u)) + sum_k ebar_k tau_k,

    (convexity of lambda_max and Weyl's inequality). The check evaluates M at the grid
    points with the exported CasADi function, adds 2 ||P|| times the measured distance
    between those values and the affine form there, and adds the proven remainder.

Both arguments are carried out in coordinates z = D^-1 x with a diagonal scaling D of
exact powers of two (so D^-1 A D and D P D are computed without rounding, and
congruence preserves definiteness). Floating-point errors of forming M and of its
eigenvalues (below n * 1e-16 * ||A|| ||P||) are covered by a relative tolerance of
:data:`TOL_REL`, seven orders of magnitude larger.

What the argument assumes: the symbolic identity above (exact algebra), the elementary
monotonicity/convexity facts stated in :func:`monotonicity` and :func:`curvature_class`
(also checked numerically by the tests), np.sin/np.cos within a few ulp, and a backward
stable symmetric eigensolver. It is floating-point arithmetic with explicit margins, not
interval arithmetic.

The SDPs that search for P are in :mod:`workbench.certify.lmi`; this module and
:mod:`workbench.certify.check` do not import cvxpy.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable
from collections.abc import Sequence

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
import sympy as sp
from scipy.linalg import matrix_balance

from workbench.design import evaluate
from workbench.design.derive import compact_derivation
from workbench.errors import InputTypeError, OptionError, WorkbenchError
from workbench.model.expr import sympy_names, sympy_to_sx
from workbench.model.params import PARAM_NAMES, Parameters
from workbench.model.symbolic import si_expr, symbols

#: Systems that can be certified: name -> (derived matrix, state names).
SYSTEMS: dict[str, tuple[str, tuple[str, ...]]] = {
    "controller": ("A_R", ("alpha", "alpha_dot", "x", "x_dot")),
    "observer": ("A_Ocl", ("e_alpha", "e_alpha_dot", "e_x", "e_x_dot", "e_tau_R")),
}

#: Relative floating-point tolerance of the independent checks (see module docstring).
TOL_REL = 1e-9
#: Outward rounding of interval end values of theta_k (np.sin/np.cos are within 1 ulp).
ROUND_OUT = 1e-12
#: Safety factor on the curvature bounds (values of a smooth function at one point).
CURV_SAFETY = 1.0 + 1e-9

METHODS = ("auto", "polytope", "grid-chord")


# ----------------------------------------------------------------- monomials
def theta_values(monomials: Sequence[tuple[int, int]], alpha: ArrayLike) -> np.ndarray:
    """theta_k(alpha) = si(alpha)^i cos(alpha)^j for each monomial (i, j).

    Parameters
    ----------
    monomials : sequence of (int, int)
    alpha : array_like, shape (N,)
        Angles [rad].

    Returns
    -------
    numpy.ndarray, shape (N, K)
    """
    a = np.atleast_1d(np.asarray(alpha, dtype=float))
    s = np.sinc(a / np.pi)  # sin(a)/a, exactly 1 at a = 0
    c = np.cos(a)
    if not monomials:
        return np.zeros((a.size, 0))
    return np.stack([s ** i * c ** j for i, j in monomials], axis=1)


def monotonicity(i: int, j: int) -> int:
    """+1 if si^i cos^j is increasing on [0, pi/2), -1 if decreasing, 0 if not known.

    si and cos are positive and decreasing there; si/cos = tan(alpha)/alpha is
    increasing (its derivative is (2 alpha - sin 2 alpha)/(2 alpha^2 cos^2 alpha) > 0).
    Products of positive functions monotone in the same sense are monotone:
    si^i cos^j = (si/cos)^i cos^(i+j) for i > 0 > j, and (cos/si)^-i cos^(i+j) for
    i < 0 < j.
    """
    if i <= 0 and j <= 0:
        return 1 if (i, j) != (0, 0) else 0
    if i >= 0 and j >= 0:
        return -1
    if i > 0 > j and i + j <= 0:
        return 1
    if i < 0 < j and i + j >= 0:
        return -1
    return 0


def curvature_class(i: int, j: int) -> tuple[int, str]:
    """Convexity sign and where |theta''| is largest on a cell, for the chord bound.

    Returns
    -------
    sign : int
        +1 if si^i cos^j is convex on [0, pi/2) (chord above the curve), -1 if concave.
    where : str
        ``"right"``: |theta''| is non-decreasing, its maximum on [l, u] is at u.
        ``"cos"``: theta = cos, |theta''| = cos <= cos(l).

    Why: alpha csc(alpha) (= 1/si), sec(alpha) (= 1/cos) and tan(alpha)/alpha (= si/cos)
    have Maclaurin series with non-negative coefficients converging on [0, pi/2);
    products of such functions do too, so si^i cos^j with i, j <= 0, or with
    i > 0 > j and i + j <= 0, has all derivatives non-negative and non-decreasing.
    alpha cot(alpha) = cos/si = 1 - (series with positive coefficients), so
    -(cos/si) has the same property up to a constant (concave, |theta''| non-decreasing).

    Raises
    ------
    OptionError
        No curvature bound is implemented for this monomial (use ``"polytope"``).
    """
    if (i <= 0 and j <= 0) or (i > 0 > j and i + j <= 0):
        return 1, "right"
    if (i, j) == (-1, 1):
        return -1, "right"
    if (i, j) == (0, 1):
        return -1, "cos"
    raise OptionError(
        f"the grid-chord method has no proven curvature bound for si^{i} cos^{j}; "
        "use method='polytope'")


@lru_cache(maxsize=None)
def _second_derivative_fn(monomials: tuple[tuple[int, int], ...]) -> ca.Function:
    al = ca.SX.sym("alpha")
    th = [si_expr(al) ** i * ca.cos(al) ** j for i, j in monomials]
    d2 = [ca.hessian(t, al)[0] for t in th]
    return ca.Function("theta_dd", [al], [ca.vertcat(*d2)], ["alpha"], ["theta_dd"])


def theta_second_derivative(monomials: Sequence[tuple[int, int]], alpha: ArrayLike) -> np.ndarray:
    """theta_k''(alpha), shape (N, K), by CasADi's exact differentiation of si^i cos^j."""
    a = np.atleast_1d(np.asarray(alpha, dtype=float))
    mons = tuple((int(i), int(j)) for i, j in monomials)
    if not mons:
        return np.zeros((a.size, 0))
    out = np.asarray(_second_derivative_fn(mons)(a.reshape(1, -1)))
    return out.reshape(len(mons), a.size).T


def chord_error_bounds(monomials: Sequence[tuple[int, int]],
                       edges: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Proven bounds on the chord error of each theta_k on each cell.

    Parameters
    ----------
    monomials : sequence of (int, int)
    edges : array_like, shape (C + 1,)
        Increasing cell edges in [0, pi/2) [rad].

    Returns
    -------
    ebar : numpy.ndarray, shape (C, K)
        h^2/8 max_cell |theta_k''| (dimensionless, like theta).
    sign : numpy.ndarray, shape (K,)
        +1 convex, -1 concave (sign of chord - theta).
    """
    e = np.asarray(edges, dtype=float)
    lo, hi = e[:-1], e[1:]
    h = hi - lo
    K = len(monomials)
    ebar = np.zeros((h.size, K))
    sign = np.zeros(K, dtype=int)
    dd_right = theta_second_derivative(monomials, hi) if K else np.zeros((h.size, 0))
    for k, (i, j) in enumerate(monomials):
        sgn, where = curvature_class(i, j)
        sign[k] = sgn
        curv = np.abs(dd_right[:, k]) if where == "right" else np.cos(lo)
        ebar[:, k] = h ** 2 / 8.0 * curv * CURV_SAFETY
    return ebar, sign


def box_corners(K: int) -> np.ndarray:
    """The 2^K corners of a K-dimensional box as booleans (True: upper end), shape (2^K, K)."""
    return np.array(list(itertools.product((False, True), repeat=K)), dtype=bool).reshape(2 ** K, K)


def theta_box(monomials: Sequence[tuple[int, int]],
              edges: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Rigorous enclosure of theta_k on each cell, shape (C, K) each (lo, hi).

    Monotone monomials take their end values; others get interval arithmetic on
    si in [si(u), si(l)] and cos in [cos(u), cos(l)]. Both are rounded outwards.
    """
    e = np.asarray(edges, dtype=float)
    tl = theta_values(monomials, e[:-1])
    tu = theta_values(monomials, e[1:])
    lo = np.minimum(tl, tu)
    hi = np.maximum(tl, tu)
    sl_, su = np.sinc(e[:-1] / np.pi), np.sinc(e[1:] / np.pi)
    cl, cu = np.cos(e[:-1]), np.cos(e[1:])
    for k, (i, j) in enumerate(monomials):
        if monotonicity(i, j) != 0:
            continue
        cand = np.stack([a ** i * b ** j for a in (sl_, su) for b in (cl, cu)])
        lo[:, k], hi[:, k] = cand.min(0), cand.max(0)
    return lo - ROUND_OUT * np.abs(lo), hi + ROUND_OUT * np.abs(hi)


# ----------------------------------------------------------------- families
@dataclass(frozen=True)
class AffineFamily:
    """A(alpha) = A0 + sum_k theta_k(alpha) A[k] with theta_k = si^i cos^j.

    Attributes
    ----------
    name : str
        ``"controller"``, ``"observer"`` or a label of a test family.
    A0 : numpy.ndarray, shape (n, n)
    A : numpy.ndarray, shape (K, n, n)
    monomials : tuple of (int, int)
        Exponents (i, j) of si and cos for each A[k].
    states : tuple of str
    direct : callable or None
        ``direct(alpha) -> (N, n, n)``, an evaluation independent of this
        decomposition (the exported CasADi function for the design's systems).
    matrix_name : str
        Name of the derived matrix (``"A_R"``, ``"A_Ocl"``) or ``""``.
    """

    name: str
    A0: np.ndarray
    A: np.ndarray
    monomials: tuple[tuple[int, int], ...]
    states: tuple[str, ...] = ()
    direct: Callable[[np.ndarray], np.ndarray] | None = field(default=None, compare=False)
    matrix_name: str = ""

    @property
    def n(self) -> int:
        return int(self.A0.shape[0])

    @property
    def K(self) -> int:
        return len(self.monomials)

    def at_theta(self, theta: np.ndarray) -> np.ndarray:
        """A at given theta values, theta of shape (N, K) -> (N, n, n)."""
        th = np.asarray(theta, dtype=float)
        if th.ndim != 2:
            th = th.reshape(-1, self.K)
        return self.A0[None] + np.einsum("nk,kij->nij", th, self.A)

    def affine(self, alpha) -> np.ndarray:
        """A(alpha) from the affine decomposition, shape (N, n, n)."""
        return self.at_theta(theta_values(self.monomials, alpha))

    def evaluate(self, alpha) -> np.ndarray:
        """A(alpha) from the independent evaluation when there is one, shape (N, n, n)."""
        a = np.atleast_1d(np.asarray(alpha, dtype=float))
        return self.direct(a) if self.direct is not None else self.affine(a)

    def decomposition_error(self, alpha) -> float:
        """max |affine - direct| / (1 + max |direct|) on the given angles (0 if no direct)."""
        if self.direct is None:
            return 0.0
        a = np.atleast_1d(np.asarray(alpha, dtype=float))
        d = self.direct(a)
        return float(np.max(np.abs(self.affine(a) - d)) / (1.0 + np.max(np.abs(d))))


def make_family(A0: ArrayLike, A: ArrayLike = (), monomials: Sequence[tuple[int, int]] = (),
                name: str = "custom") -> AffineFamily:
    """An :class:`AffineFamily` from explicit matrices (tests, small examples).

    Parameters
    ----------
    A0 : array_like, shape (n, n)
        The constant part.
    A : array_like, shape (K, n, n)
        The matrices multiplying theta_1(alpha), ..., theta_K(alpha).
    monomials : sequence of (int, int), length K
        theta_k = si(alpha)^i cos(alpha)^j; e.g. (0, -1) is 1/cos(alpha).
    name : str
        Name of the family (in statements and certificates).

    Returns
    -------
    AffineFamily
        States named ``x1`` ... ``xn``.
    """
    A0 = np.asarray(A0, dtype=float)
    if A0.ndim != 2 or A0.shape[0] != A0.shape[1]:
        raise InputTypeError(f"A0 must be a square matrix, got shape {A0.shape}")
    n = A0.shape[0]
    mons = tuple((int(i), int(j)) for i, j in monomials)
    Ak = np.asarray(A, dtype=float).reshape(len(mons), n, n) if mons else np.zeros((0, n, n))
    return AffineFamily(name=name, A0=A0, A=Ak, monomials=mons,
                        states=tuple(f"x{i + 1}" for i in range(n)))


@lru_cache(maxsize=None)
def _decomposition(matrix_name: str) -> tuple[tuple[tuple[int, int], ...], ca.Function]:
    """Monomials and a CasADi function p -> (A_0, A_1, ..., A_K) of a derived matrix."""
    M = compact_derivation()[matrix_name]
    names, _si = sympy_names()
    S, C = names["si_alpha"], names["cos_alpha"]
    terms: dict[tuple[int, int], sp.Matrix] = {}
    for r in range(M.rows):
        for c in range(M.cols):
            for t in sp.Add.make_args(sp.expand(M[r, c])):
                if t == 0:
                    continue
                c1, ei = t.as_coeff_exponent(S)
                coef, ej = c1.as_coeff_exponent(C)
                if coef.has(S) or coef.has(C) or not (ei.is_Integer and ej.is_Integer):
                    raise WorkbenchError(
                        f"{matrix_name}[{r},{c}] term {t} is not a monomial in si, cos; "
                        "no affine decomposition")
                key = (int(ei), int(ej))
                terms.setdefault(key, sp.zeros(M.rows, M.cols))
                terms[key][r, c] += coef
    sym = symbols()
    to_sx = {names[n]: sym.p[i] for i, n in enumerate(PARAM_NAMES)}
    mons = tuple(sorted(k for k in terms if k != (0, 0)))
    outs = []
    for key in ((0, 0),) + mons:
        T = terms.get(key, sp.zeros(M.rows, M.cols))
        X = ca.SX(M.rows, M.cols)
        for r in range(M.rows):
            for c in range(M.cols):
                if T[r, c] != 0:
                    X[r, c] = sympy_to_sx(sp.simplify(T[r, c]), to_sx)
        outs.append(ca.densify(X))
    f = ca.Function(f"{matrix_name}_affine", [sym.p], outs)
    return mons, f


#: Angles at which :func:`system_family` checks the decomposition against CasADi.
_CHECK_ALPHA = np.linspace(-1.5, 1.5, 61)


def system_family(system: str, params: Parameters | None = None) -> AffineFamily:
    """The affine family of the controller's A_R or the observer's A_Ocl.

    Parameters
    ----------
    system : {"controller", "observer"}
    params : Parameters, optional
        Default set when omitted.

    Raises
    ------
    OptionError
        Unknown system.
    WorkbenchError
        The decomposition does not reproduce the exported CasADi function.
    """
    if system not in SYSTEMS:
        raise OptionError(f"unknown system {system!r}; expected one of {list(SYSTEMS)}")
    prm = Parameters.default() if params is None else params
    if not isinstance(prm, Parameters):
        raise InputTypeError(f"params must be a workbench Parameters set, got {type(prm).__name__}")
    name, states = SYSTEMS[system]
    mons, f = _decomposition(name)
    mats = [np.asarray(x, dtype=float) for x in f(prm.vector())]
    fam = AffineFamily(name=system, A0=mats[0], A=np.array(mats[1:]), monomials=mons,
                       states=states, direct=lambda a: evaluate(name, a, prm),
                       matrix_name=name)
    err = fam.decomposition_error(_CHECK_ALPHA)
    if not err < 1e-10:
        raise WorkbenchError(f"affine decomposition of {name} differs from the exported "
                             f"CasADi function by {err:.3g} (relative)")
    return fam


# ----------------------------------------------------------------- scaling
def power_of_two_scaling(A: np.ndarray) -> np.ndarray:
    """Diagonal scaling d (exact powers of two) balancing sum_j |A_j|.

    In z = D^-1 x the matrices become D^-1 A D; with powers of two this and D P D are
    exact in floating point.
    """
    S = np.abs(np.asarray(A)).sum(axis=0)
    S = S + np.eye(S.shape[0]) * (1e-300 + 1e-12 * S.max())  # keep zero rows balanced
    _, (d, _perm) = matrix_balance(S, permute=False, separate=True)
    return np.exp2(np.round(np.log2(d)))


def scale_matrices(A: np.ndarray, d: np.ndarray) -> np.ndarray:
    """D^-1 A D for a stack A (..., n, n) and d (n,)."""
    return A * (d[None, :] / d[:, None])


# ----------------------------------------------------------------- discretisation
@dataclass
class Discretisation:
    """Sample matrices of a range for one method (data of the SDP, before scaling).

    Attributes
    ----------
    method : str
        ``"polytope"`` or ``"grid-chord"``.
    edges : numpy.ndarray, shape (C + 1,)
        Cell edges (grid points for grid-chord) on [0, alpha_max], in rad.
    V : numpy.ndarray, shape (m, n, n)
        Matrices at which the LMI is imposed (box corners or grid points).
    R : numpy.ndarray, shape (m, K)
        Chord-error weights per sample (zeros for the polytope method).
    W : numpy.ndarray, shape (K, n, n)
        sigma_k A_k (zeros for the polytope method).
    """

    method: str
    edges: np.ndarray
    V: np.ndarray
    R: np.ndarray
    W: np.ndarray


def resolve_method(family: AffineFamily, method: str) -> str:
    """``"auto"`` picks the exact polytope for K <= 1 monotone monomials, else grid-chord."""
    if method not in METHODS:
        raise OptionError(f"unknown method {method!r}; expected one of {list(METHODS)}")
    if method != "auto":
        return method
    if family.K <= 1 and all(monotonicity(*m) != 0 for m in family.monomials):
        return "polytope"
    return "grid-chord"


#: Default bound on cond(P) in the scaled coordinates (normalisation of the SDP). Near the
#: largest decay rate P becomes ill-conditioned; beyond 1e4 Clarabel reports numerical
#: errors for the observer (benchmarks/bench_certify.py, --kappa), so 1e4 keeps the
#: bisections reproducible.
DEFAULT_KAPPA = 1e4


def default_cells(family: AffineFamily, method: str) -> int:
    """64 grid cells for grid-chord; one cell for an exact one-monomial polytope."""
    if method == "polytope":
        return 1 if family.K <= 1 else 16
    return 64


def discretise(family: AffineFamily, alpha_max: float, method: str, cells: int) -> Discretisation:
    """Build the sample matrices of [0, alpha_max] for ``method`` with ``cells`` cells."""
    edges = np.linspace(0.0, alpha_max, cells + 1)
    edges[-1] = alpha_max
    K, n = family.K, family.n
    if method == "polytope":
        lo, hi = theta_box(family.monomials, edges)
        corners = box_corners(K)
        th = np.where(corners[None, :, :], hi[:, None, :], lo[:, None, :]).reshape(-1 if K else lo.shape[0], K)
        V = family.at_theta(th)
        return Discretisation(method, edges, V, np.zeros((V.shape[0], K)), np.zeros((K, n, n)))
    ebar, sign = chord_error_bounds(family.monomials, edges)
    V = family.evaluate(edges)
    zero = np.zeros((1, K))
    R = np.maximum(np.vstack([ebar, zero]), np.vstack([zero, ebar]))
    W = family.A * sign[:, None, None]
    return Discretisation(method, edges, V, R, W)


__all__ = ["AffineFamily", "DEFAULT_KAPPA", "Discretisation", "METHODS", "SYSTEMS", "TOL_REL",
           "box_corners", "chord_error_bounds", "curvature_class", "default_cells", "discretise",
           "make_family", "monotonicity", "power_of_two_scaling", "resolve_method",
           "scale_matrices", "system_family", "theta_box", "theta_second_derivative",
           "theta_values"]
