"""Independent, solver-free checks of stability certificate files.

Nothing here imports cvxpy or calls an SDP solver. :func:`check_certificate` reads a
file strictly, checks what every certificate has (its format, system, status, solver
record, digest and parameter set: the envelope), and dispatches on the file's kind of LMI
(its ``"kind"`` key, through an immutable :class:`~workbench.certify.lmi_kinds.LMIKinds`;
the files of format ``/1`` name none and are common-Lyapunov certificates) to that kind's
checker (:class:`~workbench.certify.lmi_kinds.KindChecker`), which rebuilds A(alpha) from
the parameter set with the workbench's exported CasADi functions
(:func:`workbench.design.evaluate`), takes the file's P as given, proves its claim with
:mod:`workbench.certify.proofs` and compares every other field, the statement word for
word included, with what was proven.

The mathematical checks (:func:`verify_lyapunov`, :func:`verify_nonexistence`) live in
:mod:`workbench.certify.proofs` and are importable from here too.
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

from workbench.certify.family import SYSTEMS, system_family
from workbench.certify.lmi_kinds import (
    CERTIFICATE_FORMAT, COMMON_LYAPUNOV, KINDS, LMIKind, LMIKinds,
)
from workbench.certify.proofs import LyapunovCheck
from workbench.errors import WorkbenchError
from workbench.model.params import Parameters
from workbench.status import CertificateStatus
from workbench.protocol import ResultProtocol

#: Solver statuses under which a certified P may have been returned.
SOLVER_OK = ("optimal", "optimal_inaccurate")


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


@dataclass
class CheckResult(ResultProtocol):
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
    kind : LMIKind or None
        The file's kind of LMI (None: the file was not read that far).
    """

    ok: bool
    reasons: list[str]
    certificate: dict[str, Any] | None = None
    lyapunov: LyapunovCheck | None = None
    verified: list[str] = field(default_factory=list)
    not_vouched: list[str] = field(default_factory=list)
    params_digest: str | None = None
    plant: dict[str, float] | None = None
    kind: LMIKind | None = None

    def summary(self) -> str:
        """One paragraph for the terminal (a valid file's in the words of its kind)."""
        if self.ok:
            return (self.kind or COMMON_LYAPUNOV).verdict(self.certificate or {}, self.lyapunov,
                                                          self.plant)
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

    def to_dict(self) -> dict[str, Any]:
        """The verdict, the reasons, what was verified and the mathematical check."""
        return {"ok": bool(self.ok), "reasons": list(self.reasons),
                "kind": None if self.kind is None else self.kind.name,
                "verified": list(self.verified), "not_vouched": list(self.not_vouched),
                "params_digest": self.params_digest, "plant": self.plant,
                "lyapunov": None if self.lyapunov is None else self.lyapunov.to_dict()}

    def text(self) -> str:
        """What ``workbench check-certificate`` prints after the file name: the
        :meth:`report` and every check the checker ran."""
        out = self.report()
        if self.lyapunov is not None:
            out += "\nChecks run by the checker:\n" + "\n".join(
                f"  {line}" for line in self.lyapunov.text().splitlines())
        return out

    def plot(self, ax: Any = None) -> Any:
        """The bound per cell of the mathematical check (:meth:`LyapunovCheck.plot`);
        without one, the table of :meth:`to_dict`.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        if self.lyapunov is None:
            return super().plot(ax)
        return self.lyapunov.plot(ax)



#: Largest certificate file read [bytes]: certify writes a few hundred kB at most (8192
#: cells and a dual proof on as many angles).
MAX_CERTIFICATE_BYTES = 16 * 2 ** 20
#: Most digits of an integer in a certificate file: its integers are counts (cells, solves);
#: a longer one overflows when converted to a float.
MAX_INT_DIGITS = 15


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



def check_certificate(source: str | os.PathLike | Mapping[str, Any],
                      params: Parameters | None = None, kinds: LMIKinds = KINDS) -> CheckResult:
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
    kinds : LMIKinds
        The kinds of LMI the checker knows, by the file's ``"kind"`` (default
        :data:`~workbench.certify.lmi_kinds.KINDS`); a file of another kind is rejected.

    Returns
    -------
    CheckResult
        ``ok`` is true only when the file is well formed, unmodified (digest), its
        parameter set is valid, its kind's checker proves its claim (for a common-Lyapunov
        file: P > 0 and the Lyapunov inequality over the stated range by the stated
        method) on A(alpha) rebuilt from the parameters in the file, and every
        descriptive field agrees with what was proven.
    """
    # edited files may hold numbers whose products overflow: the checks then see inf/nan
    # and fail, which is the answer; the floating-point warnings would only be noise
    with np.errstate(all="ignore"):
        return _check_certificate(source, params, kinds)


def _check_certificate(source, params=None, kinds: LMIKinds = KINDS) -> CheckResult:
    cert, reasons = _load(source)
    if cert is None:
        return CheckResult(False, reasons)
    kind, why = kinds.of(cert)
    if kind is None:
        return CheckResult(False, [why], cert)
    verified: list[str] = []
    fatal: list[str] = []
    missing = [k for k in kind.keys if k not in cert]
    if missing:
        fatal.append(f"missing key(s) {missing}")
    unknown = sorted(str(k) for k in cert if k not in kind.keys)
    if unknown:
        reasons.append(f"unknown key(s) {unknown}: a certificate holds only "
                       f"{sorted(kind.keys)}")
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
    checker = kind.checker(kind)
    checker.parse(cert, system, fatal, reasons)
    _check_envelope(cert, fatal, reasons, verified)
    prm, pdig, plant = _check_params(cert, params, fatal, reasons, verified)
    reasons[:0] = fatal
    lyap = None
    if not fatal and prm is not None:
        try:
            fam = system_family(system, prm)
        except WorkbenchError as exc:
            return CheckResult(False, reasons + [f"cannot rebuild A(alpha): {exc}"], cert,
                               params_digest=pdig, plant=plant, kind=kind)
        lyap = checker.check(cert, fam, prm, reasons, verified)
    return CheckResult(not reasons, reasons, cert, lyap, verified,
                       list(kind.not_vouched), pdig, plant, kind)


def _check_envelope(cert, fatal: list[str], reasons: list[str], verified: list[str]) -> None:
    """status, the solver's record, the time stamp and version, the digest."""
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


def _check_params(cert, params, fatal: list[str], reasons: list[str], verified: list[str]):
    """The file's parameter set, its digest, and (given) that it is the rig's."""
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
    return prm, pdig, plant


__all__ = ["CheckResult", "MAX_CERTIFICATE_BYTES", "MAX_INT_DIGITS", "SOLVER_OK",
           "canonical_digest", "check_certificate", "parse_certificate_text"]
