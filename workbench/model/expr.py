"""Algebra helpers on CasADi SX expressions, and the bridge to SymPy for printing.

The derivations are done in CasADi (characteristic polynomials, coefficient
comparison). SymPy is used only to *simplify and print* what CasADi derived: an SX
rational expression is converted to SymPy, cancelled and factored, and the compact
result is converted back into an SX expression for fast evaluation. Tests check that
the compact and the raw derivation agree numerically.
"""

from __future__ import annotations

from fractions import Fraction
from functools import lru_cache

import casadi as ca
import numpy as np
import sympy as sp

from workbench.errors import DomainError


def charpoly_coeffs(M: ca.SX, s: ca.SX) -> list[ca.SX]:
    """Coefficients of det(s I - M), ascending powers of s (the s^n one is 1).

    Parameters
    ----------
    M : casadi.SX, shape (n, n)
    s : casadi.SX
        Scalar symbol for the Laplace variable.
    """
    n = M.size1()
    return poly_coeffs_ascending(ca.det(s * ca.SX.eye(n) - M), s)


def poly_coeffs_ascending(expr: ca.SX, s: ca.SX) -> list[ca.SX]:
    """Coefficients of a polynomial expression in ``s``, ascending powers."""
    co = ca.poly_coeff(expr, s)  # descending
    return [co[i] for i in range(co.numel() - 1, -1, -1)]


def poly_from_roots(roots: list, s: ca.SX) -> list[ca.SX]:
    """Ascending coefficients of prod_i (s - r_i)."""
    expr = ca.SX(1)
    for r in roots:
        expr = expr * (s - r)
    return poly_coeffs_ascending(expr, s)


def solve_affine(eqs: ca.SX, unknowns: ca.SX, check_points: int = 5) -> ca.SX:
    """Solve ``eqs(unknowns) = 0`` for equations affine in the unknowns.

    Characteristic-polynomial coefficients are affine in a rank-one gain update
    (matrix determinant lemma) even when the expanded determinant still holds
    products of unknowns that cancel only after simplification. So the Jacobian is
    taken at ``unknowns = 0``, the system matrix is inverted by minors (an exact
    rational formula, no pivoting decisions), and the solution is then checked by
    substituting it back at random values of every other symbol.

    Raises
    ------
    DomainError
        The system is not square, or the substituted solution leaves a residual
        (the equations were not affine after all).
    """
    zero = ca.SX.zeros(unknowns.shape)
    J0 = ca.substitute(ca.jacobian(eqs, unknowns), unknowns, zero)
    if J0.size1() != J0.size2():
        raise DomainError(f"{J0.size1()} equations for {J0.size2()} unknowns")
    r = ca.substitute(eqs, unknowns, zero)
    sol = -ca.mtimes(ca.inv_minor(J0), r)
    free = ca.symvar(ca.vertcat(eqs, sol))
    free = [v for v in free if not ca.depends_on(unknowns, v)]
    resid = ca.Function("resid", [ca.vertcat(*free)], [ca.substitute(eqs, unknowns, sol), r])
    rng = np.random.default_rng(0)  # fixed seed: the check is deterministic
    for _ in range(check_points):
        val = rng.uniform(0.5, 2.0, len(free)) * rng.choice([-1, 1], len(free))
        res, scale = (np.abs(np.array(x, dtype=float)) for x in resid(val))
        if not np.all(np.isfinite(res)) or res.max() > 1e-8 * max(1.0, scale.max()):
            raise DomainError(f"coefficient equations are not affine in the unknowns "
                             f"(residual {res.max():.3g} at a random point)")
    return sol


# --------------------------------------------------------------------------- sympy
_UNARY = {
    ca.OP_NEG: lambda a: -a,
    ca.OP_SQ: lambda a: a ** 2,
    ca.OP_SQRT: sp.sqrt,
    ca.OP_SIN: sp.sin,
    ca.OP_COS: sp.cos,
    ca.OP_TAN: sp.tan,
    ca.OP_EXP: sp.exp,
    ca.OP_LOG: sp.log,
    ca.OP_TANH: sp.tanh,
    ca.OP_INV: lambda a: 1 / a,
    ca.OP_TWICE: lambda a: 2 * a,
    ca.OP_FABS: sp.Abs,
}
_BINARY = {
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
    ca.OP_POW: lambda a, b: a ** b,
    ca.OP_CONSTPOW: lambda a, b: a ** b,
}


def _const(v: float):
    if v == int(v) and abs(v) < 2 ** 53:
        return sp.Integer(int(v))
    fr = Fraction(v).limit_denominator(10 ** 6)
    # constants from the derivation are small rationals (1/6, 1/2, ...); keep exact
    return sp.Rational(fr.numerator, fr.denominator) if float(fr) == v else sp.Float(v)


def sx_to_sympy(expr: ca.SX, names: dict[str, sp.Basic]) -> sp.Basic:
    """Convert a scalar SX expression to SymPy.

    Parameters
    ----------
    expr : casadi.SX, 1x1
    names : dict
        SymPy object for each CasADi symbol name appearing in ``expr``.
    """
    memo: dict[int, sp.Basic] = {}

    def conv(e):
        h = e.element_hash()
        if h in memo:
            return memo[h]
        if e.is_constant():
            out = _const(float(e))
        elif e.is_symbolic():
            out = names[e.name()]
        else:
            op = e.op()
            if op in _UNARY:
                out = _UNARY[op](conv(e.dep(0)))
            elif op in _BINARY:
                out = _BINARY[op](conv(e.dep(0)), conv(e.dep(1)))
            else:
                raise DomainError(f"cannot convert CasADi operation code {op} to SymPy")
        memo[h] = out
        return out

    return conv(expr[0] if expr.numel() == 1 else expr)


def sympy_to_sx(expr: sp.Basic, symbols: dict[sp.Basic, ca.SX]) -> ca.SX:
    """Convert a SymPy expression (rational in the given symbols, plus elementary
    functions) back to a CasADi SX expression."""
    memo: dict[sp.Basic, ca.SX] = {}

    def conv(e):
        if e in memo:
            return memo[e]
        if e in symbols:
            out = symbols[e]
        elif e.is_Number:
            out = ca.SX(float(e))
        elif e.is_Add:
            out = ca.SX(0)
            for t in e.args:
                out = out + conv(t)
        elif e.is_Mul:
            out = ca.SX(1)
            for t in e.args:
                out = out * conv(t)
        elif e.is_Pow:
            base, ex = e.args
            if ex == -1:
                out = 1 / conv(base)
            elif ex.is_Integer and ex > 0:
                b = conv(base)
                out = b ** int(ex) if ex > 2 else (b * b if ex == 2 else b)
            elif ex.is_Integer and ex < 0:
                out = 1 / conv(base ** (-ex))
            else:
                out = conv(base) ** conv(ex)
        elif isinstance(e, (sp.sin, sp.cos, sp.tanh, sp.exp, sp.sqrt)):
            f = {sp.sin: ca.sin, sp.cos: ca.cos, sp.tanh: ca.tanh, sp.exp: ca.exp}[type(e)]
            out = f(conv(e.args[0]))
        else:
            raise DomainError(f"cannot convert SymPy expression {e} to CasADi")
        memo[e] = out
        return out

    return conv(sp.sympify(expr))


@lru_cache(maxsize=None)
def sympy_names() -> tuple[dict[str, sp.Symbol], type[sp.Function]]:
    """SymPy symbols matching the model's CasADi symbol names, for printing."""
    alpha = sp.Symbol("alpha", real=True)
    si = sp.Function("si")
    names = {
        "g": sp.Symbol("g", positive=True), "a": sp.Symbol("a", positive=True),
        "m": sp.Symbol("m", positive=True), "T1": sp.Symbol("T_1", positive=True),
        "s_R": sp.Symbol("s_R", negative=True), "s_O": sp.Symbol("s_O", negative=True),
        "k_E": sp.Symbol("k_E", positive=True),
        "si_alpha": sp.Symbol("si_alpha"), "cos_alpha": sp.Symbol("cos_alpha"),
        "alpha": alpha, "alpha_dot": sp.Symbol("alpha_dot", real=True),
        "x": sp.Symbol("x", real=True), "x_dot": sp.Symbol("x_dot", real=True),
        "v": sp.Symbol("v", real=True), "tau_R": sp.Symbol("tau_R", real=True),
        "u": sp.Symbol("u", real=True),
    }
    return names, si


__all__ = ["charpoly_coeffs", "poly_coeffs_ascending", "poly_from_roots", "solve_affine",
           "sx_to_sympy", "sympy_names", "sympy_to_sx"]
