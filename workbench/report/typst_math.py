"""Print SymPy expressions as Typst math (for the typeset design-review report)."""

from __future__ import annotations

import sympy as sp

from workbench.errors import DomainError

# Typst spelling of the model's symbols (math mode).
SYMBOLS = {
    "alpha": "alpha", "alpha_dot": "dot(alpha)", "x": "x", "x_dot": "dot(x)", "g": "g",
    "a": "a", "m": "m", "T_1": "T_1", "s_R": "s_R", "s_O": "s_O", "k_E": "k_E",
    "si_alpha": 'op("si")(alpha)', "cos_alpha": "cos(alpha)", "v": "v", "tau_R": "tau_R",
}
FUNCS = {"si": 'op("si")', "cos": "cos", "sin": "sin", "tanh": "tanh", "exp": "exp"}


def typst_math(e: sp.Basic) -> str:
    """Typst math source for ``e`` (without the surrounding ``$``)."""
    return _p(sp.sympify(e))


def _p(e) -> str:
    if e.is_Integer:
        return str(int(e))
    if e.is_Rational:
        return f"{_p(e.p)}/{_p(e.q)}" if e.p > 0 else f"-{_p(-e.p)}/{_p(e.q)}"
    if e.is_Float:
        return f"{float(e):.6g}"
    if e.is_Symbol:
        return SYMBOLS.get(e.name, e.name if len(e.name) == 1 else f'"{e.name}"')
    if isinstance(e, sp.Function) or e.func in (sp.cos, sp.sin, sp.tanh, sp.exp):
        name = getattr(e.func, "__name__", str(e.func))
        head = FUNCS.get(name, f'op("{name}")')
        return f"{head}({', '.join(_p(a) for a in e.args)})"
    if e.is_Add:
        terms = sp.Add.make_args(e)
        # keep sympy's canonical order but print a leading minus nicely
        out = ""
        for i, t in enumerate(terms):
            neg = t.could_extract_minus_sign()
            body = _p(-t) if neg else _p(t)
            if i == 0:
                out = f"-{body}" if neg else body
            else:
                out += f" - {body}" if neg else f" + {body}"
        return out
    if e.is_Mul:
        if e.could_extract_minus_sign():
            return "-" + _wrap_add(-e)
        num, den = sp.fraction(e)
        if den != 1:
            return f"({_p(num)})/({_p(den)})" if not num.is_Atom else f"{_p(num)}/({_p(den)})"
        factors = sp.Mul.make_args(e)
        return " ".join(_wrap_add(f) for f in factors)
    if e.is_Pow:
        base, ex = e.args
        if ex.is_Rational and ex < 0:
            return f"1/({_p(base ** (-ex))})"
        b = _p(base)
        if not (base.is_Symbol or base.is_Integer or isinstance(base, sp.Function)):
            b = f"({b})"
        elif isinstance(base, sp.Function):
            b = f"({b})"
        return f"{b}^({_p(ex)})" if not ex.is_Integer else f"{b}^{_p(ex)}"
    if isinstance(e, sp.Abs):
        return f"abs({_p(e.args[0])})"
    raise DomainError(f"no Typst form for {e!r}")


def _wrap_add(e) -> str:
    s = _p(e)
    return f"({s})" if e.is_Add else s


def typst_text(s: str) -> str:
    """Escape plain text for Typst markup."""
    out = str(s)
    for ch in ("\\", "#", "$", "*", "_", "@", "<", ">", "[", "]", "`", "~"):
        out = out.replace(ch, "\\" + ch)
    return out


__all__ = ["FUNCS", "SYMBOLS", "typst_math", "typst_text"]
