"""The kinds of LMI behind the certificates: one interface, and the kinds the workbench has.

A kind of LMI is the one home of everything a certificate of it needs
(:class:`LMIKind`):

* its name (the certificate file's ``"kind"`` key; the files of format ``/1`` name none
  and are of :class:`CommonLyapunov`, the kind of the paper's (18) and (30)) and what it
  certifies, in words (:attr:`LMI.certifies`);
* its semidefinite program, built once per shape with :class:`cvxpy.Parameter` data and
  re-solved (:meth:`LMI.problem`), and the same program rebuilt from constants
  (:meth:`LMI.naive`, the benchmark's baseline). The workbench's programs live in
  :mod:`workbench.certify.lmi`, the only module that imports cvxpy, which the kinds
  import only when they solve: the checker works without cvxpy;
* the solver-free proof of a candidate (:meth:`LMI.prove`, from
  :mod:`workbench.certify.proofs`);
* its statement (:meth:`LMIKind.statement`), the fields it writes into a certificate
  (:meth:`LMIKind.fields`, every key in :attr:`LMIKind.keys`) and the words of a valid
  check (:meth:`LMIKind.verdict`);
* its checker (:attr:`LMIKind.checker`, a :class:`KindChecker`), which re-derives every
  field of a file of the kind, the statement word for word included, from the file's
  numbers, without a solver.

:class:`~workbench.certify.engine.Engine` searches with a kind, and
:func:`~workbench.certify.check.check_certificate` dispatches on a file's kind through an
:class:`LMIKinds`, an immutable mapping from the name to the kind (:data:`KINDS` holds the
workbench's; :meth:`LMIKinds.including` gives another mapping, never a changed one). A
new LMI is one subclass of :class:`LMIKind` plus its :class:`KindChecker`:
tests/test_lmi_interface.py adds one and certifies with it.

:class:`Nonexistence` is the dual LMI, the theorem of the alternative that no common P
exists; :class:`CommonLyapunov` uses it to prove the limits it states (a certificate's
``limit.*_nonexistence_proof``).
"""

from __future__ import annotations

import abc
import math
from types import MappingProxyType
from typing import Any, ClassVar, Iterable, Iterator, Mapping

import numpy as np
from numpy.typing import ArrayLike

from workbench.certify.family import SYSTEMS, TOL_REL, AffineFamily
from workbench.certify.proofs import (
    CHECKABLE_METHODS, LyapunovCheck, NonexistenceCheck, frozen_alpha_bound, is_finite_number,
    rel_close, verify_lyapunov, verify_nonexistence,
)
from workbench.certify.text import (
    METHOD_TEXT, SYMMETRY_TEXT, certified_statement, design_rate, stability_words,
)
from workbench.errors import OptionError
from workbench.files import to_jsonable
from workbench.status import LimitedBy

#: Value of the ``"format"`` key of a certificate file.
CERTIFICATE_FORMAT = "workbench-stability-certificate/1"
#: Keys every certificate file must have, whatever its kind.
ENVELOPE_KEYS = ("format", "system", "matrix", "params", "solver", "status", "timestamp",
                 "workbench_version", "digest", "params_digest", "statement")
#: Keys every common-Lyapunov certificate file must have (format ``/1``).
REQUIRED_KEYS = ("format", "system", "matrix", "alpha_max", "P", "gamma", "params", "method",
                 "margin", "solver", "status", "checks", "timestamp", "workbench_version",
                 "digest", "params_digest", "statement")
#: Keys of a common-Lyapunov certificate file: all are required, any other key is
#: rejected (it could claim what is not checked).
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
#: Most cells of a certificate's grid (certify writes at most 2 x 4096): the check costs
#: about 1 kB and a few eigenvalue problems per cell.
MAX_CHECK_CELLS = 65_536
#: How close to the design domain's end pi/2 a range must reach for ``limited_by =
#: "domain"`` [rad] (ten times the default bisection tolerance).
DOMAIN_SLACK = 1e-2
#: For ``limited_by = "kappa"``, cond(D P D) must reach kappa / this factor: the bound is
#: active at the certified P (the search stopped at it). A P found at the edge of the LMI
#: has cond(D P D) within 0.1 % of kappa.
KAPPA_ACTIVE = 2.0


# ----------------------------------------------------------------- the interface
class LMI(abc.ABC):
    """A semidefinite program of the certificates: what it proves, how it is solved, and
    the solver-free proof of its answer.

    Subclasses set :attr:`name` and :attr:`certifies` and implement :meth:`problem`,
    :meth:`naive` and :meth:`prove`. The programs import cvxpy (the workbench's through
    :mod:`workbench.certify.lmi`, inside :meth:`problem`, :meth:`naive` and
    :meth:`solver`); :meth:`prove` never does.
    """

    #: The name (a certificate's ``"kind"`` for an :class:`LMIKind`).
    name: ClassVar[str]
    #: What a feasible point of the program proves, in words.
    certifies: ClassVar[str]

    @abc.abstractmethod
    def problem(self, *shape: int) -> Any:
        """The program of one shape, built once with cvxpy Parameters (cached per shape).

        Parameters
        ----------
        *shape : int
            The sizes that fix the program's structure.

        Returns
        -------
        object
            With a ``solve(*data)`` method that sets the parameters and solves.
        """

    @abc.abstractmethod
    def naive(self, *data: Any) -> Any:
        """Solve the same program built afresh for ``data`` (the benchmark's baseline).

        Parameters
        ----------
        *data
            What ``problem(...).solve`` takes.

        Returns
        -------
        object
            What ``problem(...).solve`` returns.
        """

    def solver(self) -> dict[str, str]:
        """The solver and interface that solve the program (default the workbench's:
        :func:`workbench.certify.lmi.solver_record`, Clarabel through cvxpy).

        Returns
        -------
        dict
            ``name`` and ``interface`` (a certificate's ``solver`` record starts with them).
        """
        from workbench.certify.lmi import solver_record

        return solver_record()

    @abc.abstractmethod
    def prove(self, family: AffineFamily, *args: Any, **kwargs: Any) -> Any:
        """Check a candidate answer against A(alpha) without a solver.

        Parameters
        ----------
        family : AffineFamily
        *args, **kwargs
            The candidate and the range it is for.

        Returns
        -------
        object
            A check result with ``ok`` and ``reasons``.
        """


class Nonexistence(LMI):
    """The dual LMI: Z_j >= 0, sum tr Z_j = 1, sum_j (V_j Z_j + Z_j V_j^T + g Z_j) >= s I.

    s > 0 proves that no P >= 0, P != 0 has V_j^T P + P V_j + g P <= 0 at the sample
    matrices (:class:`workbench.certify.lmi.NonexistenceLMI`); :meth:`prove` is
    :func:`~workbench.certify.proofs.verify_nonexistence`.
    """

    name = "no-common-lyapunov"
    certifies = ("that no common quadratic Lyapunov function with the decay rate exists at "
                 "the sample angles (so on any range containing them)")

    def problem(self, n: int, m: int) -> Any:
        """The cached :class:`~workbench.certify.lmi.NonexistenceLMI` of n states, m samples.

        Parameters
        ----------
        n, m : int

        Returns
        -------
        NonexistenceLMI
        """
        from workbench.certify.lmi import nonexistence_problem

        return nonexistence_problem(n, m)

    def naive(self, V: np.ndarray, g: float) -> Any:
        """Build the dual afresh for the samples ``V`` (m, n, n) and solve it.

        Parameters
        ----------
        V : numpy.ndarray, shape (m, n, n)
            Normalised sample matrices.
        g : float
            2 gamma, normalised.

        Returns
        -------
        tuple
            (Z, s, status) as :meth:`NonexistenceLMI.solve`.
        """
        from workbench.certify.lmi import NonexistenceLMI

        V = np.asarray(V)
        return NonexistenceLMI(V.shape[1], V.shape[0]).solve(V, g)

    def prove(self, family: AffineFamily, alpha: ArrayLike, Z: ArrayLike, gamma: float,
              scaling: ArrayLike | None = None) -> NonexistenceCheck:
        """:func:`~workbench.certify.proofs.verify_nonexistence` (see there)."""
        return verify_nonexistence(family, alpha, Z, gamma, scaling)


class LMIKind(LMI):
    """A kind of LMI certificate: the program, the proof, the file and its checker.

    A certificate of the kind states that V = x^T P x proves a property of A(alpha) on
    |alpha| <= alpha_max (for the decay rate gamma); :class:`~workbench.certify.engine.Engine`
    finds P by :meth:`problem` (``solve(V, W, R, g, kappa)`` on the normalised samples of
    :func:`workbench.certify.lmi.normalised_data`, returning an
    :class:`~workbench.certify.lmi.LMISolution`) and accepts it only when :meth:`prove`
    passes. Subclasses set :attr:`name`, :attr:`certifies`, :attr:`keys` and
    :attr:`checker`.
    """

    #: Every key of a certificate file of the kind (all required; any other is rejected).
    #: Includes :data:`ENVELOPE_KEYS`, and ``"kind"`` unless it is the format's original
    #: kind (:class:`CommonLyapunov`, whose files name none).
    keys: ClassVar[tuple[str, ...]]
    #: The class that checks a file of the kind (instantiated with the kind).
    checker: ClassVar[type[KindChecker]]
    #: The fields VALID does not vouch for (records of the search), in words.
    not_vouched: ClassVar[tuple[str, ...]] = NOT_VOUCHED
    #: The dual LMI that proves where no P exists (None: the kind states no such limit).
    dual: ClassVar[Nonexistence | None] = None

    @abc.abstractmethod
    def prove(self, family: AffineFamily, P: ArrayLike, alpha_max: float, gamma: float,
              method: str, edges: ArrayLike, scaling: ArrayLike | None = None) -> LyapunovCheck:
        """Check P against A(alpha) on |alpha| <= alpha_max without a solver.

        Parameters
        ----------
        family : AffineFamily
        P : array_like, shape (n, n)
            The candidate (original coordinates).
        alpha_max : float
            Range [rad].
        gamma : float
            Decay rate [1/s].
        method : {"polytope", "grid-chord"}
        edges : array_like, shape (C + 1,)
            Cell edges [rad].
        scaling : array_like, shape (n,), optional
            Powers of two of the scaled coordinates.

        Returns
        -------
        LyapunovCheck
        """

    @abc.abstractmethod
    def statement(self, system: str, matrix: str, alpha_max: float, gamma: float,
                  margin: float, P: ArrayLike, limit: Mapping[str, Any], *,
                  rate_of_design: float, solver_status: str = "optimal") -> str:
        """What a certificate of the kind proves, in words, from its numbers only.

        Used to write the statement and, by the checker, to re-derive it.

        Parameters
        ----------
        system : {"controller", "observer"}
        matrix : str
            ``"A_R"`` or ``"A_Ocl"``.
        alpha_max : float
            Range [rad].
        gamma : float
            Imposed decay rate [1/s].
        margin : float
            Verified extra decay rate [1/s].
        P : array_like, shape (n, n)
        limit : mapping
            What bounds the result (:attr:`workbench.certify.Certificate.limit`).
        rate_of_design : float
            |s_R| or |s_O| [1/s] (:func:`workbench.certify.text.design_rate`).
        solver_status : str
            The SDP solver's status.

        Returns
        -------
        str
        """

    @abc.abstractmethod
    def fields(self, cert: Any) -> dict[str, Any]:
        """The JSON layout of a certificate of the kind, every key of :attr:`keys` but
        ``"digest"``.

        Parameters
        ----------
        cert : Certificate
            A certified :class:`workbench.certify.Certificate` of the kind.

        Returns
        -------
        dict
        """

    def verdict(self, certificate: Mapping[str, Any], lyapunov: LyapunovCheck,
                plant: Mapping[str, float] | None) -> str:
        """The first line of a VALID check (:meth:`workbench.certify.check.CheckResult.summary`).

        Parameters
        ----------
        certificate : mapping
            The checked file.
        lyapunov : LyapunovCheck
            The checker's proof.
        plant : mapping or None
            The plant and design values of the file's parameter set.

        Returns
        -------
        str
        """
        c = certificate
        words = stability_words(c.get("system"), c.get("decay_rate"),
                                design_rate(c.get("system"), plant))
        return (f"VALID: V = x^T P x proves that the {c.get('system')} is {words}, "
                f"for every variation of alpha in |alpha| <= {c.get('alpha_max'):.6g} rad "
                f"(gamma = {c.get('gamma'):.6g}, margin {c.get('margin'):.3g}; verified "
                f"margin {lyapunov.margin:.3g}); method {c.get('method', {}).get('name')}, "
                f"checked without an SDP solver.")


class KindChecker(abc.ABC):
    """Re-derives a certificate file of one kind from its numbers, without a solver.

    :func:`workbench.certify.check.check_certificate` checks what every file has (the
    envelope: format, system, status, solver, digest, parameter set) and calls
    :meth:`parse` where the file's own fields are type-checked and :meth:`check` once
    A(alpha) is rebuilt from the file's parameters.

    Parameters
    ----------
    kind : LMIKind
        The kind whose files are checked.
    """

    def __init__(self, kind: LMIKind):
        self.kind = kind

    @abc.abstractmethod
    def parse(self, cert: Mapping[str, Any], system: str | None, fatal: list[str],
              reasons: list[str]) -> None:
        """Type-check the kind's fields; append to ``fatal`` what stops the proof.

        Parameters
        ----------
        cert : mapping
            The file.
        system : str or None
            Its system (None: not a valid one).
        fatal : list of str
            Reasons that leave nothing to prove (appended to).
        reasons : list of str
            Other reasons to reject (appended to).
        """

    @abc.abstractmethod
    def check(self, cert: Mapping[str, Any], family: AffineFamily, params: Any,
              reasons: list[str], verified: list[str]) -> LyapunovCheck:
        """Prove the file's claim on A(alpha) and compare every field with the proof.

        Parameters
        ----------
        cert : mapping
            The file (its fields passed :meth:`parse`).
        family : AffineFamily
            A(alpha) rebuilt from the file's parameter set.
        params : Parameters
            That parameter set.
        reasons, verified : list of str
            Appended to: why the file is rejected, and what was re-derived.

        Returns
        -------
        LyapunovCheck
            The proof (``checks`` are the checks a valid file lists).
        """


class LMIKinds(Mapping[str, LMIKind]):
    """An immutable mapping from a certificate's ``"kind"`` to its :class:`LMIKind`.

    Parameters
    ----------
    kinds : iterable of LMIKind
        The kinds; their names must differ.
    default : str
        The kind of a file that names none (format ``/1``: ``"common-lyapunov"``).

    Raises
    ------
    OptionError
        Two kinds of one name, a kind whose keys lack the envelope's, or an unknown default.

    Examples
    --------
    >>> sorted(KINDS), KINDS.default
    (['common-lyapunov'], 'common-lyapunov')
    """

    __slots__ = ("_kinds", "_default")

    def __init__(self, kinds: Iterable[LMIKind], default: str):
        by_name: dict[str, LMIKind] = {}
        for k in kinds:
            if not isinstance(k, LMIKind):
                raise OptionError(f"expected an LMIKind, got {k!r}")
            if k.name in by_name:
                raise OptionError(f"two LMI kinds are named {k.name!r}")
            lacking = [key for key in ENVELOPE_KEYS if key not in k.keys]
            if lacking:
                raise OptionError(f"the LMI kind {k.name!r} lacks the envelope key(s) {lacking}")
            if k.name != default and "kind" not in k.keys:
                raise OptionError(f"the LMI kind {k.name!r} must write the key 'kind' (only "
                                  f"the default kind {default!r} names none)")
            by_name[k.name] = k
        if default not in by_name:
            raise OptionError(f"default kind {default!r} is not one of {sorted(by_name)}")
        object.__setattr__(self, "_kinds", MappingProxyType(by_name))
        object.__setattr__(self, "_default", default)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("LMIKinds is immutable: use including() for another mapping")

    def __getitem__(self, name: str) -> LMIKind:
        return self._kinds[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._kinds)

    def __len__(self) -> int:
        return len(self._kinds)

    def __repr__(self) -> str:
        return f"LMIKinds({sorted(self._kinds)}, default={self._default!r})"

    @property
    def default(self) -> str:
        """The kind of a file without a ``"kind"`` key."""
        return self._default

    def including(self, *kinds: LMIKind) -> LMIKinds:
        """These kinds and ``kinds`` (a kind already held, by name and class, is kept).

        Parameters
        ----------
        *kinds : LMIKind

        Returns
        -------
        LMIKinds
            ``self`` when nothing is new, else a new mapping.

        Raises
        ------
        OptionError
            A different kind of a name already held.
        """
        new = [k for k in kinds if not (k.name in self._kinds
                                        and type(self._kinds[k.name]) is type(k))]
        if not new:
            return self
        return LMIKinds([*self._kinds.values(), *new], self._default)

    def of(self, cert: Mapping[str, Any]) -> tuple[LMIKind | None, str | None]:
        """The kind of a certificate file, or why it has none known.

        Parameters
        ----------
        cert : mapping

        Returns
        -------
        (LMIKind or None, str or None)
            The kind and None, or None and the reason.
        """
        name = cert.get("kind", self._default)
        if not isinstance(name, str) or name not in self._kinds:
            return None, (f"kind {name!r} is not a kind of LMI the checker knows "
                          f"({sorted(self._kinds)})")
        return self._kinds[name], None


# ----------------------------------------------------------------- common Lyapunov
class CommonLyapunovChecker(KindChecker):
    """The checker of :class:`CommonLyapunov` files: P > 0 and the inequality on the range
    by the stated method, then every descriptive field against what was proven (the
    method, margin, decay rate, cond(P), the checks run, the limit and its dual proofs,
    the statement word for word)."""

    def parse(self, cert: Mapping[str, Any], system: str | None, fatal: list[str],
              reasons: list[str]) -> None:
        """Type-check alpha_max, gamma, P, margin and method (see :meth:`KindChecker.parse`)."""
        a_max = cert.get("alpha_max")
        if not is_finite_number(a_max):
            fatal.append(f"alpha_max must be a finite number, got {a_max!r}")
        elif not 0 < a_max < math.pi / 2:
            fatal.append(f"alpha_max = {a_max!r} rad must lie in (0, pi/2)")
        elif "alpha_max_deg" in cert and not rel_close(cert["alpha_max_deg"],
                                                       math.degrees(a_max), 1e-12):
            reasons.append(f"alpha_max_deg = {cert['alpha_max_deg']!r} is not degrees(alpha_max) "
                           f"= {math.degrees(a_max)!r}")
        gamma = cert.get("gamma")
        if not is_finite_number(gamma) or gamma < 0:
            fatal.append(f"gamma must be a finite number >= 0, got {gamma!r}")
        P = cert.get("P")
        n = len(SYSTEMS[system][1]) if system else None
        if not (isinstance(P, list) and all(isinstance(r, list) for r in P)
                and all(is_finite_number(v) for r in P for v in r)):
            fatal.append("P must be a nested list of finite numbers")
        elif n is not None and (len(P) != n or any(len(r) != n for r in P)):
            fatal.append(f"P must be {n}x{n} for the {system}, got {len(P)} rows")
        margin = cert.get("margin")
        if "margin" in cert and not is_finite_number(margin):
            fatal.append(f"margin must be a finite number [1/s], got {margin!r}")
        if "margin_units" in cert and cert["margin_units"] != "1/s":
            reasons.append(f"margin_units {cert['margin_units']!r} is not '1/s'")
        method = cert.get("method")
        if not isinstance(method, dict):
            fatal.append(f"method must be an object with name, grid and scaling, got {method!r}")
            return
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
            if not (isinstance(v, list) and v and all(is_finite_number(x) for x in v)):
                fatal.append(f"method.{key} must be a non-empty list of numbers, got "
                             f"{str(v)[:80]}")
            elif key == "grid" and len(v) > MAX_CHECK_CELLS + 1:
                fatal.append(f"method.grid has {len(v) - 1} cells, more than the "
                             f"{MAX_CHECK_CELLS} the checker takes (certify writes at most "
                             f"8192)")

    def check(self, cert: Mapping[str, Any], family: AffineFamily, params: Any,
              reasons: list[str], verified: list[str]) -> LyapunovCheck:
        """Prove P on the range, then compare every field (see :meth:`KindChecker.check`)."""
        a_max, gamma, method = float(cert["alpha_max"]), float(cert["gamma"]), cert["method"]
        Pa = np.array(cert["P"], dtype=float)
        lyap = self.kind.prove(family, Pa, a_max, gamma, method["name"], method["grid"],
                               method["scaling"])
        reasons.extend(lyap.reasons)
        if lyap.ok:
            verified.append(f"P > 0 and A^T P + P A + 2 gamma P < 0 on |alpha| <= "
                            f"{cert['alpha_max']!r} rad by the {method['name']} method on "
                            f"{len(method['grid']) - 1} cells, A(alpha) rebuilt from the "
                            f"parameters (gamma = {cert['gamma']!r} 1/s, verified margin "
                            f"{lyap.margin:.6g} 1/s)")
        self.check_method(method, family, reasons, verified)
        self.check_margin(cert, gamma, lyap, reasons, verified)
        self.check_cond(cert, Pa, reasons, verified)
        self.check_checks(cert, lyap, reasons, verified)
        limit = cert.get("limit", {})
        if not isinstance(limit, Mapping):
            reasons.append(f"limit must be an object, got {limit!r}")
            return lyap
        n0 = len(reasons)
        self.check_limit(cert, limit, family, Pa, a_max, gamma, method, lyap, reasons, verified)
        margin = cert.get("margin")
        if len(reasons) == n0 and lyap.ok and is_finite_number(margin) and "statement" in cert:
            self.check_statement(cert, Pa, a_max, gamma, float(margin), limit,
                                 design_rate(cert["system"], params.design), reasons, verified)
        return lyap

    def check_method(self, method: Mapping[str, Any], family: AffineFamily,
                     reasons: list[str], verified: list[str]) -> None:
        """method.cells, description, monomials, tolerance and symmetry are the method's."""
        n0 = len(reasons)
        name = method["name"]
        if method.get("cells", len(method["grid"]) - 1) != len(method["grid"]) - 1:
            reasons.append(f"method.cells = {method.get('cells')!r} but the grid has "
                           f"{len(method['grid']) - 1} cells")
        if "description" in method and method["description"] != METHOD_TEXT.get(name):
            reasons.append(f"method.description is not the text of the {name} method")
        if "monomials" in method and method["monomials"] != [list(m) for m in family.monomials]:
            reasons.append(f"method.monomials {method['monomials']!r} are not the family's "
                           f"{[list(m) for m in family.monomials]}")
        if "tolerance_rel" in method and method["tolerance_rel"] != TOL_REL:
            reasons.append(f"method.tolerance_rel {method['tolerance_rel']!r} is not the "
                           f"checker's {TOL_REL!r}")
        if "symmetry" in method and method["symmetry"] != SYMMETRY_TEXT:
            reasons.append("method.symmetry is not the workbench's text")
        if len(reasons) == n0:
            verified.append("method: cells = grid size, description, monomials, tolerance and "
                            "symmetry are those of the method that was checked")

    def check_margin(self, cert: Mapping[str, Any], gamma: float, lyap: LyapunovCheck,
                     reasons: list[str], verified: list[str]) -> None:
        """The margin is at most the verified one; decay_rate = gamma + margin."""
        margin = cert.get("margin")
        if not (lyap.ok and is_finite_number(margin)):
            return
        n1 = len(reasons)
        if margin > lyap.margin * (1 + 1e-6) + 1e-12:
            reasons.append(f"claimed margin {margin!r} 1/s exceeds the verified {lyap.margin!r}")
        if "decay_rate" in cert and not rel_close(cert["decay_rate"], gamma + margin, 1e-12):
            reasons.append(f"decay_rate = {cert['decay_rate']!r} 1/s is not gamma + margin = "
                           f"{gamma + margin!r}")
        if len(reasons) == n1:
            verified.append(f"margin {margin:.6g} <= verified margin, decay_rate = gamma + margin "
                            f"= {gamma + margin:.6g} 1/s")

    def check_cond(self, cert: Mapping[str, Any], Pa: np.ndarray, reasons: list[str],
                   verified: list[str]) -> None:
        """cond_P is the condition number of P."""
        lam = np.linalg.eigvalsh(Pa)
        cond = float(lam[-1] / lam[0]) if lam[0] > 0 else math.inf
        if "cond_P" in cert:
            if rel_close(cert["cond_P"], cond, 1e-6):
                verified.append(f"cond_P = {cond:.6g} (eigenvalues of P)")
            else:
                reasons.append(f"cond_P = {cert['cond_P']!r} is not cond(P) = {cond!r}")

    def check_checks(self, cert: Mapping[str, Any], lyap: LyapunovCheck, reasons: list[str],
                     verified: list[str]) -> None:
        """The file lists the checks the checker ran, with their outcomes."""
        checks = cert.get("checks")
        mine = [(c["name"], c["passed"]) for c in lyap.checks]
        if not isinstance(checks, list) or not all(isinstance(c, Mapping) for c in checks):
            reasons.append(f"checks must be a list of objects, got {checks!r}")
            return
        theirs = [(c.get("name"), c.get("passed")) for c in checks]
        if theirs != mine:
            reasons.append(f"checks {theirs!r} are not the checks the checker ran ({mine!r})")
        elif any(not isinstance(c.get("detail"), str) or set(c) != {"name", "passed", "detail"}
                 for c in checks):
            reasons.append("checks entries must hold exactly name, passed and a detail text")
        else:
            verified.append(f"checks: the same {len(mine)} checks, all passed, as the checker's")

    def check_limit(self, cert: Mapping[str, Any], limit: Mapping[str, Any],
                    family: AffineFamily, Pa: np.ndarray, a_max: float, gamma: float,
                    method: Mapping[str, Any], lyap: LyapunovCheck, reasons: list[str],
                    verified: list[str]) -> None:
        """The limit's keys and values, its words bound to P, and its dual proofs."""
        bad = sorted(str(k) for k in limit if k not in LIMIT_KEYS)
        if bad:
            reasons.append(f"unknown key(s) in limit: {bad}")
        if limit.get("limited_by") not in (None,) + LIMITED_BY:
            reasons.append(f"limit.limited_by {limit.get('limited_by')!r} is not one of "
                           f"{list(LIMITED_BY)}")
        if "kappa" in limit and not (is_finite_number(limit["kappa"]) and limit["kappa"] > 1):
            reasons.append(f"limit.kappa must be a number > 1, got {limit['kappa']!r}")
        else:
            self.check_limit_words(cert, limit, Pa, a_max, method, lyap, reasons, verified)
        for key in ("tolerance",):
            if key in limit and not (is_finite_number(limit[key]) and limit[key] > 0):
                reasons.append(f"limit.{key} must be a positive number, got {limit[key]!r}")
        br = limit.get("bisection_bracket")
        if br is not None and not (isinstance(br, list) and len(br) == 2
                                   and all(map(is_finite_number, br))):
            reasons.append(f"limit.bisection_bracket must be two numbers, got {br!r}")
        if "frozen_alpha_bound" in limit:
            fb = frozen_alpha_bound(family, a_max)
            if rel_close(limit["frozen_alpha_bound"], fb, 1e-9):
                verified.append(f"limit.frozen_alpha_bound = {fb:.6g} 1/s (eigenvalues of A on "
                                f"the range)")
            else:
                reasons.append(f"limit.frozen_alpha_bound = {limit['frozen_alpha_bound']!r} is "
                               f"not the recomputed {fb!r}")
        an = limit.get("alpha_nonexistence")
        if an is not None:
            if not (is_finite_number(an) and a_max < an < math.pi / 2):
                reasons.append(f"limit.alpha_nonexistence = {an!r} must be a number in "
                               f"(alpha_max, pi/2) = ({a_max!r}, pi/2)")
            elif self.check_dual(family, limit.get("alpha_nonexistence_proof"),
                                 "alpha_nonexistence", float(an), gamma, reasons):
                verified.append(f"limit.alpha_nonexistence = {an:.6g} rad: the stored dual "
                                f"certificate proves no common P for |alpha| <= {an:.6g}")
        elif "alpha_nonexistence_proof" in limit:
            reasons.append("limit.alpha_nonexistence_proof without limit.alpha_nonexistence")
        gn = limit.get("gamma_nonexistence")
        margin = cert.get("margin")
        if gn is not None:
            rate = gamma + (margin if is_finite_number(margin) else 0.0)
            if not (is_finite_number(gn) and gn > rate):
                reasons.append(f"limit.gamma_nonexistence = {gn!r} must be a number above the "
                               f"certified decay rate {rate!r}")
            elif self.check_dual(family, limit.get("gamma_nonexistence_proof"),
                                 "gamma_nonexistence", a_max, -math.inf, reasons):
                g = limit["gamma_nonexistence_proof"]["gamma"]
                if g > gn * (1 + 1e-12):
                    reasons.append(f"limit.gamma_nonexistence_proof is for gamma {g!r} > the "
                                   f"claimed {gn!r}")
                else:
                    verified.append(f"limit.gamma_nonexistence = {gn:.6g} 1/s: the stored dual "
                                    f"certificate proves no common P with that decay rate")
        elif "gamma_nonexistence_proof" in limit:
            reasons.append("limit.gamma_nonexistence_proof without limit.gamma_nonexistence")

    def check_limit_words(self, cert: Mapping[str, Any], limit: Mapping[str, Any],
                          Pa: np.ndarray, a_max: float, method: Mapping[str, Any],
                          lyap: LyapunovCheck, reasons: list[str], verified: list[str]) -> None:
        """Bind ``limit.limited_by`` and ``limit.kappa``, which the statement puts in words,
        to what the checker verifies: cond(D P D) <= kappa (the search's bound, within 1 %);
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
                               f"certified P: the search's bound cond(D P D) <= kappa did not "
                               f"hold")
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

    def check_dual(self, family: AffineFamily, proof: Any, name: str, a_top: float,
                   gamma_min: float, reasons: list[str]) -> bool:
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
        n = family.n
        m_, _ = np.frexp(sc) if sc.shape == (n,) else (None, None)
        if not (al.ndim == 1 and al.size >= 1 and np.all(np.isfinite(al)) and is_finite_number(g)
                and sc.shape == (n,) and np.all(sc > 0) and np.all(m_ == 0.5)):
            reasons.append(f"limit.{name}_proof is malformed (alpha a list of angles, gamma a "
                           f"number, scaling {n} powers of two)")
            return False
        if not (np.all(al >= 0) and np.all(al <= a_top) and g >= gamma_min):
            reasons.append(f"limit.{name}_proof is for angles in [{al.min():.6g}, "
                           f"{al.max():.6g}] rad and gamma {g!r}; the claim needs angles in "
                           f"[0, {a_top!r}] and gamma >= {gamma_min!r}")
            return False
        dual = self.kind.dual or Nonexistence()
        res = dual.prove(family, al, Z, float(g), sc)
        if not res.ok:
            reasons.append(f"limit.{name}: the dual certificate does not verify: "
                           + "; ".join(res.reasons))
        return res.ok

    def check_statement(self, cert: Mapping[str, Any], Pa: np.ndarray, a_max: float,
                        gamma: float, margin: float, limit: Mapping[str, Any],
                        rate_of_design: float, reasons: list[str], verified: list[str]) -> None:
        """The statement is the kind's, re-derived from the verified values word for word."""
        want = self.kind.statement(cert["system"], SYSTEMS[cert["system"]][0], a_max, gamma,
                                   margin, Pa, limit, rate_of_design=rate_of_design,
                                   solver_status=solver_status(cert))
        if cert["statement"] != want:
            reasons.append("statement is not the statement re-derived from the verified values: "
                           f"expected {want!r}")
        else:
            verified.append("statement: re-derived word for word from the verified values "
                            "(range, decay rate, overshoot bound sqrt(cond P), dual limits)")


class CommonLyapunov(LMIKind):
    """A common quadratic Lyapunov function: the paper's (18) and (30), any decay rate.

    max t s.t. I <= P <= kappa I, -(W_k^T P + P W_k) <= tau_k I, tau >= 0,
    V_j^T P + P V_j + g P + (R_j . tau) I <= -t I
    (:class:`workbench.certify.lmi.LyapunovLMI`); the candidate is proven by
    :func:`~workbench.certify.proofs.verify_lyapunov`, the limits by :class:`Nonexistence`.
    Its files are those of format ``/1`` (no ``"kind"`` key).
    """

    name = "common-lyapunov"
    certifies = ("V = x^T P x is a common quadratic Lyapunov function of A(alpha) on "
                 "|alpha| <= alpha_max: A^T P + P A <= -2 (gamma + margin) P for every alpha "
                 "there, so the decay rate gamma + margin for arbitrary (also fast) variation "
                 "of alpha in the range")
    keys = KNOWN_KEYS
    checker = CommonLyapunovChecker
    dual = Nonexistence()

    def problem(self, n: int, m: int, K: int) -> Any:
        """The cached :class:`~workbench.certify.lmi.LyapunovLMI` of a shape.

        Parameters
        ----------
        n, m, K : int
            States, sample matrices, monomials (remainder terms).

        Returns
        -------
        LyapunovLMI
        """
        from workbench.certify.lmi import lyapunov_problem

        return lyapunov_problem(n, m, K)

    def naive(self, V: np.ndarray, W: np.ndarray, R: np.ndarray, g: float,
              kappa: float) -> Any:
        """:func:`~workbench.certify.lmi.solve_lmi_naive` (the same program from constants)."""
        from workbench.certify.lmi import solve_lmi_naive

        return solve_lmi_naive(V, W, R, g, kappa)

    def prove(self, family: AffineFamily, P: ArrayLike, alpha_max: float, gamma: float,
              method: str, edges: ArrayLike, scaling: ArrayLike | None = None) -> LyapunovCheck:
        """:func:`~workbench.certify.proofs.verify_lyapunov` (see there)."""
        return verify_lyapunov(family, P, alpha_max, gamma, method, edges, scaling)

    def statement(self, system: str, matrix: str, alpha_max: float, gamma: float,
                  margin: float, P: ArrayLike, limit: Mapping[str, Any], *,
                  rate_of_design: float, solver_status: str = "optimal") -> str:
        """:func:`~workbench.certify.text.certified_statement` (see there)."""
        return certified_statement(system, matrix, alpha_max, gamma, margin, P, limit,
                                   rate_of_design=rate_of_design, solver_status=solver_status)

    def fields(self, cert: Any) -> dict[str, Any]:
        """The layout of format ``/1`` (see :meth:`LMIKind.fields`)."""
        return {
            "format": CERTIFICATE_FORMAT,
            "system": cert.system,
            "matrix": cert.matrix,
            "states": list(cert.states),
            "alpha_max": float(cert.alpha_max),
            "alpha_max_deg": math.degrees(cert.alpha_max),
            "P": [[float(v) for v in row] for row in cert.P],
            "gamma": float(cert.gamma),
            "margin": float(cert.margin),
            "margin_units": "1/s",
            "decay_rate": float(cert.gamma + cert.margin),
            "cond_P": float(cert.cond_P),
            "statement": cert.statement,
            "method": to_jsonable(cert.method_details) | {"name": cert.method},
            "solver": to_jsonable(cert.solver),
            "status": cert.status,
            "checks": to_jsonable(cert.checks),
            "limit": to_jsonable(cert.limit),
            "params": cert.params.to_mapping(),
            "params_digest": cert.params.digest(uncertainty=False),
            "timestamp": cert.timestamp,
            "workbench_version": cert.workbench_version,
        }


def solver_status(cert: Mapping[str, Any]) -> str:
    """The solver status a file records (its statement must state it when inaccurate).

    Parameters
    ----------
    cert : mapping

    Returns
    -------
    str
        ``solver.status``, or ``"optimal"`` when the file has none.
    """
    solver = cert.get("solver")
    return solver["status"] if isinstance(solver, Mapping) and isinstance(
        solver.get("status"), str) else "optimal"


#: The common-Lyapunov kind (the default of :data:`KINDS`).
COMMON_LYAPUNOV = CommonLyapunov()
#: The kinds of LMI the checker knows: the immutable mapping it dispatches on.
KINDS = LMIKinds([COMMON_LYAPUNOV], default=CommonLyapunov.name)


__all__ = ["CERTIFICATE_FORMAT", "COMMON_LYAPUNOV", "CommonLyapunov", "CommonLyapunovChecker",
           "DOMAIN_SLACK", "ENVELOPE_KEYS", "KAPPA_ACTIVE", "KINDS", "KNOWN_KEYS", "KindChecker",
           "LIMITED_BY", "LIMIT_KEYS", "LMI", "LMIKind", "LMIKinds", "MAX_CHECK_CELLS",
           "METHOD_KEYS", "NOT_VOUCHED", "Nonexistence", "REQUIRED_KEYS", "solver_status"]
