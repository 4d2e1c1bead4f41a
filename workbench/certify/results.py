"""The results of the certificate search: :class:`Certificate`, :class:`PaperClaim`,
:class:`RangeMap`.

Plain dataclasses with ``to_dict()`` (the JSON layout); a certificate also writes
itself, atomically and only when the independent check of the serialised file passes.
They are computed by :mod:`workbench.certify.certificate` and drawn by
:mod:`workbench.certify.plots`.
"""

from __future__ import annotations

import json
import math
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.certify.check import canonical_digest, check_certificate
from workbench.certify.lmi_kinds import COMMON_LYAPUNOV, KINDS, LMIKind
from workbench.certify.proofs import LyapunovCheck
from workbench.errors import OptionError, OutputExistsError
from workbench.files import atomic_write_text, format_table
from workbench.status import CertificateStatus, LimitedBy
from workbench.protocol import ResultProtocol


@dataclass
class Certificate(ResultProtocol):
    """A stability certificate, or the statement why none was found.

    Attributes
    ----------
    system : str
        ``"controller"`` (A_R) or ``"observer"`` (A_Ocl).
    matrix : str
        ``"A_R"`` or ``"A_Ocl"``.
    states : tuple of str
        State order of P.
    alpha_max : float
        Half-width of the range |alpha| <= alpha_max [rad].
    P : numpy.ndarray or None, shape (n, n)
        Lyapunov matrix (the best one found when not certified).
    gamma : float
        Decay rate [1/s] imposed in A^T P + P A <= -2 gamma P.
    method : str
        ``"polytope"`` or ``"grid-chord"``.
    method_details : dict
        ``grid`` (cell edges, rad), ``cells``, ``scaling`` (powers of two),
        ``monomials``, ``description``, ``tolerance_rel``.
    margin : float
        Verified extra decay rate [1/s]: A^T P + P A <= -2 (gamma + margin) P; the best
        margin found (negative) when not certified.
    status : CertificateStatus
        ``CERTIFIED`` only when the independent check passed.
    statement : str
        The claim in words (or why there is none).
    checks : list of dict
        The independent checks run (name, passed, detail).
    solver : dict
        Solver name, status, kappa, normalised margin t, number of solves.
    params : Parameters
    cond_P : float
        Condition number of P (original coordinates).
    alpha : numpy.ndarray, shape (N,)
        Angles [rad] of the eigenvalue curve (a little beyond the range).
    max_eig : numpy.ndarray, shape (N,)
        lambda_max(A^T P + P A + 2 gamma P) at ``alpha`` (original coordinates).
    local_rate : numpy.ndarray, shape (N,)
        Local decay rate [1/s] of V at ``alpha``: -lambda_max(P^-1/2 (A^T P + P A) P^-1/2)/2,
        the largest r with A^T P + P A <= -2 r P (coordinate-free; >= gamma + margin
        inside the range).
    limit : dict
        What bounds the result: ``alpha_nonexistence`` (rad) / ``gamma_nonexistence``
        (1/s) when a dual certificate proves that no common P exists beyond, and
        ``limited_by``, a :class:`~workbench.status.LimitedBy`: ``LMI`` (the LMI with
        the given cells), ``KAPPA`` (a larger bound on cond(D P D) would help),
        ``DOMAIN`` (|alpha| < pi/2 reached) or ``CONDITIONING`` (nothing certified even
        for the smallest range).
    history : list of dict
        Every attempt of the bisections (alpha_max, gamma, status, margin).
    timestamp : str
        UTC time of the computation (ISO 8601).
    workbench_version : str
    kind : LMIKind
        The kind of LMI that was solved and proven; it writes the file's fields
        (default :data:`~workbench.certify.lmi_kinds.COMMON_LYAPUNOV`).
    """

    system: str
    matrix: str
    states: tuple[str, ...]
    alpha_max: float
    P: np.ndarray | None
    gamma: float
    method: str
    method_details: dict[str, Any]
    margin: float
    status: CertificateStatus
    statement: str
    checks: list[dict[str, Any]]
    solver: dict[str, Any]
    params: Any
    cond_P: float
    alpha: np.ndarray
    max_eig: np.ndarray
    local_rate: np.ndarray = field(default_factory=lambda: np.zeros(0))
    limit: dict[str, Any] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)
    timestamp: str = ""
    workbench_version: str = ""
    kind: LMIKind = COMMON_LYAPUNOV

    @property
    def ok(self) -> bool:
        """True when the certificate is proven (status ``CERTIFIED``)."""
        return self.status == CertificateStatus.CERTIFIED

    @property
    def decay_rate(self) -> float:
        """Proven decay rate gamma + margin [1/s] (nan when not certified)."""
        return self.gamma + self.margin if self.ok else math.nan

    def to_dict(self) -> dict[str, Any]:
        """The JSON layout of a certificate file (with its digest).

        Raises
        ------
        OptionError
            The certificate is not proven (nothing to write).
        """
        if not self.ok:
            raise OptionError(f"no certificate to write: status {str(self.status)!r}: "
                              f"{self.statement}")
        d = self.kind.fields(self)
        d["digest"] = canonical_digest(d)
        return d

    def write(self, path) -> Path:
        """Write the certificate as JSON, atomically, only if the independent check passes.

        Raises
        ------
        OutputExistsError
            The file exists (a certificate is never overwritten).
        OptionError
            Not certified, or the independent check of the serialised file fails (the
            reasons are given).
        """
        p = Path(path)
        if p.exists():
            raise OutputExistsError(f"{str(p)!r} exists; refusing to overwrite a certificate")
        data = self.to_dict()
        res = check_certificate(json.loads(json.dumps(data)), kinds=KINDS.including(self.kind))
        if not res.ok:
            raise OptionError("the independent check rejects the certificate, not written: "
                              + "; ".join(res.reasons))
        atomic_write_text(p, json.dumps(data, indent=2, allow_nan=False) + "\n", exclusive=True)
        return p

    def summary(self) -> str:
        """A few lines for the terminal."""
        head = (f"{self.system} ({self.matrix}): {self.status}")
        lines = [head] + ["  " + s for s in textwrap.wrap(self.statement, 94)]
        if self.P is not None and self.ok:
            lines.append(f"  method {self.method} ({self.method_details.get('cells')} cells), "
                         f"gamma = {self.gamma:.6g} 1/s, margin = {self.margin:.3g} 1/s, "
                         f"cond(P) = {self.cond_P:.3g}, solver {self.solver.get('status')}")
        return "\n".join(lines)

    def text(self) -> str:
        """The :meth:`summary` (what ``workbench certify`` prints per system)."""
        return self.summary()

    def plot(self, ax: Any = None) -> Any:
        """The Lyapunov inequality over the range
        (:func:`workbench.certify.plots.plot_lyapunov`); without a certificate, the table
        of :meth:`to_dict`.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        if not self.ok:
            return super().plot(ax)
        from workbench.certify.plots import plot_lyapunov

        return plot_lyapunov(self, ax=ax)


@dataclass
class PaperClaim(ResultProtocol):
    """The paper's stability claims checked: P = I for (18), a P_O for (31).

    Attributes
    ----------
    system : str
    alpha_max : float
        Range |alpha| <= alpha_max [rad] of the claim.
    identity_holds : bool
        P = I is proven to work on the whole range (rigorous, same method as the
        certificates); false means the claim fails (see ``worst_alpha``).
    max_eig : float
        Largest eigenvalue of A + A^T on the sample grid (units 1/s, mixed state units).
    worst_alpha : float
        Angle [rad] (>= 0; A is even in alpha) where it occurs.
    alpha : numpy.ndarray, shape (N,)
    eig_curve : numpy.ndarray, shape (N,)
        lambda_max(A(alpha) + A(alpha)^T) at ``alpha``.
    identity_check : LyapunovCheck
    lmi : Certificate
        A common P found by LMI (gamma = 0) for the same range, or the statement why not.
    statement : str
    """

    system: str
    alpha_max: float
    identity_holds: bool
    max_eig: float
    worst_alpha: float
    alpha: np.ndarray
    eig_curve: np.ndarray
    identity_check: LyapunovCheck
    lmi: Certificate
    statement: str

    def to_dict(self) -> dict[str, Any]:
        """The claim's JSON layout (numbers, the LMI's status and P, the statement)."""
        return {"system": self.system, "alpha_max": self.alpha_max,
                "identity_holds": self.identity_holds, "max_eig_A_plus_AT": self.max_eig,
                "worst_alpha": self.worst_alpha, "lmi_status": self.lmi.status,
                "lmi_P": None if self.lmi.P is None or not self.lmi.ok else self.lmi.P.tolist(),
                "statement": self.statement}

    def text(self) -> str:
        """The statement."""
        return self.statement

    def plot(self, ax: Any = None) -> Any:
        """lambda_max(A + A^T) against alpha (:func:`workbench.certify.plots.plot_paper_claim`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.certify.plots import plot_paper_claim

        return plot_paper_claim(self, ax=ax)


@dataclass
class RangeMap(ResultProtocol):
    """Certified range and decay rate against one design parameter.

    Attributes
    ----------
    system : str
    parameter : str
        ``"s_R"`` or ``"s_O"`` [1/s].
    values : numpy.ndarray, shape (M,)
    alpha_max : numpy.ndarray, shape (M,)
        Largest certified range [rad] (nan: none).
    alpha_nonexistence : numpy.ndarray, shape (M,)
        Range from which no common P exists (dual proof) [rad] (nan: not proven / none).
    limited_by : list of LimitedBy or str
        What ends each range bisection (see :attr:`Certificate.limit`; ``""`` when
        nothing is recorded).
    gamma : numpy.ndarray, shape (M,)
        Largest certified decay rate [1/s] on |alpha| <= ``gamma_alpha``.
    gamma_alpha : numpy.ndarray, shape (M,)
        Range used for ``gamma`` [rad]: ``gamma_fraction`` x ``alpha_max``.
    gamma_fraction : float
    """

    system: str
    parameter: str
    values: np.ndarray
    alpha_max: np.ndarray
    alpha_nonexistence: np.ndarray
    limited_by: list[LimitedBy | str]
    gamma: np.ndarray
    gamma_alpha: np.ndarray
    gamma_fraction: float

    def to_dict(self) -> dict[str, Any]:
        """The fields by name (arrays as they are; :func:`workbench.files.to_jsonable`
        makes them JSON)."""
        return {k: getattr(self, k) for k in ("system", "parameter", "values", "alpha_max",
                                              "alpha_nonexistence", "limited_by", "gamma",
                                              "gamma_alpha", "gamma_fraction")}

    def text(self) -> str:
        """One row per value of the parameter: the certified range, the range from
        which no common P exists, what ends the range and the decay rate."""
        rows = [{self.parameter: f"{v:g}", "alpha_max [rad]": f"{a:.4g}",
                 "no P from [rad]": f"{n:.4g}", "limited by": str(lb),
                 "gamma [1/s]": f"{g:.4g}"}
                for v, a, n, lb, g in zip(self.values, self.alpha_max, self.alpha_nonexistence,
                                          self.limited_by, self.gamma)]
        return (f"{self.system}: certified range against {self.parameter} (gamma on "
                f"{self.gamma_fraction:g} x alpha_max)\n"
                + format_table(rows, [self.parameter, "alpha_max [rad]", "no P from [rad]",
                                      "limited by", "gamma [1/s]"]))

    def plot(self, ax: Any = None) -> Any:
        """The range and the decay rate against the parameter
        (:func:`workbench.certify.plots.plot_range_map`).

        Parameters
        ----------
        ax : 2 matplotlib Axes, optional
            Where to draw (range, decay rate); default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.certify.plots import plot_range_map

        return plot_range_map([self], ax=None if ax is None else np.asarray(ax).reshape(2, 1))


__all__ = ["Certificate", "PaperClaim", "RangeMap"]
