"""The LMI interface of the certificates (issue 29, part 5): a new kind of LMI is one class
plus its checker, the engine searches with it, the checker dispatches on the file's kind."""

from __future__ import annotations

import copy
import math
import warnings

import cvxpy as cp
import numpy as np
import pytest

from workbench.certify import certify, check_certificate
from workbench.certify.check import canonical_digest
from workbench.certify.engine import Engine
from workbench.certify.family import system_family
from workbench.certify.lmi import LMISolution
from workbench.certify.lmi_kinds import (
    COMMON_LYAPUNOV, KINDS, KNOWN_KEYS, CommonLyapunov, CommonLyapunovChecker, LMIKinds,
)
from workbench.certify.proofs import is_finite_number, rel_close
from workbench.errors import OptionError
from workbench.model.params import Parameters

#: The strict margin the new program imposes (normalised coordinates).
EPS = 1e-3


# ----------------------------------------------------------------- a new kind of LMI
class _MinOvershootProgram:
    """min k s.t. I <= P <= k I, k <= kappa, V_j^T P + P V_j + g P + (R_j . tau) I <= -EPS I,
    -(W_k^T P + P W_k) <= tau_k I: the common P with the smallest cond(D P D)."""

    def __init__(self, n: int, m: int, K: int):
        I = np.eye(n)
        self.V = [cp.Parameter((n, n)) for _ in range(m)]
        self.W = [cp.Parameter((n, n)) for _ in range(K)]
        self.R = cp.Parameter((m, K), nonneg=True) if K else None
        self.g = cp.Parameter(nonneg=True)
        self.kappa = cp.Parameter(pos=True)
        self.P = cp.Variable((n, n), symmetric=True)
        k = cp.Variable()
        cons = [self.P >> I, self.P << k * I, k <= self.kappa]
        if K:
            tau = cp.Variable(K, nonneg=True)
            cons += [-(W.T @ self.P + self.P @ W) << tau[j] * I for j, W in enumerate(self.W)]
        for j, V in enumerate(self.V):
            lhs = V.T @ self.P + self.P @ V + self.g * self.P
            if K:
                lhs = lhs + (self.R[j] @ tau) * I
            cons.append(lhs << -EPS * I)
        self.problem = cp.Problem(cp.Minimize(k), cons)

    def solve(self, V, W, R, g, kappa) -> LMISolution:
        for par, val in zip(self.V, V):
            par.value = val
        for par, val in zip(self.W, W):
            par.value = val
        if self.R is not None:
            self.R.value = np.asarray(R)
        self.g.value, self.kappa.value = float(g), float(kappa)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.problem.solve(solver=cp.CLARABEL, warm_start=False)
        if self.P.value is None:
            return LMISolution(None, None, str(self.problem.status), "no point")
        P = np.asarray(self.P.value, dtype=float)
        return LMISolution((P + P.T) / 2, EPS, str(self.problem.status))


class MinOvershootChecker(CommonLyapunovChecker):
    """Also re-derives ``overshoot_bound`` = sqrt(cond P) from the file's P."""

    def parse(self, cert, system, fatal, reasons):
        super().parse(cert, system, fatal, reasons)
        if not is_finite_number(cert.get("overshoot_bound")):
            fatal.append(f"overshoot_bound must be a number, got {cert.get('overshoot_bound')!r}")

    def check(self, cert, family, params, reasons, verified):
        lyap = super().check(cert, family, params, reasons, verified)
        lam = np.linalg.eigvalsh(np.array(cert["P"], dtype=float))
        want = math.sqrt(lam[-1] / lam[0]) if lam[0] > 0 else math.inf
        if rel_close(cert["overshoot_bound"], want, 1e-9):
            verified.append(f"overshoot_bound = sqrt(cond P) = {want:.6g}")
        else:
            reasons.append(f"overshoot_bound {cert['overshoot_bound']!r} is not sqrt(cond P) "
                           f"= {want!r}")
        return lyap


class MinOvershoot(CommonLyapunov):
    """A common quadratic Lyapunov function with the smallest overshoot bound the LMI finds."""

    name = "min-overshoot-lyapunov"
    certifies = "a common quadratic Lyapunov function and its overshoot bound sqrt(cond P)"
    keys = ("kind", "overshoot_bound") + KNOWN_KEYS
    checker = MinOvershootChecker
    dual = None

    def __init__(self):
        self.built: dict[tuple[int, int, int], _MinOvershootProgram] = {}

    def problem(self, n, m, K):
        if (n, m, K) not in self.built:
            self.built[(n, m, K)] = _MinOvershootProgram(n, m, K)
        return self.built[(n, m, K)]

    def naive(self, V, W, R, g, kappa):
        return _MinOvershootProgram(V.shape[1], V.shape[0], W.shape[0]).solve(V, W, R, g, kappa)

    def statement(self, system, matrix, alpha_max, gamma, margin, P, limit, *,
                  rate_of_design, solver_status="optimal"):
        return "Smallest overshoot: " + super().statement(
            system, matrix, alpha_max, gamma, margin, P, limit,
            rate_of_design=rate_of_design, solver_status=solver_status)

    def fields(self, cert):
        return {"kind": self.name, **super().fields(cert),
                "overshoot_bound": math.sqrt(cert.cond_P)}


# ----------------------------------------------------------------- the tests
def _cond_scaled(c):
    d = np.asarray(c.method_details["scaling"])
    lam = np.linalg.eigvalsh(c.P * d[:, None] * d[None, :])
    return lam[-1] / lam[0]


def _redigest(d):
    d["digest"] = canonical_digest(d)
    return d


@pytest.fixture(scope="module")
def kind():
    return MinOvershoot()


@pytest.fixture(scope="module")
def common():
    c = certify("observer", alpha_max=1.0, gamma=1.0, prove_limit=False)
    assert c.ok, c.statement
    return c


@pytest.fixture(scope="module")
def cert(kind):
    c = certify("observer", alpha_max=1.0, gamma=1.0, prove_limit=False, kind=kind)
    assert c.ok, c.statement
    return c


def test_a_new_kind_certifies_through_the_engine(kind, cert, common):
    assert cert.kind is kind and cert.statement.startswith("Smallest overshoot: V = x^T P x")
    assert list(kind.built) == [(5, 2, 0)]      # observer: 5 states, polytope, 2 corners
    program = kind.built[(5, 2, 0)]
    engine = Engine(system_family("observer", Parameters.default()), kind=kind)
    at = engine.attempt(0.8, 1.0)
    assert at.certified and kind.built[(5, 2, 0)] is program          # built once, re-solved
    assert engine.nonexistence(1.5, 0.0) is False and engine.solves == 1   # it has no dual
    # it is a different program: its P is better conditioned (in the scaled coordinates it
    # minimises over) than the common-Lyapunov one's
    assert _cond_scaled(cert) < 0.5 * _cond_scaled(common)


def test_the_checker_dispatches_on_the_kind(kind, cert, tmp_path):
    d = cert.to_dict()
    assert d["kind"] == kind.name and set(d) == set(kind.keys)
    res = check_certificate(copy.deepcopy(d), kinds=KINDS.including(kind))
    assert res.ok, res.reasons
    assert res.kind is kind and res.summary().startswith("VALID")
    assert any(v.startswith("overshoot_bound = sqrt(cond P)") for v in res.verified)
    assert any(v.startswith("statement: re-derived word for word") for v in res.verified)
    path = cert.write(tmp_path / "c.json")                     # write checks it as well
    assert check_certificate(path, kinds=KINDS.including(kind)).ok
    # the default kinds do not know it
    res = check_certificate(path)
    assert not res.ok and res.reasons == [
        f"kind {kind.name!r} is not a kind of LMI the checker knows (['common-lyapunov'])"]


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.__setitem__("overshoot_bound", d["overshoot_bound"] / 2), "overshoot_bound"),
    (lambda d: d.__setitem__("statement", d["statement"].removeprefix("Smallest overshoot: ")),
     "statement is not the statement re-derived"),
    (lambda d: d["P"][0].__setitem__(0, d["P"][0][0] * 1.5), "Lyapunov inequality"),
    (lambda d: d.__setitem__("alpha_max", 1.2), "range covered"),
    (lambda d: d.pop("overshoot_bound"), r"missing key\(s\) \['overshoot_bound'\]"),
    (lambda d: d.pop("kind"), r"unknown key\(s\) \['overshoot_bound'\]"),   # common-Lyapunov
    (lambda d: d.__setitem__("kind", "common-lyapunov"), "unknown key"),
])
def test_a_tampered_certificate_of_the_new_kind_is_rejected(kind, cert, edit, match):
    d = cert.to_dict()
    edit(d)
    res = check_certificate(_redigest(d), kinds=KINDS.including(kind))
    assert not res.ok
    assert any(__import__("re").search(match, r) for r in res.reasons), res.reasons
    assert res.summary().startswith("REJECTED")


def test_the_common_lyapunov_certificate_names_no_kind(common):
    assert KINDS.default == COMMON_LYAPUNOV.name and KINDS[KINDS.default] is COMMON_LYAPUNOV
    assert "kind" not in COMMON_LYAPUNOV.keys          # the files of format /1
    d = common.to_dict()
    assert common.kind is COMMON_LYAPUNOV and set(d) == set(KNOWN_KEYS)
    res = check_certificate(d)
    assert res.ok and res.kind is COMMON_LYAPUNOV


def test_the_kinds_are_an_immutable_mapping(kind):
    more = KINDS.including(kind)
    assert sorted(more) == ["common-lyapunov", kind.name] and sorted(KINDS) == ["common-lyapunov"]
    assert KINDS.including(COMMON_LYAPUNOV) is KINDS
    with pytest.raises(AttributeError, match="immutable"):
        KINDS.default = kind.name
    with pytest.raises(TypeError):
        KINDS._kinds[kind.name] = kind                   # a read-only mapping inside
    with pytest.raises(OptionError, match="two LMI kinds are named 'common-lyapunov'"):
        LMIKinds([COMMON_LYAPUNOV, CommonLyapunov()], default="common-lyapunov")
    with pytest.raises(OptionError, match="must write the key 'kind'"):
        LMIKinds([COMMON_LYAPUNOV, type("Nameless", (MinOvershoot,), {"keys": KNOWN_KEYS,
                                                                      "name": "x"})()],
                 default="common-lyapunov")
    with pytest.raises(OptionError, match="default kind 'nope'"):
        LMIKinds([COMMON_LYAPUNOV], default="nope")
    with pytest.raises(OptionError, match="kind must be an LMIKind"):
        Engine(system_family("observer", Parameters.default()), kind="common-lyapunov")


def test_only_certify_lmi_imports_cvxpy():
    """The kinds reach cvxpy through workbench.certify.lmi, so the checker runs without it."""
    import ast
    from pathlib import Path

    import workbench

    root = Path(workbench.__file__).parent
    importers = set()
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] == "cvxpy" for n in names):
                importers.add(path.relative_to(root).as_posix())
    assert importers == {"certify/lmi.py"}
