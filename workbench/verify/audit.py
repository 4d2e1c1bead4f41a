"""Audit of the paper's printed equations against the program's own derivation.

Each printed formula (transcribed in :mod:`workbench.verify.printed`) is evaluated at
many random angles and random parameter sets and checked

* against the derivation of :mod:`workbench.design.derive` (same quantity),
* against its purpose (does it place the poles where the text says; does the
  swing-up law make the energy error decrease; does (34) hold),
* for dimensional consistency: a formula is consistent when it transforms with the
  power of its unit under a change of the length, time and mass units.

Assume nothing printed is right. Where the print writes sin(alpha) but the quasi-
linear form needs si(alpha) = sin(alpha)/alpha, both readings are checked: ``status``
is the verdict on the formula *as printed*, ``status_si_reading`` the verdict when
sin is read as si.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from workbench.design import derive, evaluate, functions
from workbench.design.derive import H_O_ENTRIES, model_formulas
from workbench.errors import OptionError
from workbench.model.params import PARAM_NAMES, Parameters
from workbench.model.symbolic import (
    OBSERVER_STATES, observer_measurement_matrix, output, quasi_linear, rhs, si,
)
from workbench.status import Verdict
from workbench.verify import printed as P
from workbench.protocol import ResultProtocol
from workbench.files import format_table

REL_TOL = 1e-9
# Unit exponents (length, time, mass) of each audited quantity.
DIMS = {
    "16.kR1": (1, -1, 0), "16.kR2": (1, 0, 0), "16.kR3": (0, -1, 0), "16.kR4": (0, 0, 0),
    "24.kV0": (0, -1, 0), "24.kV1": (0, 0, 0), "24.kV2": (0, 1, 0), "24.kV3": (0, 2, 0),
    "29.h11": (0, -1, 0), "29.h21": (0, -2, 0), "29.h32": (0, -1, 0), "29.h42": (0, -2, 0),
    "29.h51": (0, -3, 0), "35": (1, 1, 0), "36": (1, 2, 0),
    "42": (2, -2, 1), "43": (2, -3, 1), "45": (1, -1, 0),
}
# How each sampled quantity scales with the length (L), time (T) and mass (M) units.
SCALING = {"g": (1, -2, 0), "a": (1, 0, 0), "m": (0, 0, 1), "T1": (0, 1, 0), "s_R": (0, -1, 0),
           "s_O": (0, -1, 0), "alpha_dot": (0, -1, 0), "x": (1, 0, 0), "x_dot": (1, -1, 0),
           "v": (1, -2, 0)}


@dataclass
class AuditEntry:
    """Verdict on one printed formula.

    Attributes
    ----------
    id : str
        Equation number, with the printed component name for vector formulas.
    printed : str
        The formula as printed.
    checked : str
        What was checked.
    status : Verdict
        ``HOLDS`` or ``FAILS`` for the formula as printed.
    evidence : str
        Largest error, a counterexample, or the argument.
    max_abs_error : float or None
        Largest absolute deviation from the derivation (as printed), None where no
        number applies.
    max_rel_error : float or None
    status_si_reading : Verdict or None
        Verdict when the printed sin(alpha) is read as si(alpha); None where the
        formula has no sin(alpha).
    dimensionally_consistent : bool or None
    corrected : str
        The corrected form where it fails (from the derivation).
    """

    id: str
    printed: str
    checked: str
    status: Verdict
    evidence: str
    max_abs_error: float | None = None
    max_rel_error: float | None = None
    status_si_reading: Verdict | None = None
    dimensionally_consistent: bool | None = None
    corrected: str = ""


@dataclass
class AuditResult(ResultProtocol):
    """All audit entries, failures first in :meth:`ordered`.

    Attributes
    ----------
    entries : list of AuditEntry
    seed : int
        Seed of the random samples.
    n_samples : int
        Random (angle, parameter set) samples per formula.
    """

    entries: list[AuditEntry]
    seed: int
    n_samples: int
    base_params: dict[str, Any] = field(default_factory=dict)

    def ordered(self) -> list[AuditEntry]:
        return sorted(self.entries, key=lambda e: (e.status != Verdict.FAILS, _id_key(e.id)))

    def counts(self) -> dict[str, int]:
        return {Verdict.HOLDS: sum(e.status == Verdict.HOLDS for e in self.entries),
                Verdict.FAILS: sum(e.status == Verdict.FAILS for e in self.entries),
                "holds_si_reading": sum(e.status_si_reading == Verdict.HOLDS
                                        for e in self.entries if e.status == Verdict.FAILS)}

    def to_dict(self) -> dict[str, Any]:
        return {"equations": [asdict(e) for e in self.ordered()], "counts": self.counts(),
                "seed": self.seed, "n_samples": self.n_samples, "params": self.base_params}

    def text(self) -> str:
        """What ``workbench audit`` prints: the counts, then one row per equation,
        failures first."""
        rows = [{"eq.": e.id, "status": e.status,
                 "si reading": e.status_si_reading or "",
                 "dim.": {True: "ok", False: "BAD", None: ""}[e.dimensionally_consistent],
                 "checked": e.checked, "evidence": e.evidence, "corrected form": e.corrected}
                for e in self.ordered()]
        c = self.counts()
        return (f"Audit of the printed equations: {c[Verdict.FAILS]} fail, {c[Verdict.HOLDS]} "
                f"hold as printed; {c['holds_si_reading']} of the failures hold when "
                f"sin(alpha) is read as si(alpha). {self.n_samples} random samples, seed "
                f"{self.seed}.\n"
                + format_table(rows, ["eq.", "status", "si reading", "dim.", "checked",
                                      "evidence", "corrected form"],
                               {"checked": 30, "evidence": 60, "corrected form": 34}))


def _id_key(i: str):
    head, _, tail = i.partition(".")
    return (float(head) if head.replace(".", "").isdigit() else 1e9, tail)


# ------------------------------------------------------------------ sampling
def _sample_params(rng, n: int, base: Parameters) -> dict[str, np.ndarray]:
    b = {**base.plant, **base.design}
    spread = lambda v, lo, hi: v * rng.uniform(lo, hi, n)  # noqa: E731
    return {
        "g": spread(b["g"], 0.98, 1.02), "a": spread(b["a"], 0.2, 3.0),
        "m": spread(b["m"], 0.2, 5.0), "T1": spread(b["T1"], 0.2, 5.0),
        "s_R": spread(b["s_R"], 0.2, 3.0), "s_O": spread(b["s_O"], 0.2, 3.0),
        "k_E": np.full(n, b["k_E"]),
    }


def _context(alpha, prm, rng, reading: str) -> P.Context:
    n = alpha.size
    sin_al = np.sin(alpha)
    si_al = np.array(si()(alpha.reshape(1, -1))).ravel()
    kR = _derived("k_R", alpha, prm)[:, :, 0]
    state = _states(rng, n, prm)
    return P.Context(alpha=alpha, **state, g=prm["g"], a=prm["a"], m=prm["m"], T1=prm["T1"],
                     s_R=prm["s_R"], s_O=prm["s_O"], k_tilde=np.full(n, 1.0),
                     sn=sin_al if reading == "printed" else si_al, cs=np.cos(alpha), kR=kR)


def _states(rng, n, prm):
    return {"alpha_dot": rng.uniform(-8, 8, n) * np.sqrt(prm["g"] / prm["a"]) / 4,
            "x": rng.uniform(-0.5, 0.5, n) * prm["a"],
            "x_dot": rng.uniform(-1, 1, n) * np.sqrt(prm["g"] * prm["a"]),
            "v": rng.uniform(-1, 1, n) * prm["g"]}


def _pmatrix(prm: dict[str, np.ndarray]) -> np.ndarray:
    return np.vstack([prm[k] for k in PARAM_NAMES])


def _derived(name: str, alpha: np.ndarray, prm: dict[str, np.ndarray]) -> np.ndarray:
    """Derived function ``name`` at per-sample parameters, shape (N, r, c)."""
    f = derive.functions()[name]
    out = np.array(f(alpha.reshape(1, -1), _pmatrix(prm)), dtype=float)
    r, c = f.size1_out(0), f.size2_out(0)
    return out.reshape(r, alpha.size, c).transpose(1, 0, 2)


def _scaled(prm, state, lam, mu, kap):
    out_p = dict(prm)
    out_s = dict(state)
    for k, (dl, dt, dm) in SCALING.items():
        f = lam ** dl * mu ** dt * kap ** dm
        if k in out_p:
            out_p[k] = prm[k] * f
        elif k in out_s:
            out_s[k] = state[k] * f
    return out_p, out_s


def _dimension_ok(fn: Callable, eid: str, alpha, prm, reading) -> bool | None:
    if eid not in DIMS:
        return None
    lam, mu, kap = 2.3, 1.7, 1.9
    base = _context(alpha, prm, np.random.default_rng(7), reading)
    sp, ss = _scaled(prm, {k: getattr(base, k) for k in ("alpha_dot", "x", "x_dot", "v")},
                     lam, mu, kap)
    scaled = _context(alpha, sp, np.random.default_rng(7), reading)
    for k, v in ss.items():
        setattr(scaled, k, v)
    dl, dt, dm = DIMS[eid]
    with np.errstate(all="ignore"):
        ratio = fn(scaled) / fn(base)
    expect = lam ** dl * mu ** dt * kap ** dm
    ok = np.isfinite(ratio)
    return bool(np.allclose(ratio[ok], expect, rtol=1e-8)) if ok.any() else None


def _compare(have: np.ndarray, want: np.ndarray) -> tuple[float, float, int]:
    have = np.asarray(have, dtype=float)
    want = np.asarray(want, dtype=float)
    err = np.abs(have - want).reshape(have.shape[0], -1)
    scale = np.maximum(np.abs(want).reshape(want.shape[0], -1).max(axis=1), 1e-300)
    with np.errstate(invalid="ignore"):
        rel = err.max(axis=1) / scale
    rel = np.where(np.isfinite(rel), rel, np.inf)
    i = int(np.argmax(rel))
    return float(np.nanmax(err)), float(rel[i]), i


def _pretty(name: str, index) -> str:
    """A derived entry as text, e.g. for the corrected form of a failing formula."""
    import sympy as sp

    return _pretty_sym(sp.simplify(derive.formula(name, index)))


def _pretty_sym(expr) -> str:
    return str(expr).replace("**", "^")


# ------------------------------------------------------------------- the audit
def audit(params: Parameters | None = None, n_samples: int = 400, seed: int = 20240607,
          printed: dict[str, Callable] | None = None) -> AuditResult:
    """Check every transcribed formula.

    Parameters
    ----------
    params : Parameters, optional
        Centre of the random parameter sets (each parameter is varied around it).
    n_samples : int
        Random (angle, parameter set) samples per formula.
    seed : int
        Seed of the random samples (reported in the result).
    printed : dict, optional
        Transcriptions to audit (default :data:`workbench.verify.printed.PRINTED`);
        tests pass a corrupted copy to check that the audit notices.

    Returns
    -------
    AuditResult
    """
    if not isinstance(n_samples, (int, np.integer)) or n_samples < 10:
        raise OptionError(f"n_samples = {n_samples!r} must be an integer >= 10")
    base = Parameters.default() if params is None else params
    T = dict(P.PRINTED if printed is None else printed)
    rng = np.random.default_rng(seed)
    prm = _sample_params(rng, n_samples, base)
    alpha = rng.uniform(-(math.pi / 2 - 1e-3), math.pi / 2 - 1e-3, n_samples)
    alpha[:5] = [1e-4, -1e-6, 0.01, 1.5, -1.5]  # near 0, where sin and si differ most in role
    ctx = {r: _context(alpha, prm, np.random.default_rng(seed + 1), r) for r in ("printed", "si")}
    entries: list[AuditEntry] = []

    def vs_derived(eid, name, index, what):
        fn = T[eid]
        want = _derived(name, alpha, prm)[:, index[0], index[1]]
        res = {}
        for r in ("printed", "si"):
            with np.errstate(all="ignore"):
                res[r] = _compare(fn(ctx[r])[:, None], want[:, None])
        uses_sin = not np.allclose(fn(ctx["printed"]), fn(ctx["si"]), rtol=0, atol=0, equal_nan=True)
        st = {r: Verdict.of(res[r][1] <= REL_TOL) for r in res}
        ab, rel, i = res["printed"]
        ev = (f"as printed: max rel. error {rel:.3g} (at alpha = {alpha[i]:.4g} rad)")
        if uses_sin:
            ev += f"; reading sin as si: max rel. error {res['si'][1]:.3g}"
            with np.errstate(all="ignore"):
                at0 = fn(_context(np.array([0.0]), {k: v[:1] for k, v in prm.items()},
                                  np.random.default_rng(0), "printed"))
            if not np.all(np.isfinite(at0)):
                ev += "; as printed it is singular at alpha = 0 (division by sin 0), where the derived gain is finite"
        dim = _dimension_ok(fn, eid, alpha[5:60], {k: v[5:60] for k, v in prm.items()}, "si")
        if dim is False:
            ev += "; dimensionally inconsistent"
        corrected = ""
        if st["printed"] == Verdict.FAILS:
            corrected = ("read sin(alpha) as si(alpha)" if uses_sin and st["si"] == Verdict.HOLDS
                         else f"{eid.split('.')[-1]} = {_pretty(name, index)}")
        entries.append(AuditEntry(
            id=eid, printed=P.PRINTED_TEXT.get(eid, ""), checked=what, status=st["printed"],
            evidence=ev, max_abs_error=_finite(ab), max_rel_error=_finite(rel),
            status_si_reading=st["si"] if uses_sin else None, dimensionally_consistent=dim,
            corrected=corrected))
        return st

    # --- (6), (8): the quasi-linear form reproduces (5) and (4)
    entries.append(_check_quasi_linear(alpha, prm, rng))
    # --- (12)
    entries.append(_check_12(T["12"], alpha, prm))
    # --- (16)
    for i in range(4):
        vs_derived(f"16.kR{i + 1}", "k_R", (i, 0),
                   f"k_R{i + 1} vs the derived gain for (s - s_R)^4 (13)-(14)")
    entries.append(_check_poles_16(T, ctx, alpha, prm))
    # --- (18)
    entries.append(_check_18(base))
    # --- (19), (20)
    entries.append(_check_19(T["19"], ctx, alpha, prm))
    entries.append(_check_20(alpha, prm))
    # --- (24)
    for i in range(4):
        vs_derived(f"24.kV{i}", "k_V", (i, 0),
                   f"k_V{i} (in the derived k_R) vs the derived feedforward gain of (22)-(23)")
    # --- (25), (26)
    entries.append(_check_25(P.P25_C, P.P25_Y_ORDER))
    entries.append(_check_26(T["26.A21"], ctx, alpha, prm))
    # --- (29), (28), (30)
    for name, (r, c) in H_O_ENTRIES.items():
        vs_derived(f"29.{name}", "H_O", (r, c), f"{name} vs the derived observer gain for (s - s_O)^5")
    entries.append(_check_28(T, ctx, alpha, prm))
    entries.append(_check_30(T["30"], ctx, alpha, prm))
    # --- (35), (36)
    vs_derived("35", "k_S", (0, 0), "k_S0 (in the derived k_R) vs the gain derived from (34)")
    vs_derived("36", "k_S", (1, 0), "k_S1 (in the derived k_R) vs the gain derived from (34)")
    # --- (40)
    entries.append(_check_40(T["40"]))
    # --- (42)-(45)
    entries += _check_energy(T, prm, rng)
    return AuditResult(entries=entries, seed=seed, n_samples=n_samples,
                       base_params=base.to_mapping())


def _check_40(fn) -> AuditEntry:
    # the paper's GP has one input (alpha_dot_hat), trained on a few hundred points
    n_z, n_train = 1, 300
    size = int(fn(n_z, n_train))
    z = np.zeros(n_z)
    try:
        z @ np.diag(np.ones(size)) @ z
        ok, why = size == n_z, ""
    except ValueError as exc:
        ok, why = False, f" (evaluating the quadratic form raises: {exc})"
    return AuditEntry(
        id="40", printed=P.PRINTED_TEXT["40"],
        checked="size of Lambda in (z_i - z_j)^T Lambda^-1 (z_i - z_j) for n_z = 1 input and "
                f"l = {n_train} training points",
        status=Verdict.of(ok),
        evidence=(f"the print gives Lambda {size} x {size}, the inputs have n_z = {n_z}" + why
                  + ("" if ok else ": one length scale per input dimension is needed")),
        corrected="" if ok else "Lambda = diag(lambda_1, ..., lambda_{n_z})")


def _finite(v):
    return float(v) if v is not None and math.isfinite(v) else None


def _check_quasi_linear(alpha, prm, rng) -> AuditEntry:
    n = alpha.size
    st = _states(rng, n, prm)
    X = np.vstack([alpha, st["alpha_dot"], st["x"], st["x_dot"]])
    u = rng.uniform(-2, 2, n)
    tau = rng.uniform(-5, 5, n)
    Pm = _pmatrix(prm)
    f_nl = np.array(rhs()(X, u.reshape(1, -1), tau.reshape(1, -1), Pm))
    y_nl = np.array(output()(X, Pm)).ravel()
    A, b, e, c = (np.array(z) for z in quasi_linear()(alpha.reshape(1, -1), Pm))
    A = A.reshape(4, n, 4).transpose(1, 0, 2)
    f_ql = (np.einsum("nij,jn->in", A, X) + b * u + e * tau)
    y_ql = np.einsum("in,in->n", c, X)
    err = max(np.abs(f_ql - f_nl).max() / np.abs(f_nl).max(), np.abs(y_ql - y_nl).max() /
              np.abs(y_nl).max())
    ok = err < 1e-12
    return AuditEntry(
        id="6", printed=P.PRINTED_TEXT["6"] + "; (8): " + P.PRINTED_TEXT["8"],
        checked="A(alpha) x + b u + e tau_R and c^T x reproduce (5) and (4) at random states "
                "(alpha = 1e-4, -1e-6, 0.01, +-1.5 included)",
        status=Verdict.of(ok),
        evidence=f"max relative deviation {err:.3g} over {n} random states", max_abs_error=float(
            max(np.abs(f_ql - f_nl).max(), np.abs(y_ql - y_nl).max())), max_rel_error=float(err))


def _check_12(fn, alpha, prm) -> AuditEntry:
    al = np.concatenate([[0.0], alpha])
    pr = {k: np.concatenate([v[:1], v]) for k, v in prm.items()}
    det = _derived("det_Q_S", al, pr)[:, 0, 0]
    out = {}
    for r in ("printed", "si"):
        cond = fn(_context(al, pr, np.random.default_rng(0), r))
        # the printed statement: det != 0 exactly where cond != 0
        mismatch = (np.abs(cond) < 1e-300) != (np.abs(det) < 1e-300)
        out[r] = (not mismatch.any(), mismatch)
    return AuditEntry(
        id="12", printed=P.PRINTED_TEXT["12"],
        checked="zero set of the derived det Q_S vs the printed condition",
        status=Verdict.of(out["printed"][0]),
        evidence=(f"det Q_S(0) = {det[0]:.6g} != 0 while cos(0) sin(0) = 0: the printed condition "
                  "wrongly excludes alpha = 0" if not out["printed"][0] else "zero sets agree")
        + ("; with si for sin the zero sets agree (cos(alpha) si(alpha) != 0)" if out["si"][0] else ""),
        status_si_reading=Verdict.of(out["si"][0]),
        corrected=f"det Q_S = {_pretty('det_Q_S', (0, 0))} != 0, i.e. cos(alpha) si(alpha) != 0"
                  if not out["printed"][0] else "")


def _closed_loop_coeff_error(A, b, k, want):
    """Relative coefficient error of det(sI - A + b k^T) against ``want`` (N, n+1)."""
    err = np.zeros(A.shape[0])
    for j in range(A.shape[0]):
        with np.errstate(all="ignore"):
            M = A[j] - np.outer(b[j], k[j])
        if not np.all(np.isfinite(M)):
            err[j] = np.inf
            continue
        co = np.poly(M)
        err[j] = np.max(np.abs(co - want[j]) / np.maximum(np.abs(want[j]), 1e-300))
    return err


def _ql_batch(alpha, prm):
    A, b, e, c = (np.array(z) for z in quasi_linear()(alpha.reshape(1, -1), _pmatrix(prm)))
    n = alpha.size
    return A.reshape(4, n, 4).transpose(1, 0, 2), b.T, e.T, c.T


def _check_poles_16(T, ctx, alpha, prm) -> AuditEntry:
    A, b, _e, _c = _ql_batch(alpha, prm)
    want = np.array([np.poly(np.full(4, s)) for s in prm["s_R"]])
    res = {}
    for r in ("printed", "si"):
        with np.errstate(all="ignore"):
            k = np.column_stack([T[f"16.kR{i}"](ctx[r]) for i in range(1, 5)])
        res[r] = _closed_loop_coeff_error(A, b, k, want)
    j = int(np.argmax(np.where(np.isfinite(res["si"]), res["si"], 0)))
    with np.errstate(all="ignore"):
        k_si = np.column_stack([T[f"16.kR{i}"](ctx["si"]) for i in range(1, 5)])
    poles = np.linalg.eigvals(A[j] - np.outer(b[j], k_si[j]))
    ok = {r: bool(np.all(res[r] <= 1e-8)) for r in res}
    # which printed gains differ from the derived ones (sin read as si)
    dev = np.max(np.abs(k_si - ctx["si"].kR) / np.maximum(np.abs(ctx["si"].kR), 1e-300), axis=0)
    wrong = [i for i in range(4) if not dev[i] <= REL_TOL]
    corrected = "; ".join(f"k_R{i + 1} = {_pretty('k_R', (i, 0))}" for i in wrong)
    if not ok["printed"]:
        corrected = (corrected + "; " if corrected else "") + "read sin(alpha) as si(alpha)"
    return AuditEntry(
        id="16", printed="(16) as a set", checked="do the printed k_R1..k_R4 place all four poles "
        "of A - b k^T at s_R (13)-(14)?", status=Verdict.of(ok["printed"]),
        evidence=(f"reading sin as si, at alpha = {alpha[j]:.4g}, s_R = {prm['s_R'][j]:.4g}: poles "
                  f"{np.array2string(np.sort_complex(poles), precision=3)}; max rel. coefficient "
                  f"error {np.max(res['si'][np.isfinite(res['si'])]):.3g}"
                  + (f"; differing from the derivation: "
                     f"{', '.join(f'k_R{i + 1}' for i in wrong)}" if wrong else "")),
        status_si_reading=Verdict.of(ok["si"]),
        max_rel_error=_finite(float(np.max(res["si"]))),
        corrected="" if ok["printed"] else corrected)


def _check_18(base: Parameters) -> AuditEntry:
    al = np.linspace(-(math.pi / 2 - 1e-3), math.pi / 2 - 1e-3, 1001)
    A_R = evaluate("A_R", al, base)
    lam = np.array([np.linalg.eigvalsh(M + M.T).max() for M in A_R])
    i = int(np.argmax(lam))
    ok = bool(lam.max() < 0)
    return AuditEntry(
        id="18", printed=P.PRINTED_TEXT["18"],
        checked="largest eigenvalue of A_R + A_R^T over |alpha| < pi/2 (default parameters)",
        status=Verdict.of(ok),
        evidence=f"max eigenvalue {lam.max():.4g} at alpha = {al[i]:.4g} rad; at alpha = 0: "
                 f"{lam[np.argmin(np.abs(al))]:.4g}" + ("" if ok else
                 ": P = I is no Lyapunov matrix for this closed loop"),
        max_abs_error=None,
        corrected="" if ok else "a common P from the LMIs of `workbench certify` (not P = I)")


def _check_19(fn, ctx, alpha, prm) -> AuditEntry:
    n = alpha.size
    rng = np.random.default_rng(3)
    st = _states(rng, n, prm)
    X = np.vstack([alpha, st["alpha_dot"], st["x"], st["x_dot"]])
    y = np.array(output()(X, _pmatrix(prm))).ravel()
    res = {}
    for r in ("printed", "si"):
        c = fn(ctx[r])
        yc = np.einsum("ni,in->n", c, X)
        res[r] = float(np.max(np.abs(yc - y)))
    ok = {r: res[r] < 1e-12 * max(1.0, np.abs(y).max()) for r in res}
    return AuditEntry(
        id="19", printed=P.PRINTED_TEXT["19"], checked="c^T(alpha) x reproduces y = x - a sin(alpha) (4)",
        status=Verdict.of(ok["printed"]),
        evidence=f"as printed: max |c^T x - y| = {res['printed']:.3g} m (it gives x - a alpha "
                 f"sin(alpha)); reading sin as si: {res['si']:.3g} m",
        max_abs_error=res["printed"], status_si_reading=Verdict.of(ok["si"]),
        corrected="" if ok["printed"] else "c^T = [-a si(alpha), 0, 1, 0], as in (8)")


def _check_20(alpha, prm) -> AuditEntry:
    nb = _derived("num_b", alpha, prm)[:, :, 0]
    scale = np.abs(nb).max()
    b1 = np.abs(nb[:, 1]).max() / scale
    b3 = np.abs(nb[:, 3]).max() / scale
    nb0 = _derived("num_b", np.array([0.0]), {k: v[:1] for k, v in prm.items()})[0, :, 0]
    ok = b3 < 1e-12
    b2_zero_at_0 = abs(nb0[2]) < 1e-12 * scale
    ev = (f"s^3 coefficient {b3:.2g} (relative): numerator of degree {2 if ok else 3}"
          + ("; b1 vanishes identically (max |b1| relative " if b1 < 1e-12 else "; b1 != 0 (max |b1| relative ")
          + f"{b1:.2g}); b2 = {_pretty('num_b', (2, 0))}, b2(0) = {nb0[2]:.2g}")
    if b2_zero_at_0:
        ev += ": at alpha = 0 the numerator is the constant b0 and the two transfer zeros go to infinity"
    return AuditEntry(
        id="20", printed=P.PRINTED_TEXT["20"],
        checked="degree of the numerator of c^T (sI - A + b k^T)^-1 b; denominator (s - s_R)^4",
        status=Verdict.of(ok), evidence=ev, max_abs_error=None)


def _check_25(C: np.ndarray, labels: tuple[str, str]) -> AuditEntry:
    states = OBSERVER_STATES
    xo = np.array([0.3, -1.1, 0.7, 0.2, 0.05])
    y = C @ xo
    want = np.array([xo[states.index(n)] for n in labels])
    ok = bool(np.allclose(y, want))
    picked = [states[int(np.argmax(row))] for row in C]
    return AuditEntry(
        id="25", printed=P.PRINTED_TEXT["25"],
        checked="C x_o against the measurement vector as labelled",
        status=Verdict.of(ok),
        evidence=f"C picks [{', '.join(picked)}] from x_o, the label says [{', '.join(labels)}]",
        corrected="" if ok else f"y = [{', '.join(picked)}]^T with the printed C (the workbench's "
                                "order), or swap C's rows")


def _check_26(fn, ctx, alpha, prm) -> AuditEntry:
    A_O = _derived("A_O", alpha, prm)
    H = _derived("H_O", alpha, prm)
    # (b) the printed order of the errors multiplying H_O's columns
    states = OBSERVER_STATES
    C_pr = np.zeros((2, 5))
    for col, name in enumerate(P.P26_ERROR_ORDER):
        C_pr[col, states.index(name)] = 1.0
    eig = np.array([np.linalg.eigvals(A_O[j] - H[j] @ C_pr) for j in range(alpha.size)])
    pole_dev = float(np.max(np.abs(eig - prm["s_O"][:, None]) / np.abs(prm["s_O"])[:, None]))
    order_ok = pole_dev < 1e-3      # generous: a fivefold root is moved by round-off
    # (a) quasi-linear: A21 alpha must give the gravity term of (5), the derived A_O(2,1) alpha
    res, dev = {}, {}
    for r in ("printed", "si"):
        d = np.abs(fn(ctx[r]) * alpha - A_O[:, 1, 0] * alpha)
        dev[r] = float(d.max())
        res[r] = dev[r] <= 1e-12 * float(np.abs(A_O[:, 1, 0] * alpha).max()) and order_ok
    j = int(np.argmax(np.max(np.abs(eig - prm["s_O"][:, None]), axis=1)))
    return AuditEntry(
        id="26", printed=P.PRINTED_TEXT["26"],
        checked="A_O(2,1) in the quasi-linear sense, and which measurement error each column of "
                "H_O multiplies",
        status=Verdict.of(res["printed"]),
        evidence=f"(a) max |A_O(2,1) alpha - (g/a) sin(alpha)| = {dev['printed']:.3g} rad/s^2 as "
                 f"printed, {dev['si']:.3g} with si; (b) with the error order "
                 f"[{', '.join(n + ' - ' + n + '_hat' for n in P.P26_ERROR_ORDER)}] the derived gains "
                 f"give observer eigenvalues {np.array2string(np.sort_complex(eig[j]), precision=3)} "
                 f"at alpha = {alpha[j]:.4g} (max relative distance to s_O {pole_dev:.2g})",
        max_abs_error=dev["printed"], status_si_reading=Verdict.of(res["si"]),
        corrected="" if res["printed"] else
        ("A_O(2,1) = (g/a) si(alpha); " if dev["printed"] > dev["si"] else "")
        + ("" if order_ok else "H_O multiplies [alpha - alpha_hat, x - x_hat]^T"))


def _check_28(T, ctx, alpha, prm) -> AuditEntry:
    A_O = _derived("A_O", alpha, prm)
    C = observer_measurement_matrix()
    s_O = prm["s_O"][:, None]
    eig, ok, max_re = {}, {}, {}
    for r in ("printed", "si"):
        H = np.zeros((alpha.size, 5, 2))
        for name, (i, c) in H_O_ENTRIES.items():
            H[:, i, c] = T[f"29.{name}"](ctx[r])
        eig[r] = np.array([np.linalg.eigvals(A_O[j] - H[j] @ C) for j in range(alpha.size)])
        max_re[r] = float(eig[r].real.max())
        ok[r] = bool(max_re[r] < 0 and np.max(np.abs(eig[r] - s_O) / np.abs(s_O)) < 1e-3)
    e = eig["si"]
    d_plus = float(np.max(np.abs(e - s_O) / np.abs(s_O)))
    d_minus = float(np.max(np.abs(e + s_O) / np.abs(s_O)))
    where = ("at s_O" if d_plus < 1e-3 else "at -s_O > 0: (29) solves (s + s_O)^5"
             if d_minus < 1e-3 else "neither at s_O nor at -s_O")
    corrected = "; ".join(f"{n} = {_pretty('H_O', idx)}" for n, idx in H_O_ENTRIES.items())
    return AuditEntry(
        id="28", printed=P.PRINTED_TEXT["28"],
        checked="eigenvalues of A_O - H_O C with the printed gains (29), angle error in column 1",
        status=Verdict.of(ok["printed"]),
        evidence=f"largest real part {max_re['printed']:.4g} 1/s as printed, {max_re['si']:.4g} "
                 f"with si; reading sin as si the eigenvalues lie {where} (max relative distance "
                 f"to s_O {d_plus:.2g}, to -s_O {d_minus:.2g}, round-off of a multiple root "
                 "included)" + ("; the observer as printed is unstable" if max_re["printed"] > 0
                                else ""),
        status_si_reading=Verdict.of(ok["si"]), max_abs_error=None,
        corrected="" if ok["printed"] else corrected)


def _check_30(fn, ctx, alpha, prm) -> AuditEntry:
    want = _derived("A_Ocl", alpha, prm)
    with np.errstate(all="ignore"):
        have = fn(ctx["si"])
    ab, rel, i = _compare(have, want)
    # structure claim: only (2,4) depends on alpha
    grid = np.linspace(-1.5, 1.5, 7)
    one = {k: np.full(7, v[0]) for k, v in prm.items()}
    Wg = _derived("A_Ocl", grid, one)
    varying = np.argwhere(np.ptp(Wg, axis=0) > 1e-12 * np.abs(Wg).max())
    only24 = varying.tolist() == [[1, 3]]
    # the entries that differ from the derivation (relative to the matrix's scale)
    diff = np.abs(np.nan_to_num(have - want, nan=np.inf)).max(axis=0) / np.abs(want).max()
    bad = [(int(r), int(c)) for r, c in np.argwhere(diff > REL_TOL)]
    listed = ", ".join(f"({r + 1},{c + 1})" for r, c in bad)
    return AuditEntry(
        id="30", printed=P.PRINTED_TEXT["30"],
        checked="printed A_O,cl vs the derived A_O - H_O C; which entries depend on alpha",
        status=Verdict.of(not rel > REL_TOL),
        evidence=f"max rel. deviation {rel:.3g}" + (f" in the entries {listed}" if bad else "")
                 + f"; the claim that only the (2,4) entry depends on alpha "
                 f"{Verdict.of(only24)}", max_abs_error=_finite(ab),
        max_rel_error=_finite(rel),
        corrected="; ".join(f"({r + 1},{c + 1}) = {_pretty('A_Ocl', (r, c))}" for r, c in bad))


def _check_energy(T, prm, rng) -> list[AuditEntry]:
    f = functions()
    n = prm["g"].size
    st = _states(rng, n, prm)
    # alpha over the whole circle for the energy checks
    al = rng.uniform(-math.pi, math.pi, n)
    X = np.vstack([al, st["alpha_dot"], st["x"], st["x_dot"]])
    Pm = _pmatrix(prm)
    E, E_tilde = (np.array(z).ravel() for z in f["energy"](X, Pm))
    tau = np.zeros((1, n))
    E_dot, dEdv = (np.array(z).ravel() for z in f["energy_rate"](X, st["v"].reshape(1, -1), tau, Pm))
    c = P.Context(alpha=al, **st, g=prm["g"], a=prm["a"], m=prm["m"], T1=prm["T1"], s_R=prm["s_R"],
                  s_O=prm["s_O"], k_tilde=np.full(n, 1.0), sn=np.sin(al), cs=np.cos(al),
                  kR=np.zeros((n, 4)))
    out = []
    # (42): compare the printed energy with the derivation's, and check conservation
    e42 = np.abs(T["42"](c) - E).max()
    free = np.abs(np.array(f["energy_rate"](X, np.zeros((1, n)), tau, Pm)[0])).max()
    ok42 = e42 < 1e-12 * np.abs(E).max()
    dim = _dimension_ok(T["42"], "42", al[:50], {k: v[:50] for k, v in prm.items()}, "si")
    out.append(AuditEntry(
        id="42", printed=P.PRINTED_TEXT["42"],
        checked="energy of the pendulum subsystem; conserved when v = 0 and tau_R = 0",
        status=Verdict.of(ok42 and free < 1e-9),
        evidence=f"max |E_printed - E| = {e42:.3g} J; max |dE/dt| for v = 0, tau_R = 0: {free:.3g} W",
        max_abs_error=float(e42), dimensionally_consistent=dim))
    # (43)
    e43 = T["43"](c)
    err = np.abs(e43 - E_dot)
    dim43 = _dimension_ok(T["43"], "43", al[:50], {k: v[:50] for k, v in prm.items()}, "si")
    ok43 = err.max() < 1e-9 * np.abs(E_dot).max()
    nz = np.abs(E_dot) > 1e-9 * np.abs(E_dot).max()
    ratio = float(np.median(e43[nz] / E_dot[nz]))
    out.append(AuditEntry(
        id="43", printed=P.PRINTED_TEXT["43"],
        checked="dE/dt along (5) with x'' = v (derived by differentiating (42), tau_R = 0)",
        status=Verdict.of(ok43),
        evidence=f"max |printed - derived| = {err.max():.3g} W; median printed/derived = "
                 f"{ratio:.4g} (g = {np.median(prm['g']):.4g} m/s^2)"
                 + ("; dimensionally inconsistent" if dim43 is False else ""),
        max_abs_error=float(err.max()), dimensionally_consistent=dim43,
        corrected=f"dE/dt = {_pretty_sym(model_formulas()['E_dot'])}" if not ok43 else ""))
    # (44): sign of E_tilde * dE/dt under the printed law (with the derived dE/dt)
    v44 = T["44"](c)
    Edot44 = dEdv * v44
    prod = E_tilde * Edot44
    j = int(np.argmax(prod))
    ok44 = prod.max() <= 0
    out.append(AuditEntry(
        id="44", printed=P.PRINTED_TEXT["44"],
        checked="does the printed law make the energy error non-increasing: E_tilde dE/dt <= 0?",
        status=Verdict.of(ok44),
        evidence=(f"counterexample alpha = {al[j]:.4g} rad, alpha_dot = {st['alpha_dot'][j]:.4g} "
                  f"rad/s: E_tilde = {E_tilde[j]:.4g} J, E_tilde dE/dt = {prod[j]:.4g} > 0. With the "
                  "square, v has the sign of -E_tilde whatever the sign of cos(alpha) alpha_dot, so "
                  f"E_tilde dE/dt ~ -(cos(alpha) alpha_dot)^3 changes sign ({int(np.sum(prod > 0))} of "
                  f"{n} random states increase |E_tilde|)") if not ok44 else "E_tilde dE/dt <= 0 at all samples",
        max_abs_error=None,
        corrected=f"v = {_pretty_sym(model_formulas()['v'])}, saturated at v_max (the workbench's "
                  "law: v = -k_E (E_tilde/E_up) (dE_dot/dv)/m, so E_tilde dE/dt <= 0)"
                  if not ok44 else ""))
    # (45)
    u = T["45"](c)
    Xdot = np.array(rhs()(X, u.reshape(1, -1), tau, Pm))
    e45 = np.abs(Xdot[3] - st["v"]).max()
    ok45 = e45 < 1e-9 * np.abs(st["v"]).max()
    dim45 = _dimension_ok(T["45"], "45", al[:50], {k: v[:50] for k, v in prm.items()}, "si")
    out.append(AuditEntry(
        id="45", printed=P.PRINTED_TEXT["45"], checked="u = T1 v + x_dot makes x'' = v in (3)",
        status=Verdict.of(ok45),
        evidence=f"max |x'' - v| = {e45:.3g} m/s^2", max_abs_error=float(e45),
        dimensionally_consistent=dim45))
    return out


__all__ = ["AuditEntry", "AuditResult", "audit"]
