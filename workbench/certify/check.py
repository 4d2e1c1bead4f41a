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

from workbench.certify.family import (
    SYSTEMS, TOL_REL, AffineFamily, box_corners, chord_error_bounds, scale_matrices, system_family,
    theta_box,
)
from workbench.errors import WorkbenchError
from workbench.model.params import Parameters

#: Value of the ``"format"`` key of a certificate file.
CERTIFICATE_FORMAT = "workbench-stability-certificate/1"
#: Keys every certificate file must have.
REQUIRED_KEYS = ("format", "system", "matrix", "alpha_max", "P", "gamma", "params", "method",
                 "margin", "solver", "status", "checks", "timestamp", "workbench_version",
                 "digest")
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


def verify_lyapunov(family: AffineFamily, P, alpha_max: float, gamma: float, method: str,
                    edges, scaling=None, tol_rel: float = TOL_REL) -> LyapunovCheck:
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


def verify_nonexistence(family: AffineFamily, alpha, Z, gamma: float, scaling=None,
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
    """
    body = {k: v for k, v in cert.items() if k != "digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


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
    """

    ok: bool
    reasons: list[str]
    certificate: dict[str, Any] | None = None
    lyapunov: LyapunovCheck | None = None

    def summary(self) -> str:
        """One paragraph for the terminal."""
        if self.ok:
            c = self.certificate or {}
            lc = self.lyapunov
            return (f"VALID: V = x^T P x proves exponential stability of the {c.get('system')} "
                    f"for every variation of alpha in |alpha| <= {c.get('alpha_max'):.6g} rad, "
                    f"decay rate >= {c.get('gamma', 0) + (lc.margin if lc else 0):.6g} 1/s "
                    f"(gamma = {c.get('gamma'):.6g}, margin {lc.margin if lc else float('nan'):.3g}); "
                    f"method {c.get('method', {}).get('name')}, checked without an SDP solver.")
        return "REJECTED:\n" + "\n".join(f"  - {r}" for r in self.reasons)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _load(source) -> tuple[dict | None, list[str]]:
    if isinstance(source, Mapping):
        return dict(source), []
    if isinstance(source, (str, os.PathLike)):
        p = Path(source)
        if not p.is_file():
            return None, [f"certificate file {str(p)!r} does not exist"]
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            return None, [f"{str(p)!r} is not valid JSON: {exc}"]
        if not isinstance(data, dict):
            return None, [f"{str(p)!r} must hold a JSON object, got {type(data).__name__}"]
        return data, []
    return None, [f"expected a file path or a mapping, got {type(source).__name__}"]


def check_certificate(source) -> CheckResult:
    """Check a certificate file (or its parsed dict) independently, without an SDP solver.

    Parameters
    ----------
    source : str, os.PathLike or mapping
        Path of a JSON certificate written by :func:`workbench.certify.certify`
        (``workbench certify``), or the parsed mapping.

    Returns
    -------
    CheckResult
        ``ok`` is true only when the file is well formed, unmodified (digest), its
        parameter set is valid, and P > 0 and the Lyapunov inequality hold over the
        stated range by the stated method, rebuilt from the parameters in the file.
    """
    cert, reasons = _load(source)
    if cert is None:
        return CheckResult(False, reasons)
    fatal: list[str] = []
    missing = [k for k in REQUIRED_KEYS if k not in cert]
    if missing:
        fatal.append(f"missing key(s) {missing}")
    if cert.get("format", CERTIFICATE_FORMAT) != CERTIFICATE_FORMAT:
        reasons.append(f"format {cert.get('format')!r} is not {CERTIFICATE_FORMAT!r}")
    system = cert.get("system")
    if system not in SYSTEMS:
        fatal.append(f"system {system!r} must be one of {list(SYSTEMS)}")
    elif "matrix" in cert and cert["matrix"] != SYSTEMS[system][0]:
        reasons.append(f"matrix {cert['matrix']!r} does not belong to the {system} "
                       f"(expected {SYSTEMS[system][0]!r})")
    a_max = cert.get("alpha_max")
    if not _is_number(a_max):
        fatal.append(f"alpha_max must be a finite number, got {a_max!r}")
    elif not 0 < a_max < math.pi / 2:
        fatal.append(f"alpha_max = {a_max!r} rad must lie in (0, pi/2)")
    gamma = cert.get("gamma")
    if not _is_number(gamma) or gamma < 0:
        fatal.append(f"gamma must be a finite number >= 0, got {gamma!r}")
    P = cert.get("P")
    n = len(SYSTEMS[system][1]) if system in SYSTEMS else None
    if not (isinstance(P, list) and all(isinstance(r, list) for r in P)
            and all(_is_number(v) for r in P for v in r)):
        fatal.append("P must be a nested list of finite numbers")
    elif n is not None and (len(P) != n or any(len(r) != n for r in P)):
        fatal.append(f"P must be {n}x{n} for the {system}, got {len(P)} rows")
    method = cert.get("method")
    if not isinstance(method, dict):
        fatal.append(f"method must be an object with name, grid and scaling, got {method!r}")
        method = {}
    else:
        if method.get("name") not in CHECKABLE_METHODS:
            fatal.append(f"method name {method.get('name')!r} must be one of "
                           f"{list(CHECKABLE_METHODS)}")
        for key in ("grid", "scaling"):
            v = method.get(key)
            if not (isinstance(v, list) and v and all(_is_number(x) for x in v)):
                fatal.append(f"method.{key} must be a non-empty list of numbers, got {v!r}")
    if cert.get("status") != "certified":
        reasons.append(f"status is {cert.get('status')!r}, not 'certified'")
    if "digest" in cert:
        try:
            if cert.get("digest") != canonical_digest(cert):
                reasons.append("digest mismatch: the file was changed after it was written")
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
    reasons[:0] = fatal
    lyap = None
    if not fatal and prm is not None:
        try:
            fam = system_family(system, prm)
        except WorkbenchError as exc:
            return CheckResult(False, reasons + [f"cannot rebuild A(alpha): {exc}"], cert)
        lyap = verify_lyapunov(fam, np.array(P, dtype=float), float(a_max), float(gamma),
                               method["name"], method["grid"], method["scaling"])
        reasons.extend(lyap.reasons)
        claimed = cert.get("margin")
        if lyap.ok and _is_number(claimed) and claimed > lyap.margin * (1 + 1e-6) + 1e-12:
            reasons.append(f"claimed margin {claimed!r} 1/s exceeds the verified {lyap.margin!r}")
    return CheckResult(not reasons, reasons, cert, lyap)


__all__ = ["CERTIFICATE_FORMAT", "CheckResult", "LyapunovCheck", "NonexistenceCheck",
           "REQUIRED_KEYS", "canonical_digest", "check_certificate", "verify_lyapunov",
           "verify_nonexistence"]
