"""Pointwise verification of the derived design with python-control.

At every angle of a grid over |alpha| < pi/2 the frozen-alpha LTI systems are built
with python-control from the derived matrices and checked:

* ``controller_poles``: the poles of A - b k^T equal s_R. A fourfold eigenvalue with
  a single Jordan block is ill-conditioned: a backward-stable eigensolver moves it by
  about (eps ||A_R||)^(1/4) even for an exact matrix. So the check compares the
  characteristic-polynomial coefficients (well-conditioned) with those of (s - s_R)^4,
  and reports the eigenvalue deviation beside its expected round-off floor.
* ``controllability``: rank and 2-norm condition number of Q_S (11) from
  ``ct.ctrb``; det Q_S against the derived g^2 si^2 cos^2/(T1^4 a^4) and against the
  paper's (12) condition cos(alpha) sin(alpha) != 0.
* ``observer_poles`` and ``observability``: the same for A_O - H_O C and s_O, and the
  rank of ``ct.obsv(A_O, C)``.
* ``feedforward``: a_i = b_Vi for i = 0..3 (22)-(23) with the numerator of
  G_b(s) (k_V0 + k_V1 s + k_V2 s^2 + k_V3 s^3) and the denominator N(s) from
  ``ct.ss2tf``.
* ``compensation``: (34), the s^0 and s^1 coefficients of the numerator of
  G_b(s)(k_S0 + k_S1 s) + G_e(s) vanish (and the s^2 one in general does not).

Each check reports its worst value and where, and the angles where it degrades, with
the factor that vanishes there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from workbench.design import ALPHA_LIMIT, GainSet, evaluate, gains
from workbench.errors import OptionError
from workbench.model.params import Parameters
from workbench.model.symbolic import observer_measurement_matrix, quasi_linear
from workbench.status import Verdict
from workbench.protocol import ResultProtocol
from workbench.files import field_values, format_table

EPS = np.finfo(float).eps


def default_grid(n: int = 2001, end_offsets: tuple[float, ...] = (1e-3, 1e-4, 1e-5, 1e-6)) -> np.ndarray:
    """Verification grid over the open interval |alpha| < pi/2.

    Parameters
    ----------
    n : int
        Number of equally spaced points on [-(pi/2 - 1e-3), pi/2 - 1e-3] (odd n
        contains alpha = 0).
    end_offsets : tuple of float
        Extra points pi/2 - d and -(pi/2 - d) for each d, within 1e-3 of the ends.

    Returns
    -------
    numpy.ndarray, shape (M,)
        Sorted unique angles [rad], always containing 0.
    """
    if not isinstance(n, (int, np.integer)) or n < 3:
        raise OptionError(f"grid size n = {n!r} must be an integer >= 3")
    if any(not (0 < d <= 1e-3) for d in end_offsets):
        raise OptionError(f"end offsets {end_offsets!r} must lie in (0, 1e-3]")
    h = ALPHA_LIMIT - 1e-3
    pts = [np.linspace(-h, h, n), [0.0]]
    for d in end_offsets:
        pts.append([ALPHA_LIMIT - d, -(ALPHA_LIMIT - d)])
    return np.unique(np.concatenate([np.asarray(p, dtype=float) for p in pts]))


def _binom_coeffs(root: float, n: int) -> np.ndarray:
    """Descending coefficients of (s - root)^n."""
    return np.poly(np.full(n, root))


def _rel_coeff_error(have: np.ndarray, want: np.ndarray) -> float:
    # Scale by the magnitude of the terms each coefficient is made of, so that a
    # coefficient which is zero in exact arithmetic is judged relative to its terms.
    scale = np.maximum(np.abs(want), np.abs(want).max() * EPS)
    return float(np.max(np.abs(have - want) / np.maximum(scale, np.abs(have))))


def _taylor_ratio(num_asc: np.ndarray, den_asc: np.ndarray, n: int) -> np.ndarray:
    """First ``n`` Taylor coefficients at s = 0 of num(s)/den(s) (ascending inputs)."""
    num = np.concatenate([num_asc, np.zeros(n)])[:n]
    den = np.concatenate([den_asc, np.zeros(n)])[:n]
    out = np.zeros(n)
    for k in range(n):
        out[k] = (num[k] - np.dot(out[:k], den[k:0:-1])) / den[0]
    return out


@dataclass
class CheckSummary(ResultProtocol):
    """One verification check over the grid.

    Attributes
    ----------
    name : str
    what : str
        What was checked.
    status : Verdict
        ``HOLDS`` (within tolerance everywhere), ``DEGRADES`` (fails near the
        ends only, where the cause is stated) or ``FAILS``.
    worst : float
        Worst value of the check's measure; ``worst_alpha`` where [rad].
    tolerance : float
    degraded_from : float or None
        Smallest |alpha| at which the measure exceeds the tolerance.
    why : str
        Explanation of the degradation (which factor vanishes).
    """

    name: str
    what: str
    status: Verdict
    worst: float
    worst_alpha: float
    tolerance: float
    degraded_from: float | None
    why: str
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The fields by name."""
        return dict(field_values(self))


@dataclass
class VerifyResult(ResultProtocol):
    """Arrays over the grid plus one :class:`CheckSummary` per check.

    Attributes
    ----------
    alpha : numpy.ndarray, shape (M,)
    controller_coeff_error, controller_eig_deviation, controller_eig_floor :
        Relative errors of the characteristic coefficients, max |lambda - s_R| / |s_R|
        and its expected round-off floor (eps ||A_R||)^(1/4) / |s_R|, shape (M,).
    ctrb_rank, ctrb_cond, det_Q_S, det_Q_S_derived : shape (M,)
    observer_coeff_error, observer_eig_deviation, observer_eig_floor, obsv_rank, obsv_cond :
        The same for the observer, shape (M,).
    feedforward_error, compensation_error, compensation_s2 : shape (M,)
    checks : list of CheckSummary
    params : Parameters
    """

    alpha: np.ndarray
    controller_coeff_error: np.ndarray
    controller_eig_deviation: np.ndarray
    controller_eig_floor: np.ndarray
    ctrb_rank: np.ndarray
    ctrb_cond: np.ndarray
    det_Q_S: np.ndarray
    det_Q_S_derived: np.ndarray
    observer_coeff_error: np.ndarray
    observer_eig_deviation: np.ndarray
    observer_eig_floor: np.ndarray
    obsv_rank: np.ndarray
    obsv_cond: np.ndarray
    feedforward_error: np.ndarray
    compensation_error: np.ndarray
    compensation_s2: np.ndarray
    checks: list[CheckSummary]
    params: Parameters

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (check table plus the grid arrays)."""
        arrays = {k: getattr(self, k).tolist() for k in (
            "alpha", "controller_coeff_error", "controller_eig_deviation", "controller_eig_floor",
            "ctrb_cond", "det_Q_S", "observer_coeff_error", "observer_eig_deviation",
            "obsv_cond", "feedforward_error", "compensation_error")}
        return {"checks": [c.__dict__ for c in self.checks], "grid_points": int(self.alpha.size),
                "arrays": arrays, "params": self.params.to_mapping()}

    def text(self) -> str:
        """What ``workbench verify`` prints: one row per check, then each check's
        explanation and extra numbers."""
        rows = []
        for c in self.checks:
            deg = "" if c.degraded_from is None else f"|alpha| >= {c.degraded_from:.6f}"
            rows.append({"check": c.name, "status": c.status, "worst": f"{c.worst:.3g}",
                         "at alpha": f"{c.worst_alpha:+.6f}", "tol": f"{c.tolerance:g}",
                         "exceeds tol at": deg, "what": c.what})
        d = self.params.design
        lines = [f"Pointwise verification on {self.alpha.size} angles in |alpha| < pi/2 "
                 f"(s_R = {d['s_R']}, s_O = {d['s_O']})",
                 format_table(rows, ["check", "status", "worst", "at alpha", "tol",
                                     "exceeds tol at", "what"], {"what": 60})]
        for c in self.checks:
            if c.why:
                lines.append(f"\n{c.name}: {c.why}.")
            for k, v in c.extra.items():
                lines.append(f"  {c.name}.{k} = {v:.6g}" if isinstance(v, float)
                             else f"  {c.name}.{k} = {v}")
        return "\n".join(lines)

    def plot(self, ax: Any = None) -> Any:
        """The closed-loop pole deviation over the angle
        (:func:`workbench.verify.plots.plot_pole_deviation`; every figure:
        :func:`~workbench.verify.plots.plot_verification`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.verify.plots import plot_pole_deviation

        return plot_pole_deviation(self, ax=ax)


def _summary(name, what, alpha, measure, tol, why, extra=None) -> CheckSummary:
    measure = np.asarray(measure, dtype=float)
    bad = ~(measure <= tol)  # NaN counts as bad
    i = int(np.nanargmax(np.where(np.isfinite(measure), measure, np.inf)))
    if not bad.any():
        status, start = Verdict.HOLDS, None
    else:
        start = float(np.min(np.abs(alpha[bad])))
        # exceeding the tolerance only close to the ends, where cos(alpha) -> 0
        status = Verdict.DEGRADES if start > 1.0 else Verdict.FAILS
    return CheckSummary(name=name, what=what, status=status, worst=float(measure[i]),
                        worst_alpha=float(alpha[i]), tolerance=tol, degraded_from=start,
                        why=why if bad.any() else "", extra=extra or {})


_COS_WHY = ("cos(alpha) -> 0 near |alpha| = pi/2: the input vector b = [0, cos/(a T1), 0, "
            "1/T1] loses its pendulum component, det Q_S ~ cos^2 -> 0 and k_R1, k_R2, "
            "k_S grow like 1/cos(alpha), so round-off is amplified")


@dataclass(frozen=True)
class _Design:
    """What every check reads: the grid, the derived matrices and gains on it."""

    prm: Parameters
    alpha: np.ndarray
    G: GainSet
    A_R: np.ndarray
    A_O: np.ndarray
    A_Ocl: np.ndarray
    C_O: np.ndarray
    s_R: float
    s_O: float
    want_R: np.ndarray
    want_O: np.ndarray
    det_derived: np.ndarray


def _design(prm: Parameters, al: np.ndarray) -> _Design:
    return _Design(prm=prm, alpha=al, G=gains(al, prm), A_R=evaluate("A_R", al, prm),
                   A_O=evaluate("A_O", al, prm), A_Ocl=evaluate("A_Ocl", al, prm),
                   C_O=observer_measurement_matrix(), s_R=prm.design["s_R"],
                   s_O=prm.design["s_O"], want_R=_binom_coeffs(prm.design["s_R"], 4),
                   want_O=_binom_coeffs(prm.design["s_O"], 5),
                   det_derived=evaluate("det_Q_S", al, prm)[:, 0, 0])


def _controller_point(d: _Design, j: int, b: np.ndarray, c: np.ndarray,
                      out: dict[str, np.ndarray]) -> ct.TransferFunction:
    """Poles and characteristic coefficients of A - b k^T at grid point j; its ss2tf."""
    sys_R = ct.ss(d.A_R[j], b, c.T, 0)
    poles = sys_R.poles()
    out["c_eig"][j] = np.max(np.abs(poles - d.s_R)) / abs(d.s_R)
    out["c_floor"][j] = (EPS * np.linalg.norm(d.A_R[j], 2)) ** 0.25 / abs(d.s_R)
    tf_b = ct.ss2tf(sys_R)
    den = np.atleast_1d(np.squeeze(tf_b.den[0][0]))
    den = den / den[0]
    out["c_coef"][j] = _rel_coeff_error(den, d.want_R)
    return tf_b


def _controllability_point(A: np.ndarray, b: np.ndarray, j: int,
                           out: dict[str, np.ndarray]) -> None:
    """Rank, condition number and determinant of Q_S (11), (12) at grid point j."""
    Q = ct.ctrb(A, b)
    out["ctrb_rank"][j] = np.linalg.matrix_rank(Q)
    out["ctrb_cond"][j] = np.linalg.cond(Q)
    out["det"][j] = np.linalg.det(Q)


def _observer_point(d: _Design, j: int, out: dict[str, np.ndarray]) -> None:
    """Poles and coefficients of A_O - H_O C, and obsv(A_O, C), at grid point j."""
    sys_O = ct.ss(d.A_Ocl[j], np.zeros((5, 1)), d.C_O, np.zeros((2, 1)))
    po = sys_O.poles()
    out["o_eig"][j] = np.max(np.abs(po - d.s_O)) / abs(d.s_O)
    out["o_floor"][j] = (EPS * np.linalg.norm(d.A_Ocl[j], 2)) ** (1 / 3) / abs(d.s_O)
    co = np.poly(d.A_Ocl[j])
    out["o_coef"][j] = _rel_coeff_error(co, d.want_O)
    Ob = ct.obsv(d.A_O[j], d.C_O)
    out["obsv_rank"][j] = np.linalg.matrix_rank(Ob)
    out["obsv_cond"][j] = np.linalg.cond(Ob)


def _feedforward_point(d: _Design, j: int, tf_b: ct.TransferFunction, out: dict[str, np.ndarray]) -> None:
    """(22)-(23) at grid point j: numerator of G_b * K_V(s) vs N(s), i = 0..3."""
    num_b = np.atleast_1d(np.squeeze(tf_b.num[0][0])) / tf_b.den[0][0][0]
    kv = d.G.k_V[j]
    num_ff = np.polymul(num_b, kv[::-1])           # descending
    a_asc, bv_asc = d.want_R[::-1], num_ff[::-1]
    bv_asc = np.concatenate([bv_asc, np.zeros(max(0, 4 - bv_asc.size))])
    scale = np.array([np.abs(np.convolve(np.abs(num_b[::-1]), np.abs(kv)))[i]
                      if i < len(num_b) + 3 else 0 for i in range(4)])
    out["ff"][j] = float(np.max(np.abs(bv_asc[:4] - a_asc[:4]) /
                                np.maximum(np.maximum(np.abs(a_asc[:4]), scale), 1e-300)))


def _compensation_point(d: _Design, j: int, tf_b: ct.TransferFunction, e: np.ndarray, c: np.ndarray,
                        out: dict[str, np.ndarray]) -> None:
    """(34) at grid point j: G_b (k_S0 + k_S1 s) + G_e = 0 up to O(s^2)."""
    G_b = ct.tf(tf_b.num[0][0], tf_b.den[0][0])
    tf_e = ct.ss2tf(ct.ss(d.A_R[j], e, c.T, 0))
    G_e = ct.tf(tf_e.num[0][0], tf_e.den[0][0])
    H = G_b * ct.tf([d.G.k_S[j, 1], d.G.k_S[j, 0]], [1]) + G_e
    nh = np.atleast_1d(np.squeeze(H.num[0][0]))[::-1]     # ascending
    dh = np.atleast_1d(np.squeeze(H.den[0][0]))[::-1]
    # Taylor coefficients of H at s = 0, made dimensionless with the closed-loop
    # time scale 1/|s_R| and divided by |G_e(0)|, the effect being compensated
    taylor = _taylor_ratio(nh, dh, 3)
    ge0 = abs(tf_e.num[0][0][-1] / tf_e.den[0][0][-1])
    out["comp"][j] = max(abs(taylor[0]), abs(taylor[1]) * abs(d.s_R)) / ge0
    out["comp2"][j] = abs(taylor[2]) * d.s_R ** 2 / ge0


def _measure(d: _Design) -> dict[str, np.ndarray]:
    """Every check's measure at every grid point."""
    M = d.alpha.size
    out = {k: np.zeros(M) for k in (
        "c_coef", "c_eig", "c_floor", "ctrb_rank", "ctrb_cond", "det", "o_coef", "o_eig",
        "o_floor", "obsv_rank", "obsv_cond", "ff", "comp", "comp2")}
    ql = quasi_linear()
    p = d.prm.vector()
    for j, a in enumerate(d.alpha):
        A, b, e, c = (np.array(x, dtype=float) for x in ql(a, p))
        tf_b = _controller_point(d, j, b, c, out)
        _controllability_point(A, b, j, out)
        _observer_point(d, j, out)
        _feedforward_point(d, j, tf_b, out)
        _compensation_point(d, j, tf_b, e, c, out)
    return out


def _controller_check(al: np.ndarray, out: dict[str, np.ndarray], tol: float) -> CheckSummary:
    return _summary("controller_poles",
                    "char. polynomial of A - b k^T vs (s - s_R)^4 (python-control ss2tf), relative",
                    al, out["c_coef"], tol, _COS_WHY,
                    {"max_eig_deviation_rel": float(out["c_eig"].max()),
                     "max_eig_deviation_over_floor": float(np.max(out["c_eig"] / out["c_floor"]))})


def _controllability_check(al: np.ndarray, out: dict[str, np.ndarray],
                           det_derived: np.ndarray) -> CheckSummary:
    i0 = int(np.argmin(np.abs(al)))
    cond0 = float(out["ctrb_cond"][i0])
    return _summary("controllability",
                    "rank Q_S = 4 (ct.ctrb); cond(Q_S) relative to its value at alpha = 0, "
                    "tolerance 100", al,
                    np.where(out["ctrb_rank"] == 4, out["ctrb_cond"] / cond0, np.inf), 100.0,
                    _COS_WHY,
                    {"min_rank": int(out["ctrb_rank"].min()), "cond_at_zero": cond0,
                     "max_cond": float(out["ctrb_cond"].max()),
                     "det_Q_S_vs_derived_rel": float(np.max(np.abs(out["det"] - det_derived) /
                                                            np.abs(det_derived))),
                     "det_Q_S_at_zero": float(out["det"][i0]),
                     "paper_12": "(12) as printed, cos(alpha) sin(alpha) != 0, predicts a "
                                 "singular Q_S at alpha = 0; measured det Q_S(0) = "
                                 f"{out['det'][i0]:.6g} != 0: the condition is cos(alpha) "
                                 "si(alpha) != 0"})


def _observer_check(al: np.ndarray, out: dict[str, np.ndarray], tol: float) -> CheckSummary:
    return _summary("observer_poles",
                    "char. polynomial of A_O - H_O C vs (s - s_O)^5, relative", al,
                    out["o_coef"], tol, _COS_WHY,
                    {"max_eig_deviation_rel": float(out["o_eig"].max())})


def _observability_check(al: np.ndarray, out: dict[str, np.ndarray]) -> CheckSummary:
    return _summary("observability", "rank obsv(A_O, C) = 5 (ct.obsv)", al,
                    np.where(out["obsv_rank"] == 5, 0.0, np.inf), 0.5, "",
                    {"max_cond": float(out["obsv_cond"].max())})


def _feedforward_check(al: np.ndarray, out: dict[str, np.ndarray], tol: float) -> CheckSummary:
    return _summary("feedforward", "a_i = b_Vi, i = 0..3 of (22)-(23), relative", al,
                    out["ff"], tol, _COS_WHY)


def _compensation_check(al: np.ndarray, out: dict[str, np.ndarray], tol: float) -> CheckSummary:
    return _summary("compensation",
                    "(34) G_b (k_S0 + k_S1 s) + G_e = O(s^2): |H(0)|, |H'(0)| relative to |G_e(0)|",
                    al, out["comp"], tol, _COS_WHY,
                    {"min_s2_term_rel": float(out["comp2"].min())})


def verify(params: Parameters | None = None, alpha: np.ndarray | None = None,
           tol: float = 1e-6) -> VerifyResult:
    """Run every pointwise check.

    Parameters
    ----------
    params : Parameters, optional
        Default set when omitted.
    alpha : array_like, shape (M,), optional
        Grid [rad] inside |alpha| < pi/2; :func:`default_grid` when omitted.
    tol : float
        Relative tolerance of the coefficient checks.

    Returns
    -------
    VerifyResult
    """
    prm = Parameters.default() if params is None else params
    al = default_grid() if alpha is None else np.asarray(alpha, dtype=float)
    d = _design(prm, al)
    out = _measure(d)
    checks = [_controller_check(al, out, tol), _controllability_check(al, out, d.det_derived),
              _observer_check(al, out, tol), _observability_check(al, out),
              _feedforward_check(al, out, tol), _compensation_check(al, out, tol)]
    return VerifyResult(
        alpha=al, controller_coeff_error=out["c_coef"], controller_eig_deviation=out["c_eig"],
        controller_eig_floor=out["c_floor"], ctrb_rank=out["ctrb_rank"],
        ctrb_cond=out["ctrb_cond"], det_Q_S=out["det"], det_Q_S_derived=d.det_derived,
        observer_coeff_error=out["o_coef"], observer_eig_deviation=out["o_eig"],
        observer_eig_floor=out["o_floor"], obsv_rank=out["obsv_rank"],
        obsv_cond=out["obsv_cond"], feedforward_error=out["ff"],
        compensation_error=out["comp"], compensation_s2=out["comp2"], checks=checks, params=prm)


__all__ = ["CheckSummary", "VerifyResult", "default_grid", "verify"]


