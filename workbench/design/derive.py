"""Every design formula, derived by the program from the symbolic model.

Nothing here is transcribed from the paper. From the quasi-linear form (6)-(10),
with alpha frozen pointwise (extended linearisation), CasADi derives

* ``k_R``: the state-feedback gain for the fourfold eigenvalue s_R, by comparing the
  coefficients of det(sI - A + b k^T) (13) with (s - s_R)^4 (14);
* ``tf``: numerator and denominator of the command transfer function (20)/(32) and
  the disturbance transfer function (33), from
  c^T adj(sI - A_R) b = det(sI - A_R + b c^T) - det(sI - A_R);
* ``k_V``: the feedforward gains of (21) by the coefficient comparison (22)-(23);
* ``H_O``: the observer gains for the fivefold eigenvalue s_O (25)-(28);
* ``k_S``: the compensation gains from (34) to first order in s;
* ``energy``, ``energy_rate`` (42)-(43) and a swing-up law that makes the energy
  error non-increasing (the corrected (44)), with (45).

Each result is kept twice: the raw CasADi derivation (in placeholders
S = si(alpha), C = cos(alpha)) and a compact form obtained by cancelling and
factoring the raw result with SymPy. The exported functions evaluate the compact
form; :func:`raw_functions` evaluates the raw one, and the tests check that both agree.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

import workbench.model.expr as expr_mod
import workbench.model.symbolic as sym_mod
from workbench.errors import DomainError, OptionError
from workbench.files import atomic_write_text
from workbench.model.compile import cache_root
from workbench.model.expr import (
    charpoly_coeffs, poly_coeffs_ascending, poly_from_roots, solve_affine, sx_to_sympy, sympy_names,
    sympy_to_sx,
)
from workbench.model.params import PARAM_NAMES
from workbench.model.symbolic import (  # noqa: F401  (OBSERVER_STATES: re-exported)
    OBSERVER_STATES, Symbols, nonlinear_rhs_expr, observer_measurement_matrix, quasi_linear_raw,
    rhs, substitute_angle, symbols,
)

# Measurement vector of the observer, in the column order of H_O: column 0 multiplies
# the angle error, column 1 the position error (the layout of (26) and (30)).
H_O_COLUMNS: tuple[str, str] = ("alpha - alpha_hat", "x - x_hat")
H_O_ENTRIES: dict[str, tuple[int, int]] = {
    "h11": (0, 0), "h21": (1, 0), "h32": (2, 1), "h42": (3, 1), "h51": (4, 0),
}


@dataclass(frozen=True)
class RawDerivation:
    """The CasADi derivation in placeholders S = si(alpha), C = cos(alpha).

    Attributes
    ----------
    exprs : dict of str to casadi.SX
        Named results: ``k_R`` (4x1), ``k_V`` (4x1), ``k_S`` (2x1), ``H_O`` (5x2),
        ``A_R`` (4x4), ``A_O`` (5x5), ``b_O`` (5x1), ``A_Ocl`` (5x5), ``Q_S`` (4x4),
        ``det_Q_S``, ``den`` (5x1, ascending), ``num_b`` and ``num_e`` (4x1, ascending).
    """

    exprs: dict[str, ca.SX]


def _observer_matrices(sym: Symbols):
    A, b, e, _c = quasi_linear_raw(sym)
    A_O = ca.SX(5, 5)
    A_O[:4, :4] = A
    A_O[:4, 4] = e           # tau_R enters like (6); disturbance model tau_R' = 0
    b_O = ca.vertcat(b, 0)
    C_O = ca.SX(2, 5)         # sparse: the structural zeros stay out of the expressions
    for r, c in zip(*np.nonzero(observer_measurement_matrix())):
        C_O[int(r), int(c)] = 1
    return A_O, b_O, C_O


@lru_cache(maxsize=None)
def raw_derivation() -> RawDerivation:
    """Run the whole derivation once (cached)."""
    sym = symbols()
    A, b, e, c = quasi_linear_raw(sym)
    s = ca.SX.sym("s")
    n = 4

    # --- (11)-(12): controllability matrix
    cols = [b]
    for _ in range(n - 1):
        cols.append(ca.mtimes(A, cols[-1]))
    Q_S = ca.horzcat(*cols)

    # --- (13)-(16): coefficient comparison for k
    k = ca.SX.sym("k", n)
    A_k = A - ca.mtimes(b, k.T)
    have = ca.vertcat(*charpoly_coeffs(A_k, s)[:n])
    want = ca.vertcat(*poly_from_roots([sym.s_R] * n, s)[:n])
    k_R = solve_affine(have - want, k)
    A_R = A - ca.mtimes(b, k_R.T)

    # --- (20), (32), (33): transfer functions of the closed loop to y
    sIA = s * ca.SX.eye(n) - A_R
    det0 = ca.det(sIA)
    den = poly_coeffs_ascending(det0, s)
    num_b = poly_coeffs_ascending(ca.det(sIA + ca.mtimes(b, c.T)) - det0, s)
    num_e = poly_coeffs_ascending(ca.det(sIA + ca.mtimes(e, c.T)) - det0, s)
    num_b = (num_b + [ca.SX(0)] * 5)[:4]
    num_e = (num_e + [ca.SX(0)] * 5)[:4]

    # --- (21)-(23): feedforward by comparing the numerator of Y/Y_d with N(s)
    kv = ca.SX.sym("kv", 4)
    prod = [ca.SX(0)] * 8
    for i, bi in enumerate(num_b):
        for j in range(4):
            prod[i + j] = prod[i + j] + bi * kv[j]
    # the target denominator is the designed one, (s - s_R)^4
    a_target = poly_from_roots([sym.s_R] * n, s)
    k_V = solve_affine(ca.vertcat(*[prod[i] - a_target[i] for i in range(4)]), kv)

    # --- (34)-(36): G_b (k_S0 + k_S1 s) + G_e = 0 to first order in s.  Both share
    # the denominator N(s) with N(0) != 0, so the numerator's s^0, s^1 terms vanish.
    ks = ca.SX.sym("ks", 2)
    eq0 = num_b[0] * ks[0] + num_e[0]
    eq1 = num_b[0] * ks[1] + num_b[1] * ks[0] + num_e[1]
    k_S = solve_affine(ca.vertcat(eq0, eq1), ks)

    # --- (25)-(29): observer gains for (s - s_O)^5
    A_O, b_O, C_O = _observer_matrices(sym)
    h = ca.SX.sym("h", len(H_O_ENTRIES))
    H = ca.SX(5, 2)
    for i, (r, col) in enumerate(H_O_ENTRIES.values()):
        H[r, col] = h[i]
    # H C has rank two, so det(sI - A_O + H C) is not affine in h as a whole. The
    # error dynamics are block triangular, though (the carriage states never see the
    # pendulum states), and each diagonal block is driven by one measurement: per
    # block the coefficients are affine in that block's gains. Each block gets as
    # many of the five eigenvalues s_O as it has states.
    M = A_O - ca.mtimes(H, C_O)
    sol = {}
    for blk in structural_blocks(M):
        gains = [i for i, (r, _c) in enumerate(H_O_ENTRIES.values()) if r in blk]
        if len(gains) != len(blk):
            raise DomainError(f"observer block {blk} has {len(gains)} gains for {len(blk)} "
                             "eigenvalues: the gain structure of (26) cannot place them")
        sub = M[blk, blk]
        have_b = ca.vertcat(*charpoly_coeffs(sub, s)[:len(blk)])
        want_b = ca.vertcat(*poly_from_roots([sym.s_O] * len(blk), s)[:len(blk)])
        hb = ca.vertcat(*[h[i] for i in gains])
        for i, val in zip(gains, ca.vertsplit(solve_affine(have_b - want_b, hb))):
            sol[i] = val
    h_sol = ca.vertcat(*[sol[i] for i in range(len(H_O_ENTRIES))])
    H_O = ca.substitute(H, h, h_sol)
    A_Ocl = A_O - ca.mtimes(H_O, C_O)

    exprs = {
        "k_R": k_R, "A_R": A_R, "Q_S": Q_S, "det_Q_S": ca.det(Q_S),
        "den": ca.vertcat(*den), "num_b": ca.vertcat(*num_b), "num_e": ca.vertcat(*num_e),
        "k_V": k_V, "k_S": k_S, "H_O": H_O, "A_O": A_O, "b_O": b_O, "C_O": C_O,
        "A_Ocl": A_Ocl,
    }
    return RawDerivation(exprs=exprs)


def structural_blocks(M: ca.SX) -> list[list[int]]:
    """Diagonal blocks of the block-triangular form of ``M``, from its sparsity.

    The strongly connected components of the graph i -> j (M[i, j] structurally
    non-zero); the eigenvalues of M are those of its diagonal blocks.
    """
    sp_ = ca.sparsify(M).sparsity()  # explicit zeros are not couplings
    n = M.size1()
    rows, cols = sp_.get_triplet()
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    count, labels = connected_components(graph, directed=True, connection="strong")
    return [sorted(int(i) for i in np.flatnonzero(labels == k)) for k in range(count)]


# ------------------------------------------------------------------ compact form
def _sympy_maps(sym: Symbols):
    names, _si = sympy_names()
    to_sp = {f"p_{i}": names[n] for i, n in enumerate(PARAM_NAMES)}
    to_sp.update({k: names[k] for k in ("si_alpha", "cos_alpha", "alpha", "alpha_dot",
                                         "x", "x_dot", "v", "tau_R", "u")})
    to_sx = {names[n]: sym.p[i] for i, n in enumerate(PARAM_NAMES)}
    to_sx.update({names["si_alpha"]: sym.S, names["cos_alpha"]: sym.C,
                  names["alpha"]: sym.alpha, names["alpha_dot"]: sym.alpha_dot,
                  names["x"]: sym.x, names["x_dot"]: sym.x_dot})
    return to_sp, to_sx


def _simplify(e: sp.Basic) -> sp.Basic:
    e = sp.cancel(sp.together(e))
    return sp.factor(e)


def _cache_file() -> Path:
    """Cache of the simplified derivation, keyed by the source of the derivation."""


    h = hashlib.sha256()
    for mod in (sys.modules[__name__], sym_mod, expr_mod):
        h.update(Path(mod.__file__).read_bytes())
    h.update(sp.__version__.encode())
    return cache_root() / f"derivation-{h.hexdigest()[:20]}.json"


@lru_cache(maxsize=None)
def compact_derivation() -> dict[str, sp.Matrix]:
    """SymPy matrices of the derived results, cancelled and factored.

    Symbols: ``si_alpha`` and ``cos_alpha`` stand for si(alpha) and cos(alpha). The
    simplification takes a few seconds, so its result is cached on disk (keyed by a
    hash of the derivation's source code; ``WORKBENCH_CACHE`` sets the folder). A
    cache that cannot be read or written is ignored: the derivation is then redone.
    """
    path = _cache_file()
    names, _si = sympy_names()
    local = {str(v): v for v in names.values()}
    try:
        data = json.loads(path.read_text())
        return {k: sp.Matrix([[sp.sympify(c, locals=local) for c in row] for row in rows])
                for k, rows in data.items()}
    except (OSError, ValueError, TypeError, sp.SympifyError):
        pass
    sym = symbols()
    to_sp, _ = _sympy_maps(sym)
    out = {}
    for name, ex in raw_derivation().exprs.items():
        rows = []
        for i in range(ex.size1()):
            rows.append([_simplify(sx_to_sympy(ex[i, j], to_sp)) for j in range(ex.size2())])
        out[name] = sp.Matrix(rows)
    try:
        atomic_write_text(path, json.dumps({k: [[str(M[i, j]) for j in range(M.cols)]
                                                for i in range(M.rows)] for k, M in out.items()}))
    except OSError:
        pass
    return out


def _compact_sx(name: str) -> ca.SX:
    sym = symbols()
    _, to_sx = _sympy_maps(sym)
    M = compact_derivation()[name]
    out = ca.SX(M.rows, M.cols)
    for i in range(M.rows):
        for j in range(M.cols):
            if M[i, j] != 0:
                out[i, j] = sympy_to_sx(M[i, j], to_sx)
    return out


def formula(name: str, index: tuple[int, int] | int | None = None) -> sp.Basic:
    """A derived result as a readable SymPy expression in si(alpha), cos(alpha).

    Parameters
    ----------
    name : str
        ``"k_R"``, ``"k_V"``, ``"k_S"``, ``"H_O"``, ``"det_Q_S"``, ``"num_b"``, ...
    index : int or (int, int), optional
        Entry of a vector or matrix result.
    """
    names, si = sympy_names()
    M = compact_derivation()[name]
    rep = {names["si_alpha"]: si(names["alpha"]), names["cos_alpha"]: sp.cos(names["alpha"])}
    return M.subs(rep) if index is None else M[index].subs(rep)


@lru_cache(maxsize=None)
def model_formulas() -> dict[str, object]:
    """Readable SymPy forms of the model and of the energy functions, for printing.

    Returns
    -------
    dict
        ``"rhs"``: the four rows of (5) (list); ``"E"``: the energy (42); ``"E_dot"``:
        its derivative along (5) with carriage acceleration ``v`` (the corrected (43));
        ``"v"``: the unsaturated swing-up law (the corrected (44)).
    """
    sym = symbols()
    to_sp, _ = _sympy_maps(sym)
    fe = functions()
    v = ca.SX.sym("v")
    E, _E_tilde = fe.energy(sym.X, sym.p)
    E_dot, _dEdv = fe.energy_rate(sym.X, v, sym.tau_R, sym.p)
    _v, _u, v_law = fe.swingup(sym.X, sym.p, ca.SX.sym("v_max"))
    f = nonlinear_rhs_expr(sym)

    def conv(z):
        return sp.factor(sp.simplify(sx_to_sympy(z, to_sp)))

    return {"rhs": [sx_to_sympy(f[i], to_sp) for i in range(f.numel())],
            "E": conv(E), "E_dot": conv(E_dot), "v": conv(v_law)}


# ------------------------------------------------------------ exported functions
@dataclass(frozen=True)
class AngleFunctions:
    """The derived functions ``f(alpha, p)`` of :data:`ANGLE_FUNCTIONS`, one attribute each.

    Every attribute is a ``ca.Function`` with inputs ``alpha`` [rad] (scalar) and ``p``
    (the parameter vector of :data:`~workbench.model.params.PARAM_NAMES`) and one output
    named like the attribute.

    Attributes
    ----------
    k_R : ca.Function
        State-feedback gains (13)-(16), shape (1, 4).
    k_V : ca.Function
        Feedforward gains (21)-(24), shape (1, 4).
    k_S : ca.Function
        Compensation gains (34)-(36), shape (1, 2).
    H_O : ca.Function
        Observer gains (25)-(29), shape (5, 2), columns :data:`H_O_COLUMNS`.
    A_R, A_O, b_O, A_Ocl, Q_S : ca.Function
        Closed-loop matrix (17), observer model (25), its input vector, the observer's
        error dynamics (30) and the controllability matrix (11).
    det_Q_S, den, num_b, num_e : ca.Function
        det Q_S (12) and the coefficients of the transfer functions (20), (32), (33).
    """

    k_R: ca.Function
    k_V: ca.Function
    k_S: ca.Function
    H_O: ca.Function
    A_R: ca.Function
    A_O: ca.Function
    b_O: ca.Function
    A_Ocl: ca.Function
    Q_S: ca.Function
    det_Q_S: ca.Function
    den: ca.Function
    num_b: ca.Function
    num_e: ca.Function

    def __getitem__(self, name: str) -> ca.Function:
        """The function called ``name``, for loops over :data:`ANGLE_FUNCTIONS`.

        Parameters
        ----------
        name : str
            One of :meth:`names`.

        Returns
        -------
        ca.Function
        """
        if not isinstance(name, str) or name not in self.names():
            raise OptionError(f"unknown derived function {name!r}; expected one of "
                              f"{list(self.names())}")
        return getattr(self, name)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The attribute names, in declaration order."""
        return tuple(f.name for f in fields(cls))


# the names of the derived functions of alpha, in the order of AngleFunctions
ANGLE_FUNCTIONS: tuple[str, ...] = AngleFunctions.names()


@dataclass(frozen=True)
class DesignFunctions(AngleFunctions):
    """Every exported function of the design: the angle functions and the energy laws.

    Attributes
    ----------
    gains : ca.Function
        ``gains(alpha, p) -> (k_R, k_V, k_S, H_O)`` in one call, for grid evaluation.
    energy : ca.Function
        ``energy(X, p) -> (E, E_tilde)``: the energy (42) [J] and its error E - E_up.
    E_up : ca.Function
        ``E_up(p)``: the energy of the upright rest [J].
    energy_rate : ca.Function
        ``energy_rate(X, v, tau_R, p) -> (E_dot, dE_dot_dv)``: (43) along (5) with
        carriage acceleration v [m/s^2] and joint torque tau_R [N m].
    swingup : ca.Function
        ``swingup(X, p, v_max) -> (v, u, v_unsaturated)``: the swing-up law (44) with (45).
    """

    gains: ca.Function
    energy: ca.Function
    E_up: ca.Function
    energy_rate: ca.Function
    swingup: ca.Function


@lru_cache(maxsize=None)
def functions() -> DesignFunctions:
    """Named ``ca.Function`` objects of the compact derivation.

    Returns
    -------
    DesignFunctions
        The angle functions ``f(alpha, p)`` of :data:`ANGLE_FUNCTIONS`, ``gains(alpha,
        p) -> (k_R, k_V, k_S, H_O)`` for grid evaluation, and the energy functions.
    """
    sym = symbols()
    out = {}
    compact = {}
    for name in ANGLE_FUNCTIONS:
        compact[name] = substitute_angle(_compact_sx(name), sym)
        out[name] = ca.Function(name, [sym.alpha, sym.p], [compact[name]], ["alpha", "p"], [name])
    g_out = [ca.cse(compact[n]) for n in ("k_R", "k_V", "k_S", "H_O")]
    out["gains"] = ca.Function("gains", [sym.alpha, sym.p], g_out, ["alpha", "p"],
                               ["k_R", "k_V", "k_S", "H_O"])
    out.update(_energy_functions(sym))
    return DesignFunctions(**out)


@lru_cache(maxsize=None)
def raw_functions() -> AngleFunctions:
    """The angle functions of :func:`functions`, evaluating the raw derivation.

    Returns
    -------
    AngleFunctions
    """
    sym = symbols()
    raw = raw_derivation().exprs
    return AngleFunctions(**{n: ca.Function(n, [sym.alpha, sym.p], [substitute_angle(raw[n], sym)],
                                            ["alpha", "p"], [n]) for n in ANGLE_FUNCTIONS})


# ------------------------------------------------------------ energy, swing-up
def _energy_functions(sym: Symbols) -> dict[str, ca.Function]:
    m, a, g, T1, k_E = sym.m, sym.a, sym.g, sym.T1, sym.k_E
    v = ca.SX.sym("v")            # carriage acceleration
    v_max = ca.SX.sym("v_max")
    E = m * a ** 2 / 2 * sym.alpha_dot ** 2 + m * g * a * ca.cos(sym.alpha)   # (42)
    E_up = m * g * a
    # (45) makes the carriage acceleration equal v: u = T1 v + x_dot
    u = T1 * v + sym.x_dot
    Xdot = rhs()(sym.X, u, sym.tau_R, sym.p)
    E_dot = ca.mtimes(ca.jacobian(E, sym.X), Xdot)                        # (43), derived
    dEdot_dv = ca.jacobian(E_dot, v)
    E_tilde = E - E_up
    # Lyapunov design: with W = E_tilde^2 / 2 and E_dot affine in v,
    # v = -k_E (E_tilde / E_up) (dE_dot/dv) / m gives W_dot = -(k_E/(m E_up)) (E_tilde dE_dot/dv)^2
    # when tau_R = 0, i.e. the energy error never grows; saturating v keeps its sign.
    # To zero (LaSalle): W_dot = 0 with E_tilde != 0 needs dE_dot/dv = m a cos(alpha)
    # alpha_dot = 0 for all time, i.e. alpha_dot = 0 and alpha constant with sin(alpha) = 0:
    # only the hanging rest (E_tilde = -2 m g a) remains, an unstable equilibrium of the
    # closed loop, which is why the simulation starts the swing-up with a kick.
    v_law = -k_E * (E_tilde / E_up) * dEdot_dv / m
    v_sat = ca.fmin(ca.fmax(v_law, -v_max), v_max)
    u_law = T1 * v_sat + sym.x_dot
    X, p, tau_R = sym.X, sym.p, sym.tau_R
    return {
        "energy": ca.Function("energy", [X, p], [E, E_tilde], ["X", "p"], ["E", "E_tilde"]),
        "E_up": ca.Function("E_up", [p], [E_up], ["p"], ["E_up"]),
        "energy_rate": ca.Function("energy_rate", [X, v, tau_R, p], [E_dot, dEdot_dv],
                                   ["X", "v", "tau_R", "p"], ["E_dot", "dE_dot_dv"]),
        "swingup": ca.Function("swingup", [X, p, v_max], [v_sat, u_law, v_law],
                               ["X", "p", "v_max"], ["v", "u", "v_unsaturated"]),
    }


__all__ = ["ANGLE_FUNCTIONS", "AngleFunctions", "DesignFunctions", "H_O_COLUMNS", "H_O_ENTRIES", "OBSERVER_STATES", "RawDerivation",
           "compact_derivation", "formula", "functions", "model_formulas", "raw_derivation",
           "raw_functions", "structural_blocks"]
