"""Independent, solver-free checks of stability certificates.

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
Lyapunov function exists at given sample angles.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from workbench.certify.family import (
    SYSTEMS, TOL_REL, AffineFamily, box_corners, chord_error_bounds, scale_matrices, system_family,
    theta_box,
)
from workbench.certify.text import (
    METHOD_TEXT, SYMMETRY_TEXT, certified_statement, design_rate, stability_words,
)
from workbench.errors import WorkbenchError
from workbench.model.params import Parameters
from workbench.status import CertificateStatus, LimitedBy

#: Value of the ``"format"`` key of a certificate file.
CERTIFICATE_FORMAT = "workbench-stability-certificate/1"
#: Keys every certificate file must have.
REQUIRED_KEYS = ("format", "system", "matrix", "alpha_max", "P", "gamma", "params", "method",
                 "margin", "solver", "status", "checks", "timestamp", "workbench_version",
                 "digest", "params_digest", "statement")
CHECKABLE_METHODS = ("polytope", "grid-chord")


@dataclass
class LyapunovCheck:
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
class NonexistenceCheck:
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


# ----------------------------------------------------------------- certificate files
def canonical_digest(cert: Mapping[str, Any]) -> str:
    """SHA-256 of the certificate's canonical JSON without its ``"digest"`` key.

    The digest detects edits after writing; it is integrity, not security. The
    mathematical check does not depend on it.

    Parameters
    ----------
    cert : mapping
        The certificate (a file's JSON object).

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    body = {k: v for k, v in cert.items() if k != "digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


#: Keys of a certificate file: all are required, any other key is rejected (it could claim
#: what is not checked).
KNOWN_KEYS = REQUIRED_KEYS + ("states", "alpha_max_deg", "margin_units", "decay_rate", "cond_P",
                              "statement", "limit", "params_digest")
#: Keys of ``method``, ``limit`` and ``solver`` that may appear.
METHOD_KEYS = ("name", "description", "cells", "grid", "scaling", "monomials", "tolerance_rel",
               "symmetry")
LIMIT_KEYS = ("limited_by", "bisection_bracket", "tolerance", "kappa", "alpha_nonexistence",
              "alpha_nonexistence_proof", "gamma_nonexistence", "gamma_nonexistence_proof",
              "frozen_alpha_bound")
#: The values of ``limit.limited_by``.
LIMITED_BY = tuple(v.value for v in LimitedBy)
#: Solver statuses under which a certified P may have been returned.
SOLVER_OK = ("optimal", "optimal_inaccurate")
#: What VALID does not vouch for: a record of how the certificate was found. The checker
#: type-checks these fields and prints them as unverified.
NOT_VOUCHED = (
    "solver (name, interface, status, t_normalised, kappa, solves, problem: the search that "
    "found P; the check does not use a solver)",
    "limit.bisection_bracket, limit.tolerance (records of the search), and that "
    "limited_by 'lmi' or 'kappa' means a larger result fails (only a dual certificate "
    "proves that); limited_by and kappa are bound to the verified P and range (kappa >= "
    "cond(D P D), 'kappa' only when that bound is active, 'domain' only within "
    "DOMAIN_SLACK of pi/2 and without a dual limit below it)",
    "the detail texts of 'checks' (the checker's own details are printed instead)",
    "timestamp, workbench_version",
)


def _rel_close(a: Any, b: float, rtol: float) -> bool:
    return _is_number(a) and abs(float(a) - b) <= rtol * max(abs(b), 1e-300)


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


@dataclass
class CheckResult:
    """Result of :func:`check_certificate`.

    Attributes
    ----------
    ok : bool
    reasons : list of str
        Why the certificate is rejected (empty when ``ok``).
    certificate : dict or None
        The parsed file.
    lyapunov : LyapunovCheck or None
        The mathematical check, when the file was well-formed enough to run it.
    verified : list of str
        Every field that was re-derived and compared, with how (what VALID vouches for).
    not_vouched : list of str
        Fields VALID does not vouch for (records of the search).
    params_digest : str or None
        SHA-256 of the parameter set the certificate was proven for (recomputed).
    plant : dict or None
        The plant and design values of that set.
    """

    ok: bool
    reasons: list[str]
    certificate: dict[str, Any] | None = None
    lyapunov: LyapunovCheck | None = None
    verified: list[str] = field(default_factory=list)
    not_vouched: list[str] = field(default_factory=list)
    params_digest: str | None = None
    plant: dict[str, float] | None = None

    def summary(self) -> str:
        """One paragraph for the terminal."""
        if self.ok:
            c = self.certificate or {}
            words = stability_words(c.get("system"), c.get("decay_rate"),
                                    design_rate(c.get("system"), self.plant))
            return (f"VALID: V = x^T P x proves that the {c.get('system')} is {words}, "
                    f"for every variation of alpha in |alpha| <= {c.get('alpha_max'):.6g} rad "
                    f"(gamma = {c.get('gamma'):.6g}, margin {c.get('margin'):.3g}; verified "
                    f"margin {self.lyapunov.margin:.3g}); method {c.get('method', {}).get('name')}, "
                    f"checked without an SDP solver.")
        return "REJECTED:\n" + "\n".join(f"  - {r}" for r in self.reasons)

    def report(self) -> str:
        """The summary, the parameter set, and what was verified and what not."""
        lines = [self.summary()]
        if self.params_digest:
            lines.append(f"Parameter set: sha256 {self.params_digest}")
            if self.plant:
                lines.append("  " + ", ".join(f"{k} = {v:g}" for k, v in self.plant.items()))
        if self.verified:
            lines.append("Verified (re-derived and compared):")
            lines += [f"  - {v}" for v in self.verified]
        if self.ok and self.not_vouched:
            lines.append("Not vouched for by VALID (record of the search, type-checked only):")
            lines += [f"  - {v}" for v in self.not_vouched]
        return "\n".join(lines)


#: Largest certificate file read [bytes]: certify writes a few hundred kB at most (8192
#: cells and a dual proof on as many angles).
MAX_CERTIFICATE_BYTES = 16 * 2 ** 20
#: Most cells of a certificate's grid (certify writes at most 2 x 4096): the check costs
#: about 1 kB and a few eigenvalue problems per cell.
MAX_CHECK_CELLS = 65_536
#: Most digits of an integer in a certificate file: its integers are counts (cells, solves);
#: a longer one overflows when converted to a float.
MAX_INT_DIGITS = 15
#: How close to the design domain's end pi/2 a range must reach for ``limited_by =
#: "domain"`` [rad] (ten times the default bisection tolerance).
DOMAIN_SLACK = 1e-2
#: For ``limited_by = "kappa"``, cond(D P D) must reach kappa / this factor: the bound is
#: active at the certified P (the search stopped at it). A P found at the edge of the LMI
#: has cond(D P D) within 0.1 % of kappa.
KAPPA_ACTIVE = 2.0


class _Refused(ValueError):
    """A JSON text whose words the checker refuses while parsing it."""


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    for k, v in pairs:
        if k in seen:
            raise _Refused(f"the key {k!r} appears twice in one object (a reader keeps only "
                           f"one of them, so the file's text would say what is not checked)")
        seen[k] = v
    return seen


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _Refused(f"the integer {text[:20]}{'...' if len(text) > 20 else ''} has "
                       f"{len(text.lstrip('-'))} digits, more than the {MAX_INT_DIGITS} a "
                       f"certificate's counts have")
    return int(text)


def _parse_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise _Refused(f"the number {text[:30]} is out of the floating-point range")
    return v


def _parse_constant(text: str):
    raise _Refused(f"{text} is not a number JSON allows (NaN and infinities are refused)")


def parse_certificate_text(text: str) -> Any:
    """Parse a certificate's JSON strictly: a key twice in one object, ``NaN`` or
    ``Infinity``, a number outside the floating-point range or an integer of more than
    :data:`MAX_INT_DIGITS` digits is refused (Python's reader would keep the last of two
    keys, and the file would show a value that was never checked).

    Parameters
    ----------
    text : str

    Returns
    -------
    object
        The parsed JSON.

    Raises
    ------
    ValueError
        Invalid or refused JSON (:class:`json.JSONDecodeError` or the refusal).
    """
    return json.loads(text, object_pairs_hook=_pairs, parse_int=_parse_int,
                      parse_float=_parse_float, parse_constant=_parse_constant)


def _is_number(v: Any) -> bool:
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:          # an integer beyond the floating-point range
        return False


def _load(source) -> tuple[dict | None, list[str]]:
    if isinstance(source, Mapping):
        return dict(source), []
    if isinstance(source, (str, os.PathLike)):
        p = Path(source)
        if p.is_dir():
            return None, [f"certificate file {str(p)!r} is a directory"]
        if not p.is_file():
            return None, [f"certificate file {str(p)!r} does not exist"]
        try:
            size = p.stat().st_size
            if size > MAX_CERTIFICATE_BYTES:
                return None, [f"{str(p)!r} has {size} bytes, more than the "
                              f"{MAX_CERTIFICATE_BYTES} a certificate file may have"]
            data = parse_certificate_text(p.read_text(encoding="utf-8"))
        except _Refused as exc:
            return None, [f"{str(p)!r} is refused: {exc}"]
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            return None, [f"{str(p)!r} is not valid JSON: {exc}"]
        except OSError as exc:
            return None, [f"cannot read {str(p)!r}: {exc.strerror or exc}"]
        if not isinstance(data, dict):
            return None, [f"{str(p)!r} must hold a JSON object, got {type(data).__name__}"]
        return data, []
    return None, [f"expected a file path or a mapping, got {type(source).__name__}"]


def _check_dual(fam: AffineFamily, proof: Any, name: str, a_top: float, gamma_min: float,
                reasons: list[str]) -> bool:
    """Verify a stored dual certificate: samples in [0, a_top], its gamma >= gamma_min."""
    if not isinstance(proof, Mapping) or set(proof) != {"alpha", "Z", "gamma", "scaling"}:
        reasons.append(f"limit.{name} needs the dual certificate limit.{name}_proof "
                       f"(alpha, Z, gamma, scaling); none is stored, so the claim is unproven")
        return False
    try:
        al = np.asarray(proof["alpha"], dtype=float)
        Z = np.asarray(proof["Z"], dtype=float)
        sc = np.asarray(proof["scaling"], dtype=float)
        g = proof["gamma"]
    except (TypeError, ValueError):
        reasons.append(f"limit.{name}_proof holds non-numeric data")
        return False
    if al.size > MAX_CHECK_CELLS + 1:
        reasons.append(f"limit.{name}_proof has {al.size} angles, more than the "
                       f"{MAX_CHECK_CELLS + 1} the checker takes")
        return False
    m_, _ = np.frexp(sc) if sc.shape == (fam.n,) else (None, None)
    if not (al.ndim == 1 and al.size >= 1 and np.all(np.isfinite(al)) and _is_number(g)
            and sc.shape == (fam.n,) and np.all(sc > 0) and np.all(m_ == 0.5)):
        reasons.append(f"limit.{name}_proof is malformed (alpha a list of angles, gamma a "
                       f"number, scaling {fam.n} powers of two)")
        return False
    if not (np.all(al >= 0) and np.all(al <= a_top) and g >= gamma_min):
        reasons.append(f"limit.{name}_proof is for angles in [{al.min():.6g}, {al.max():.6g}] rad "
                       f"and gamma {g!r}; the claim needs angles in [0, {a_top!r}] and gamma >= "
                       f"{gamma_min!r}")
        return False
    res = verify_nonexistence(fam, al, Z, float(g), sc)
    if not res.ok:
        reasons.append(f"limit.{name}: the dual certificate does not verify: "
                       + "; ".join(res.reasons))
    return res.ok


def check_certificate(source: str | os.PathLike | Mapping[str, Any],
                      params: Parameters | None = None) -> CheckResult:
    """Check a certificate file (or its parsed dict) independently, without an SDP solver.

    Every field is either re-derived and compared (listed in ``verified``) or excluded
    from what VALID vouches for (``not_vouched``: records of the search); unknown keys
    are rejected.

    Parameters
    ----------
    source : str, os.PathLike or mapping
        Path of a JSON certificate written by :func:`workbench.certify.certify`
        (``workbench certify``), or the parsed mapping.
    params : Parameters, optional
        The rig the certificate must be for: rejected when its parameter set differs.

    Returns
    -------
    CheckResult
        ``ok`` is true only when the file is well formed, unmodified (digest), its
        parameter set is valid, and P > 0 and the Lyapunov inequality hold over the
        stated range by the stated method, rebuilt from the parameters in the file, and
        every descriptive field agrees with what was proven.
    """
    # edited files may hold numbers whose products overflow: the checks then see inf/nan
    # and fail, which is the answer; the floating-point warnings would only be noise
    with np.errstate(all="ignore"):
        return _check_certificate(source, params)


def _check_certificate(source, params=None) -> CheckResult:
    cert, reasons = _load(source)
    if cert is None:
        return CheckResult(False, reasons)
    verified: list[str] = []
    fatal: list[str] = []
    missing = [k for k in KNOWN_KEYS if k not in cert]
    if missing:
        fatal.append(f"missing key(s) {missing}")
    unknown = sorted(str(k) for k in cert if k not in KNOWN_KEYS)
    if unknown:
        reasons.append(f"unknown key(s) {unknown}: a certificate holds only "
                       f"{sorted(KNOWN_KEYS)}")
    if cert.get("format", CERTIFICATE_FORMAT) != CERTIFICATE_FORMAT:
        reasons.append(f"format {cert.get('format')!r} is not {CERTIFICATE_FORMAT!r}")
    system = cert.get("system")
    if not isinstance(system, str) or system not in SYSTEMS:
        fatal.append(f"system {system!r} must be one of {list(SYSTEMS)}")
        system = None
    else:
        if "matrix" in cert and cert["matrix"] != SYSTEMS[system][0]:
            reasons.append(f"matrix {cert['matrix']!r} does not belong to the {system} "
                           f"(expected {SYSTEMS[system][0]!r})")
        if "states" in cert and cert["states"] != list(SYSTEMS[system][1]):
            reasons.append(f"states {cert['states']!r} are not the {system}'s "
                           f"{list(SYSTEMS[system][1])}")
    a_max = cert.get("alpha_max")
    if not _is_number(a_max):
        fatal.append(f"alpha_max must be a finite number, got {a_max!r}")
    elif not 0 < a_max < math.pi / 2:
        fatal.append(f"alpha_max = {a_max!r} rad must lie in (0, pi/2)")
    elif "alpha_max_deg" in cert and not _rel_close(cert["alpha_max_deg"], math.degrees(a_max), 1e-12):
        reasons.append(f"alpha_max_deg = {cert['alpha_max_deg']!r} is not degrees(alpha_max) = "
                       f"{math.degrees(a_max)!r}")
    gamma = cert.get("gamma")
    if not _is_number(gamma) or gamma < 0:
        fatal.append(f"gamma must be a finite number >= 0, got {gamma!r}")
    P = cert.get("P")
    n = len(SYSTEMS[system][1]) if system else None
    if not (isinstance(P, list) and all(isinstance(r, list) for r in P)
            and all(_is_number(v) for r in P for v in r)):
        fatal.append("P must be a nested list of finite numbers")
    elif n is not None and (len(P) != n or any(len(r) != n for r in P)):
        fatal.append(f"P must be {n}x{n} for the {system}, got {len(P)} rows")
    margin = cert.get("margin")
    if "margin" in cert and not _is_number(margin):
        fatal.append(f"margin must be a finite number [1/s], got {margin!r}")
    if "margin_units" in cert and cert["margin_units"] != "1/s":
        reasons.append(f"margin_units {cert['margin_units']!r} is not '1/s'")
    method = cert.get("method")
    if not isinstance(method, dict):
        fatal.append(f"method must be an object with name, grid and scaling, got {method!r}")
        method = {}
    else:
        bad_keys = sorted(str(k) for k in method if k not in METHOD_KEYS)
        if bad_keys:
            reasons.append(f"unknown key(s) in method: {bad_keys}")
        lacking = [k for k in METHOD_KEYS if k not in method]
        if lacking:
            reasons.append(f"method lacks key(s) {lacking}")
        if method.get("name") not in CHECKABLE_METHODS:
            fatal.append(f"method name {method.get('name')!r} must be one of "
                         f"{list(CHECKABLE_METHODS)}")
        for key in ("grid", "scaling"):
            v = method.get(key)
            if not (isinstance(v, list) and v and all(_is_number(x) for x in v)):
                fatal.append(f"method.{key} must be a non-empty list of numbers, got "
                             f"{str(v)[:80]}")
            elif key == "grid" and len(v) > MAX_CHECK_CELLS + 1:
                fatal.append(f"method.grid has {len(v) - 1} cells, more than the "
                             f"{MAX_CHECK_CELLS} the checker takes (certify writes at most "
                             f"8192)")
    if cert.get("status") != CertificateStatus.CERTIFIED:
        reasons.append(f"status is {cert.get('status')!r}, not {CertificateStatus.CERTIFIED.value!r}")
    solver = cert.get("solver")
    if not isinstance(solver, dict) or not isinstance(solver.get("status"), str):
        reasons.append(f"solver must be an object with a status, got {solver!r}")
    elif solver["status"] not in SOLVER_OK:
        reasons.append(f"solver.status {solver['status']!r} contradicts a certificate: a P is "
                       f"only returned with status {list(SOLVER_OK)}")
    for key in ("timestamp", "workbench_version"):
        if key in cert and not isinstance(cert[key], str):
            reasons.append(f"{key} must be a string, got {cert[key]!r}")
    if "digest" in cert:
        try:
            if cert.get("digest") != canonical_digest(cert):
                reasons.append("digest mismatch: the file was changed after it was written")
            else:
                verified.append("digest: SHA-256 of the canonical JSON (integrity only: anyone "
                                "can recompute it, so every field is checked below)")
        except (TypeError, ValueError) as exc:
            fatal.append(f"the certificate is not plain JSON (NaN, inf or objects): {exc}")
    prm = None
    if isinstance(cert.get("params"), Mapping):
        try:
            prm = Parameters.from_mapping(cert["params"], origin="certificate")
        except (WorkbenchError, ValueError, TypeError) as exc:
            fatal.append(f"params: {exc}")
    elif "params" in cert:
        fatal.append(f"params must be an object in the TOML layout, got {type(cert['params']).__name__}")
    pdig = plant = None
    if prm is not None:
        pdig = prm.digest(uncertainty=False)
        plant = {**{k: float(v) for k, v in prm.plant.items()},
                 "s_R": float(prm.design["s_R"]), "s_O": float(prm.design["s_O"])}
        if cert["params"] != prm.to_mapping():
            reasons.append("params must list every value of the set (the layout certify "
                           "writes); values left to the defaults are not allowed")
        elif cert.get("params_digest") != pdig:
            reasons.append(f"params_digest {cert.get('params_digest')!r} is not the digest of "
                           f"the parameter set in the file ({pdig})")
        else:
            verified.append(f"params_digest: the SHA-256 of the parameter set in the file")
        if params is not None:
            want = params.digest(uncertainty=False)
            if want != pdig:
                diff = [f"{sec}.{k}: certificate {getattr(prm, sec).get(k)!r}, given "
                        f"{getattr(params, sec).get(k)!r}"
                        for sec in ("plant", "design", "sim")
                        for k in getattr(params, sec) if getattr(prm, sec).get(k) != getattr(params, sec)[k]]
                if prm.effects != params.effects:
                    diff.append(f"effects: certificate {sorted(prm.effects)}, given "
                                f"{sorted(params.effects)}")
                reasons.append(f"the certificate is for parameter set sha256 {pdig[:16]}, not "
                               f"for the given {params.path or 'set'} (sha256 {want[:16]}): "
                               + ("; ".join(diff[:6]) or "values differ"))
            else:
                verified.append(f"the parameter set is the given {params.path or 'set'}"
                                + (" (its [uncertainty] table, which describes truth plants "
                                   "and leaves A(alpha) unchanged, is outside the certificate)"
                                   if params.uncertainty else ""))
    reasons[:0] = fatal
    lyap = None
    if not fatal and prm is not None:
        try:
            fam = system_family(system, prm)
        except WorkbenchError as exc:
            return CheckResult(False, reasons + [f"cannot rebuild A(alpha): {exc}"], cert,
                               params_digest=pdig, plant=plant)
        Pa = np.array(P, dtype=float)
        lyap = verify_lyapunov(fam, Pa, float(a_max), float(gamma),
                               method["name"], method["grid"], method["scaling"])
        reasons.extend(lyap.reasons)
        if lyap.ok:
            verified.append(f"P > 0 and A^T P + P A + 2 gamma P < 0 on |alpha| <= {a_max!r} rad "
                            f"by the {method['name']} method on {len(method['grid']) - 1} cells, "
                            f"A(alpha) rebuilt from the parameters (gamma = {gamma!r} 1/s, "
                            f"verified margin {lyap.margin:.6g} 1/s)")
        _check_fields(cert, fam, Pa, float(a_max), float(gamma), method, lyap, reasons, verified,
                      rate_of_design=design_rate(system, prm.design))
    return CheckResult(not reasons, reasons, cert, lyap, verified,
                       list(NOT_VOUCHED), pdig, plant)


def _check_limit_words(cert, limit, Pa, a_max, method, lyap, reasons, verified) -> None:
    """Bind ``limit.limited_by`` and ``limit.kappa``, which the statement puts in words, to
    what the checker verifies: cond(D P D) <= kappa (the search's bound, within 1 %);
    ``"kappa"`` only when the bound is active at P (cond(D P D) >= kappa /
    :data:`KAPPA_ACTIVE`); ``"domain"`` only when the range reaches pi/2 within
    :data:`DOMAIN_SLACK` and no dual proof bounds it below; ``"conditioning"`` never (it
    means nothing was certified)."""
    by = limit.get("limited_by")
    kap = limit.get("kappa")
    n0 = len(reasons)
    solver = cert.get("solver")
    if isinstance(solver, Mapping) and "kappa" in solver and kap is not None \
            and solver["kappa"] != kap:
        reasons.append(f"limit.kappa = {kap!r} is not the search's solver.kappa = "
                       f"{solver['kappa']!r}")
    if by == LimitedBy.KAPPA and kap is None:
        reasons.append("limit.limited_by = 'kappa' without limit.kappa")
    if kap is not None and lyap.ok:
        d = np.asarray(method["scaling"], dtype=float)
        lam = np.linalg.eigvalsh(Pa * d[:, None] * d[None, :])
        cond = float(lam[-1] / lam[0]) if lam[0] > 0 else math.inf
        if cond > kap * 1.01:
            reasons.append(f"limit.kappa = {kap!r} is below cond(D P D) = {cond:.6g} of the "
                           f"certified P: the search's bound cond(D P D) <= kappa did not hold")
        elif by == LimitedBy.KAPPA and cond < kap / KAPPA_ACTIVE:
            reasons.append(f"limit.limited_by = 'kappa' but cond(D P D) = {cond:.6g} is far "
                           f"below kappa = {kap!r}: that bound is not what limits the result")
        else:
            verified.append(f"limit.kappa = {kap:.6g} >= cond(D P D) = {cond:.6g}"
                            + (" (the bound is active: limited_by 'kappa')"
                               if by == LimitedBy.KAPPA else ""))
    if by == LimitedBy.DOMAIN:
        if a_max < math.pi / 2 - DOMAIN_SLACK:
            reasons.append(f"limit.limited_by = 'domain' but alpha_max = {a_max!r} rad is "
                           f"{math.pi / 2 - a_max:.4g} rad short of the domain's end pi/2 "
                           f"(at most {DOMAIN_SLACK:g} rad is the bisection's resolution)")
        if limit.get("alpha_nonexistence") is not None:
            reasons.append("limit.limited_by = 'domain' contradicts limit.alpha_nonexistence: "
                           "the dual proof bounds the range below pi/2")
        if "frozen_alpha_bound" in limit:
            reasons.append("limit.limited_by = 'domain' on a decay-rate search (the range "
                           "was given, not searched)")
        if len(reasons) == n0:
            verified.append(f"limit.limited_by = 'domain': alpha_max = {a_max:.6g} rad is "
                            f"within {DOMAIN_SLACK:g} rad of pi/2")
    elif by == LimitedBy.CONDITIONING:
        reasons.append("limit.limited_by = 'conditioning' means nothing was certified; this "
                       "certificate claims a range")


def _solver_status(cert: Mapping[str, Any]) -> str:
    """The solver status the file records (its statement must state it when inaccurate)."""
    solver = cert.get("solver")
    return solver["status"] if isinstance(solver, Mapping) and isinstance(
        solver.get("status"), str) else "optimal"


def _check_fields(cert, fam, Pa, a_max, gamma, method, lyap, reasons, verified, *,
                  rate_of_design: float) -> None:
    """Compare every descriptive field with the values the Lyapunov check proved."""
    n0 = len(reasons)
    name = method["name"]
    if method.get("cells", len(method["grid"]) - 1) != len(method["grid"]) - 1:
        reasons.append(f"method.cells = {method.get('cells')!r} but the grid has "
                       f"{len(method['grid']) - 1} cells")
    if "description" in method and method["description"] != METHOD_TEXT.get(name):
        reasons.append(f"method.description is not the text of the {name} method")
    if "monomials" in method and method["monomials"] != [list(m) for m in fam.monomials]:
        reasons.append(f"method.monomials {method['monomials']!r} are not the family's "
                       f"{[list(m) for m in fam.monomials]}")
    if "tolerance_rel" in method and method["tolerance_rel"] != TOL_REL:
        reasons.append(f"method.tolerance_rel {method['tolerance_rel']!r} is not the checker's "
                       f"{TOL_REL!r}")
    if "symmetry" in method and method["symmetry"] != SYMMETRY_TEXT:
        reasons.append("method.symmetry is not the workbench's text")
    if len(reasons) == n0:
        verified.append("method: cells = grid size, description, monomials, tolerance and "
                        "symmetry are those of the method that was checked")
    margin = cert.get("margin")
    if lyap.ok and _is_number(margin):
        n1 = len(reasons)
        if margin > lyap.margin * (1 + 1e-6) + 1e-12:
            reasons.append(f"claimed margin {margin!r} 1/s exceeds the verified {lyap.margin!r}")
        if "decay_rate" in cert and not _rel_close(cert["decay_rate"], gamma + margin, 1e-12):
            reasons.append(f"decay_rate = {cert['decay_rate']!r} 1/s is not gamma + margin = "
                           f"{gamma + margin!r}")
        if len(reasons) == n1:
            verified.append(f"margin {margin:.6g} <= verified margin, decay_rate = gamma + margin "
                            f"= {gamma + margin:.6g} 1/s")
    lam = np.linalg.eigvalsh(Pa)
    cond = float(lam[-1] / lam[0]) if lam[0] > 0 else math.inf
    if "cond_P" in cert:
        if _rel_close(cert["cond_P"], cond, 1e-6):
            verified.append(f"cond_P = {cond:.6g} (eigenvalues of P)")
        else:
            reasons.append(f"cond_P = {cert['cond_P']!r} is not cond(P) = {cond!r}")
    checks = cert.get("checks")
    mine = [(c["name"], c["passed"]) for c in lyap.checks]
    if not isinstance(checks, list) or not all(isinstance(c, Mapping) for c in checks):
        reasons.append(f"checks must be a list of objects, got {checks!r}")
    else:
        theirs = [(c.get("name"), c.get("passed")) for c in checks]
        if theirs != mine:
            reasons.append(f"checks {theirs!r} are not the checks the checker ran ({mine!r})")
        elif any(not isinstance(c.get("detail"), str) or set(c) != {"name", "passed", "detail"}
                 for c in checks):
            reasons.append("checks entries must hold exactly name, passed and a detail text")
        else:
            verified.append(f"checks: the same {len(mine)} checks, all passed, as the checker's")
    limit = cert.get("limit", {})
    if not isinstance(limit, Mapping):
        reasons.append(f"limit must be an object, got {limit!r}")
        return
    n2 = len(reasons)
    bad = sorted(str(k) for k in limit if k not in LIMIT_KEYS)
    if bad:
        reasons.append(f"unknown key(s) in limit: {bad}")
    if limit.get("limited_by") not in (None,) + LIMITED_BY:
        reasons.append(f"limit.limited_by {limit.get('limited_by')!r} is not one of {list(LIMITED_BY)}")
    if "kappa" in limit and not (_is_number(limit["kappa"]) and limit["kappa"] > 1):
        reasons.append(f"limit.kappa must be a number > 1, got {limit['kappa']!r}")
    else:
        _check_limit_words(cert, limit, Pa, a_max, method, lyap, reasons, verified)
    for key in ("tolerance",):
        if key in limit and not (_is_number(limit[key]) and limit[key] > 0):
            reasons.append(f"limit.{key} must be a positive number, got {limit[key]!r}")
    br = limit.get("bisection_bracket")
    if br is not None and not (isinstance(br, list) and len(br) == 2 and all(map(_is_number, br))):
        reasons.append(f"limit.bisection_bracket must be two numbers, got {br!r}")
    if "frozen_alpha_bound" in limit:
        fb = frozen_alpha_bound(fam, a_max)
        if _rel_close(limit["frozen_alpha_bound"], fb, 1e-9):
            verified.append(f"limit.frozen_alpha_bound = {fb:.6g} 1/s (eigenvalues of A on the range)")
        else:
            reasons.append(f"limit.frozen_alpha_bound = {limit['frozen_alpha_bound']!r} is not "
                           f"the recomputed {fb!r}")
    an = limit.get("alpha_nonexistence")
    if an is not None:
        if not (_is_number(an) and a_max < an < math.pi / 2):
            reasons.append(f"limit.alpha_nonexistence = {an!r} must be a number in "
                           f"(alpha_max, pi/2) = ({a_max!r}, pi/2)")
        elif _check_dual(fam, limit.get("alpha_nonexistence_proof"), "alpha_nonexistence",
                         float(an), gamma, reasons):
            verified.append(f"limit.alpha_nonexistence = {an:.6g} rad: the stored dual "
                            f"certificate proves no common P for |alpha| <= {an:.6g}")
    elif "alpha_nonexistence_proof" in limit:
        reasons.append("limit.alpha_nonexistence_proof without limit.alpha_nonexistence")
    gn = limit.get("gamma_nonexistence")
    if gn is not None:
        rate = gamma + (margin if _is_number(margin) else 0.0)
        if not (_is_number(gn) and gn > rate):
            reasons.append(f"limit.gamma_nonexistence = {gn!r} must be a number above the "
                           f"certified decay rate {rate!r}")
        elif _check_dual(fam, limit.get("gamma_nonexistence_proof"), "gamma_nonexistence",
                         a_max, -math.inf, reasons):
            g = limit["gamma_nonexistence_proof"]["gamma"]
            if g > gn * (1 + 1e-12):
                reasons.append(f"limit.gamma_nonexistence_proof is for gamma {g!r} > the "
                               f"claimed {gn!r}")
            else:
                verified.append(f"limit.gamma_nonexistence = {gn:.6g} 1/s: the stored dual "
                                f"certificate proves no common P with that decay rate")
    elif "gamma_nonexistence_proof" in limit:
        reasons.append("limit.gamma_nonexistence_proof without limit.gamma_nonexistence")
    if len(reasons) == n2 and lyap.ok and _is_number(margin) and "statement" in cert:
        want = certified_statement(cert["system"], SYSTEMS[cert["system"]][0], a_max, gamma,
                                   float(margin), Pa, limit,
                                   rate_of_design=rate_of_design,
                                   solver_status=_solver_status(cert))
        if cert["statement"] != want:
            reasons.append("statement is not the statement re-derived from the verified values: "
                           f"expected {want!r}")
        else:
            verified.append("statement: re-derived word for word from the verified values "
                            "(range, decay rate, overshoot bound sqrt(cond P), dual limits)")


__all__ = ["CERTIFICATE_FORMAT", "CheckResult", "DOMAIN_SLACK", "KAPPA_ACTIVE",
           "LyapunovCheck", "MAX_CERTIFICATE_BYTES", "MAX_CHECK_CELLS", "MAX_INT_DIGITS",
           "NonexistenceCheck", "REQUIRED_KEYS", "canonical_digest", "check_certificate",
           "parse_certificate_text", "verify_lyapunov", "verify_nonexistence"]
