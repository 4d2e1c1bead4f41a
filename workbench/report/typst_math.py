"""Print SymPy expressions as Typst math (for the typeset design-review report)."""

from __future__ import annotations

import re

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
    """Escape plain text for Typst markup (no typesetting of math or commands).

    Typst's typographic substitutions are switched off too: ``--`` stays two hyphens
    (not an en dash), ``...`` three dots, ``'`` a straight quote.
    """
    out = str(s)
    for ch in ("\\", "#", "$", "*", "_", "@", "<", ">", "[", "]", "`", "~", "=", "/",
               "-", ".", "'", '"', "+"):
        out = out.replace(ch, "\\" + ch)
    return out


# ------------------------------------------------------------------ prose
#: Greek letters and operators Typst math knows by name.
_GREEK = {"alpha", "beta", "gamma", "delta", "epsilon", "eps", "theta", "kappa", "lambda",
          "mu", "nu", "pi", "rho", "sigma", "tau", "phi", "omega", "Delta", "Gamma",
          "Lambda", "Omega", "Sigma", "Theta", "zeta", "eta", "xi", "chi", "psi"}
_OPS = {"max", "min", "det", "exp", "cos", "sin", "tan", "tanh", "log", "ln", "sup", "inf"}
#: Identifiers with a subscript that are typeset as math in prose (the model's symbols);
#: other names with underscores (parameter keys, effect names, files) stay literal.
PROSE_SYMBOLS = {
    "s_R", "s_O", "k_E", "k_R", "k_V", "k_S", "k_R1", "k_R2", "k_R3", "k_R4", "k_V0", "k_V1",
    "k_V2", "k_V3", "k_S0", "k_S1", "tau_R", "tau_k", "A_R", "A_Ocl", "A_O", "H_O", "Q_S",
    "P_O", "y_d", "v_max", "u_max", "T_1", "E_up", "lambda_max", "theta_k", "alpha_max",
    "alpha_dot", "x_dot", "x_ddot", "alpha_ddot", "tau_R,O", "tau_R,GP", "e_k", "W_k",
    "A_k", "h_11", "h_21", "h_32", "h_42", "h_51", "E_tilde", "alpha_m", "x_m",
}


def math_ident(name: str) -> str:
    """An ASCII identifier (``s_R``, ``alpha_dot``, ``A_Ocl``) as Typst math source."""
    dots = {"_dot": "dot", "_ddot": "dot.double"}
    for suf, acc in dots.items():
        if name.endswith(suf):
            return f"{acc}({math_ident(name[:-len(suf)])})"
    if name.endswith("_tilde"):
        return f"tilde({math_ident(name[:-6])})"
    base, _, sub = name.partition("_")

    def atom(w: str) -> str:
        if len(w) == 1 or w in _GREEK or w in _OPS or w.isdigit():
            return "epsilon" if w == "eps" else w
        return f'"{w}"'

    out = atom(base)
    if sub:
        out += f"_({atom(sub)})" if len(sub) > 1 and not sub.isdigit() else f"_{sub}"
    return out


def math_number(text: str) -> str:
    """A number as Typst math source: ``1.5e-05`` -> ``1.5 times 10^(-5)``."""
    t = text.replace("\u2212", "-")
    m = re.fullmatch(r"([-+]?)(\d+(?:\.\d*)?|\.\d+)(?:[eE]([-+]?\d+))?", t)
    if not m:
        raise ValueError(f"not a number: {text!r}")
    sign, mant, exp = m.groups()
    sign = "-" if sign == "-" else ""
    if exp is None:
        return sign + mant
    e = int(exp)
    if mant in ("1", "1.0", "1."):
        return f"{sign}10^({e})"
    return f"{sign}{mant} times 10^({e})"


_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_SCI = r"(?<![\w.])[-+]?(?:\d+(?:\.\d*)?|\.\d+)[eE][-+]?\d+(?![\w]|\.\d)"
_IDENT = r"[A-Za-z][A-Za-z0-9]*(?:_[A-Za-z0-9]+)*"
#: Unicode superscripts for the exponents of units (m/s^2 -> m/s²).
_SUP = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def _ascii_math(f: str) -> str:
    """An ASCII formula of the workbench's messages as Typst math source."""
    out = []
    tok = re.compile(r"\s+|" + _NUM + "|" + _IDENT + r"|<=|>=|!=|->|\|\||.")
    for m in tok.finditer(f):
        t = m.group(0)
        if t.isspace():
            out.append(" ")
        elif re.fullmatch(_NUM, t):
            out.append(("-" if t[0] == "-" else "") + math_number(t.lstrip("+-")))
        elif t in ("si",):
            out.append('op("si")')
        elif t in ("sqrt", "norm", "dot", "times"):
            out.append(t)
        elif t == "cond":
            out.append('op("cond")')
        elif re.fullmatch(_IDENT, t):
            # a space keeps "A_R (alpha)" from reading the bracket as part of the subscript
            out.append((math_ident(t) + (" " if "_" in t else ""))
                       if (t in PROSE_SYMBOLS or "_" in t or len(t) == 1 or t in _GREEK
                           or t in _OPS) else f'"{t}"')
        elif t in ("<=", ">=", "!=", "->", "||"):
            out.append(t)
        elif t in "#$\\\"@`~;":
            out.append("\\" + t)
        else:
            out.append(t)
    return "".join(out)


#: Formulas of the certificate statements and messages, typeset whole (pattern -> math).
_FORMULAS = [
    r"V = x\^T P x",
    r"A\^T P \+ P A <= -2 \(gamma \+ margin\) P = -2 x " + _NUM + " P",
    r"A\^T P \+ P A <= -2 \(gamma \+ margin\) P",
    r"A\^T P \+ P A \+ 2 gamma P < 0",
    r"\|\|x\(t\)\|\| <= " + _NUM + r" exp\(-" + _NUM + r" t\) \|\|x\(0\)\|\|",
    r"cond\(D P D\) <= kappa = " + _NUM,
    r"cond\(D P D\) <= kappa",
    r"A_R \+ A_R\^T < 0",
    r"lambda_max\(A \+ A\^T\) = " + _NUM + " > 0",
    r"A\(-alpha\) = A\(alpha\)",
    r"\|(?:alpha|alpha_dot|x|v|e|y - y_d)\| (?:<=|<|>=|>) (?:" + _NUM + r"|pi/2)",
    r"(?<![\w.])(?:alpha|gamma|kappa|s_R|s_O|x|t) = " + _NUM + r"(?![\w.])",
    r"(?<![\w.(^])(?:[A-Za-z](?:_[A-Za-z0-9]+)?|[a-z]+_[A-Za-z0-9]+)\(alpha\)",
    r"\(eps \|\|A\|\|\)\^\(1/4\)",
    r"sqrt\(cond P\)",
    r"(?<![\w.])(?:si|sin|cos)\(alpha\)",
]
_FORMULA_RE = re.compile("|".join(f"(?:{p})" for p in _FORMULAS))


def _formula_math(f: str) -> str:
    """A formula of :data:`_FORMULAS` as Typst math source."""
    return _ascii_math(re.sub(r"-2 x (" + _NUM + ")", r"-2 dot \1", f))


def typst_prose(s: str) -> str:
    """Plain workbench text as Typst markup, typeset as a reader expects.

    * command-line options (``--params``) and `back-ticked` commands become raw text
      (never typographic dashes);
    * numbers in scientific notation become math (``1.5e-05`` as 1.5 x 10^-5, set
      with a superscript);
    * the formulas of certificates and messages (``V = x^T P x``, ``|alpha| <= 0.75``)
      and the model's symbols (``s_R``, ``alpha_dot``, ``A_Ocl(alpha)``) become math;
    * exponents of units (``m/s^2``) become superscripts;
    * everything else is escaped text (no markup, no typographic substitution).

    Parameters
    ----------
    s : str
        Text as the workbench writes it for a terminal.

    Returns
    -------
    str
        Typst markup.
    """
    s = str(s)
    pat = re.compile(
        r"(?P<code>`[^`\n]+`)"
        r"|(?P<opt>(?<![\w-])--[A-Za-z][\w-]*(?:=[^\s,;)]+)?)"
        r"|(?P<formula>" + _FORMULA_RE.pattern + ")"
        r"|(?P<sci>" + _SCI + ")"
        r"|(?P<times10>" + _NUM + r" ?[x×] ?10\^\(?[-+−]?\d+\)?)"
        r"|(?P<pow10>(?<![\w.])10\^\(?[-+−]?\d+\)?(?![\w.]))"
        r"|(?P<unit>(?<=[a-z/])(?<![A-Za-z]_)(?:s|m|rad|Hz|V|A|N)\^-?\d(?![\w(]))"
        r"|(?P<supafter>(?<=[\])])\^(?:\(-?[\w./+ -]+\)|-?\w+))"
        r"|(?P<pow>(?<![\w.])" + _IDENT + r"\^(?:\(-?[\w./+ -]+\)|-?\w+)(?:\(alpha\))?(?![\w(]))"
        r"|(?P<sym>(?<![\w.])(?:" + "|".join(sorted(map(re.escape, PROSE_SYMBOLS), key=len,
                                                   reverse=True)) + r")(?![\w]|\.\w))"
        r"|(?P<greek>(?<![\w.=])(?:alpha|gamma|kappa|lambda|tau|pi|theta|epsilon|sigma)"
        r"(?![\w=(]|\.\w))")
    out, pos = [], 0
    for m in pat.finditer(s):
        out.append(typst_text(s[pos:m.start()]))
        kind, t = m.lastgroup, m.group(0)
        if kind == "code":
            out.append(_raw(t[1:-1]))
        elif kind == "opt":
            out.append(_raw(t))
        elif kind == "formula":
            out.append(f"${_formula_math(t)}$")
        elif kind == "sci":
            out.append(f"${math_number(t)}$")
        elif kind == "times10":
            mm = re.fullmatch("(" + _NUM + r") ?[x×] ?10\^\(?([-+−]?\d+)\)?", t)
            e = mm.group(2).replace("−", "-")
            out.append(f"${mm.group(1)} times 10^({int(e)})$")
        elif kind == "supafter":          # "[x, alpha]^T": a superscript after a bracket
            out.append(f"#super[{typst_text(t[1:].strip('()'))}]")
        elif kind == "pow10":
            e = t[3:].strip("()").replace("−", "-")
            out.append(f"$10^({int(e)})$")
        elif kind == "unit":
            base, _, e = t.partition("^")
            out.append(typst_text(base) + e.translate(_SUP))
        elif kind == "pow":
            out.append(f"${_ascii_math(t)}$")
        else:      # sym, greek
            out.append(f"${math_ident(t)}$")
        pos = m.end()
    out.append(typst_text(s[pos:]))
    return "".join(out)


def _raw(code: str) -> str:
    """Inline raw text (monospace, no substitution)."""
    if "`" in code:
        return "#raw(" + '"' + code.replace("\\", "\\\\").replace('"', '\\"') + '"' + ")"
    return f"`{code}`"


__all__ = ["FUNCS", "PROSE_SYMBOLS", "SYMBOLS", "math_ident", "math_number", "typst_math",
           "typst_prose", "typst_text"]
