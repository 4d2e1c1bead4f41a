"""Stability certificates (issue 3): proofs between grid points, LMIs, independent checks."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from workbench.certify import (
    certify, check_certificate, make_family, paper_claim_check, plot_certificate, plot_lyapunov,
    system_family, verify_lyapunov,
)
from workbench.certify.engine import Bracket, Engine, bisect
from workbench.certify.check import canonical_digest
from workbench.certify.family import (
    chord_error_bounds, curvature_class, monotonicity, theta_box, theta_second_derivative,
    theta_values,
)
from workbench.files import save_figure
from workbench.commands import main
from workbench.errors import DomainError, InputTypeError, OptionError
from workbench.status import CertificateStatus, LimitedBy

CONTROLLER_MONOMIALS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (1, -1)]
ALL_MONOMIALS = CONTROLLER_MONOMIALS + [(0, 1)]
S = np.array([[0.0, 1.0], [-1.0, 0.0]])          # skew: x^T S x = 0
T = np.array([[1.0, 2.0], [0.5, 1.5]])
Ti = np.linalg.inv(T)


def _known_range_family():
    """A(alpha) = T diag(theta - 2, 2 theta - 5) T^-1, theta = 1/cos(alpha).

    Hurwitz iff theta < 2, i.e. |alpha| < pi/3; P = T^-T T^-1 is common on any smaller
    range, with decay rate 2 - 1/cos(alpha_max).
    """
    A0 = T @ np.diag([-2.0, -5.0]) @ Ti
    A1 = T @ np.diag([1.0, 2.0]) @ Ti
    return make_family(A0, [A1], [(0, -1)], name="known-range")


@pytest.fixture(scope="module")
def controller_cert():
    """A controller certificate well inside the range (one solve)."""
    cert = certify("controller", alpha_max=0.6, gamma=0.0, prove_limit=False)
    assert cert.ok, cert.statement
    return cert


@pytest.fixture(scope="module")
def observer_cert():
    cert = certify("observer", alpha_max=1.0, gamma=1.0, prove_limit=False)
    assert cert.ok, cert.statement
    return cert


# ------------------------------------------------------------ the proofs' ingredients
def test_monotonicity_claims_hold_on_a_dense_grid():
    a = np.linspace(0.0, 1.55, 4001)
    for i, j in ALL_MONOMIALS + [(1, 0), (0, -2), (2, -2)]:
        th = theta_values([(i, j)], a)[:, 0]
        sgn = monotonicity(i, j)
        assert sgn != 0
        assert np.all(sgn * np.diff(th) >= -1e-14), (i, j)


def test_curvature_classes_hold_on_a_dense_grid():
    a = np.linspace(0.0, 1.5, 3001)
    for i, j in ALL_MONOMIALS:
        sgn, where = curvature_class(i, j)
        dd = theta_second_derivative([(i, j)], a)[:, 0]
        assert np.all(sgn * dd >= -1e-9), (i, j)             # convex (+1) / concave (-1)
        if where == "right":
            assert np.all(np.diff(np.abs(dd)) >= -1e-9), (i, j)


def test_curvature_bound_refuses_unproven_monomial():
    with pytest.raises(OptionError, match="si\\^2 cos\\^-1"):
        curvature_class(2, -1)


def test_chord_error_bounds_enclose_the_actual_chord_error():
    edges = np.linspace(0.0, 1.4, 15)
    ebar, sign = chord_error_bounds(ALL_MONOMIALS, edges)
    for c in range(edges.size - 1):
        l, u = edges[c], edges[c + 1]
        a = np.linspace(l, u, 201)
        s = (a - l) / (u - l)
        th = theta_values(ALL_MONOMIALS, a)
        chord = (1 - s)[:, None] * th[0] + s[:, None] * th[-1]
        err = (sign * (chord - th)).T                         # >= 0 by convexity
        assert np.all(err >= -1e-13)
        assert np.all(err.max(axis=1) <= ebar[c] * (1 + 1e-9))
        # and the bound is not absurdly loose
        assert np.all(ebar[c] <= 20 * np.maximum(err.max(axis=1), 1e-12))


def test_theta_box_encloses_theta_on_each_cell():
    edges = np.linspace(0.0, 1.5, 9)
    lo, hi = theta_box(ALL_MONOMIALS + [(2, -1)], edges)      # (2, -1): interval arithmetic
    for c in range(edges.size - 1):
        th = theta_values(ALL_MONOMIALS + [(2, -1)], np.linspace(edges[c], edges[c + 1], 301))
        assert np.all(th >= lo[c]) and np.all(th <= hi[c])


def test_decomposition_reproduces_the_exported_casadi_functions(params):
    for system in ("controller", "observer"):
        fam = system_family(system, params)
        a = np.linspace(-1.5, 1.5, 123)
        np.testing.assert_allclose(fam.affine(a), fam.evaluate(a), rtol=1e-12, atol=1e-9)
    assert list(system_family("controller", params).monomials) == CONTROLLER_MONOMIALS
    assert list(system_family("observer", params).monomials) == [(0, 1)]


# ------------------------------------------------------------ P = I and known answers
def test_identity_check_on_a_constant_stable_matrix():
    # A + A^T = diag(-2, -6) <= -2 I: P = I proves decay rate exactly 1 + 0 (margin 1)
    fam = make_family([[-1.0, 2.0], [-2.0, -3.0]])
    chk = verify_lyapunov(fam, np.eye(2), 0.5, 0.0, "grid-chord", np.linspace(0, 0.5, 5))
    assert chk.ok
    np.testing.assert_allclose(chk.margin, 1.0, rtol=1e-6)
    # non-normal: lambda_max(A + A^T) = -2 + 4 = 2 > 0, P = I fails although A is Hurwitz
    fam = make_family([[-1.0, 4.0], [0.0, -1.0]])
    chk = verify_lyapunov(fam, np.eye(2), 0.5, 0.0, "polytope", [0.0, 0.5])
    assert not chk.ok
    np.testing.assert_allclose(chk.bound, 2.0, rtol=1e-6)
    assert any("Lyapunov inequality" in r for r in chk.reasons)


def test_identity_is_common_for_a_skew_perturbed_family():
    # A(alpha) = -I + (1/cos(alpha) - 1) S: A + A^T = -2 I for every alpha
    fam = make_family(-np.eye(2) - S, [S], [(0, -1)])
    for method, edges in (("polytope", [0.0, 1.2]), ("grid-chord", np.linspace(0, 1.2, 33))):
        chk = verify_lyapunov(fam, np.eye(2), 1.2, 0.0, method, edges)
        assert chk.ok, chk.reasons
        np.testing.assert_allclose(chk.margin, 1.0, rtol=1e-6)
    # the largest decay rate is exactly 1 (eigenvalues -1 +- i theta)
    best, _last, limit = Engine(fam, method="grid-chord", cells=8).decay_rate(1.2)
    assert 1.0 - 2e-3 <= best.gamma <= 1.0
    np.testing.assert_allclose(limit["frozen_alpha_bound"], 1.0, rtol=1e-9)


@pytest.mark.parametrize("method", ["polytope", "grid-chord"])
def test_maximal_range_of_a_family_with_known_answer(method):
    fam = _known_range_family()
    best, _last, limit = Engine(fam, method=method, cells=16).maximal_range(0.0)
    assert math.pi / 3 - 5e-3 <= best.alpha_max < math.pi / 3
    assert best.status is CertificateStatus.CERTIFIED and type(limit["limited_by"]) is LimitedBy
    assert best.check.ok
    # The dual certificate excludes every P >= 0, P != 0 with A^T P + P A <= 0. Up to
    # theta = 2.5 the singular P = t t^T (t^T the second row of T^-1) satisfies that, so
    # non-existence is provable exactly from |alpha| = arccos(0.4) on, where A is anti-stable.
    assert math.acos(0.4) <= limit["alpha_nonexistence"] <= math.acos(0.4) + 2e-3
    # with a decay rate 0.5 the range is arccos(1 / 1.5)
    best, _last, _limit = Engine(fam, method=method, cells=16).maximal_range(0.5, prove_limit=False)
    assert math.acos(1 / 1.5) - 5e-3 <= best.alpha_max < math.acos(1 / 1.5)


def test_bisect_brackets_a_threshold_and_keeps_the_results_at_its_ends():
    calls = []

    def probe(x):
        calls.append(x)
        return x * x <= 2.0

    b = bisect(probe, 0.0, 2.0, 1e-9)
    assert b.lo <= math.sqrt(2.0) < b.hi and b.hi - b.lo <= 1e-9
    assert b.at_lo is True and b.at_hi is False
    assert len(calls) == 31                      # 2 / 2^31 <= 1e-9 < 2 / 2^30
    # an end never probed has no result; accept judges the probe's result
    b = bisect(lambda x: x, 0.0, 1.0, 0.3, accept=lambda r: r > 2.0)
    assert b == Bracket(0.0, 0.25, None, 0.25)
    assert bisect(probe, 1.0, 1.5, 1.0) == Bracket(1.0, 1.5)
    # a relative width: stops once hi - lo <= 1e-3 hi, not at the absolute 1e-9
    calls.clear()
    b = bisect(probe, 0.0, 2.0, 1e-9, rtol=1e-3)
    assert b.lo <= math.sqrt(2.0) < b.hi and 1e-3 * b.hi / 2 < b.hi - b.lo <= 1e-3 * b.hi
    assert len(calls) == 11                      # 2 / 2^11 <= 1e-3 sqrt(2) < 2 / 2^10


def test_decay_rate_of_a_family_with_known_answer():
    fam = _known_range_family()
    best, _last, _limit = Engine(fam, method="polytope").decay_rate(0.5, prove_limit=False)
    exact = 2.0 - 1.0 / math.cos(0.5)
    assert exact - 2e-3 <= best.gamma <= exact


# ------------------------------------------------------------ the design's systems
def test_controller_certificate_verifies_independently(controller_cert, tmp_path):
    c = controller_cert
    assert c.system == "controller" and c.method == "grid-chord"
    assert c.margin > 0 and np.all(np.linalg.eigvalsh(c.P) > 0)
    assert np.all(c.max_eig[np.abs(c.alpha) <= c.alpha_max] < 0)
    path = c.write(tmp_path / "c.json")
    res = check_certificate(path)
    assert res.ok, res.reasons
    data = json.loads(path.read_text())
    for key in ("system", "alpha_max", "P", "gamma", "params", "method", "margin", "solver",
                "status", "checks", "timestamp", "workbench_version"):
        assert key in data
    assert data["solver"]["name"] == "CLARABEL"
    with pytest.raises(OptionError, match="exists"):
        c.write(path)


def test_statuses_are_typed_and_written_as_their_words(observer_cert, tmp_path):
    c = observer_cert
    assert c.status is CertificateStatus.CERTIFIED
    assert {type(h["status"]) for h in c.history} == {CertificateStatus}
    text = c.write(tmp_path / "o.json").read_text()
    assert '"status": "certified"' in text
    assert check_certificate(json.loads(text)).certificate["status"] == CertificateStatus.CERTIFIED


def test_observer_certificate_and_its_pdf(observer_cert, tmp_path):
    c = observer_cert
    assert c.method == "polytope" and c.gamma == 1.0
    assert check_certificate(c.to_dict()).ok
    page = plot_certificate(c)
    assert tuple(page.get_size_inches()) == pytest.approx((8.27, 11.69))
    pdf = save_figure(page, tmp_path / "o.pdf", bbox_inches=None)
    assert pdf.read_bytes()[:4] == b"%PDF"
    assert plot_lyapunov(c).axes[0].get_yscale() == "symlog"


def test_exponentially_only_with_a_decay_rate_that_matters(controller_cert, observer_cert):
    """The words follow the proven rate: "exponentially stable" from 1 % of |s_R| (|s_O|)."""
    from workbench.certify.text import rate_threshold

    c, o = controller_cert, observer_cert
    thr_c = rate_threshold("controller", abs(c.params.design["s_R"]))
    assert c.decay_rate < thr_c                      # gamma = 0: a small margin only
    assert "exponentially" not in c.statement
    assert "no decay rate that matters for the design is proven" in c.statement
    assert f"{thr_c:.4g} 1/s" in c.statement          # the threshold is stated
    assert o.decay_rate >= rate_threshold("observer", abs(o.params.design["s_O"]))
    assert "exponentially stable with decay rate" in o.statement
    # the checker re-derives the words and agrees, also in its own summary
    for cert in (c, o):
        res = check_certificate(cert.to_dict())
        assert res.ok, res.reasons
        assert ("exponentially" in res.summary()) is ("exponentially" in cert.statement)
    # a file that claims more than its rate is rejected
    bad = copy.deepcopy(c.to_dict())
    bad["statement"] = bad["statement"].replace(
        "stable with a bounded overshoot", "exponentially stable with a bounded overshoot")
    res = check_certificate(_redigest(bad))
    assert not res.ok and any("statement is not the statement re-derived" in r
                              for r in res.reasons)


def test_an_inaccurate_solver_status_is_stated(observer_cert):
    from workbench.certify.text import certified_statement

    d = copy.deepcopy(observer_cert.to_dict())
    assert d["solver"]["status"] == "optimal" and "reduced accuracy" not in d["statement"]
    d["solver"]["status"] = "optimal_inaccurate"
    res = check_certificate(_redigest(copy.deepcopy(d)))     # the words hide the status
    assert not res.ok and any("statement is not" in r for r in res.reasons)
    d["statement"] = certified_statement(
        "observer", "A_Ocl", d["alpha_max"], d["gamma"], d["margin"], d["P"], d["limit"],
        rate_of_design=abs(d["params"]["design"]["s_O"]), solver_status="optimal_inaccurate")
    assert "status optimal_inaccurate" in d["statement"]
    assert "P passed the solver-free check" in d["statement"]
    assert check_certificate(_redigest(d)).ok


def test_range_beyond_the_maximum_is_refused(tmp_path):
    cert = certify("controller", alpha_max=0.8, gamma=0.0)
    assert cert.status == "infeasible" and not cert.ok
    assert "no common quadratic Lyapunov function for |alpha| <= 0.8000 rad" in cert.statement
    assert "best margin found" in cert.statement and "proven" in cert.statement
    assert cert.margin < 0
    with pytest.raises(OptionError, match="no certificate to write"):
        cert.write(tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()


def test_problem_is_built_once_and_resolved(params):
    from workbench.certify.lmi import lyapunov_problem

    eng = Engine(system_family("controller", params))
    eng.attempt(0.3, 0.0)
    before = lyapunov_problem.cache_info()
    eng.attempt(0.4, 0.0)
    eng.attempt(0.5, 1.0)
    after = lyapunov_problem.cache_info()
    assert after.misses == before.misses and after.hits == before.hits + 2


def test_range_map_and_its_figure(tmp_path, params):
    from workbench.certify import plot_range_map, range_map

    m = range_map("observer", "s_O", [-10.0, -30.0], params)
    assert m.limited_by == ["domain", "domain"]
    assert np.all(m.alpha_max > math.pi / 2 - 2e-3)
    assert np.all((m.gamma > 0) & (m.gamma < -m.values))     # below the frozen-alpha bound
    assert m.gamma[1] > m.gamma[0]
    png = save_figure(plot_range_map([m]), tmp_path / "map.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_paper_claim_identity_fails_for_the_controller(controller_cert, params):
    claim = paper_claim_check(params, 0.6, "controller", lmi=controller_cert)
    assert not claim.identity_holds and claim.max_eig > 0
    assert abs(claim.worst_alpha) <= 0.6 and "fails" in claim.statement
    assert claim.lmi.ok


# ------------------------------------------------------------ tampering and bad files
def _redigest(d):
    d["digest"] = canonical_digest(d)
    return d


def test_tampered_P_is_rejected(controller_cert):
    good = controller_cert.to_dict()
    bad = copy.deepcopy(good)
    bad["P"][0][0] *= 1.5
    res = check_certificate(bad)
    assert not res.ok and any("digest mismatch" in r for r in res.reasons)
    res = check_certificate(_redigest(bad))               # even with a fresh digest
    assert not res.ok and any("Lyapunov inequality" in r for r in res.reasons)
    bad = copy.deepcopy(good)
    bad["P"][0][1] += 1.0                                  # breaks the symmetry
    assert any("not symmetric" in r for r in check_certificate(_redigest(bad)).reasons)


def test_widened_range_is_rejected(controller_cert):
    bad = copy.deepcopy(controller_cert.to_dict())
    bad["alpha_max"] = 0.85
    res = check_certificate(_redigest(bad))
    assert not res.ok and any("range covered" in r for r in res.reasons)
    bad["method"]["grid"] = np.linspace(0.0, 0.85, 65).tolist()
    bad["method"]["grid"][-1] = 0.85
    res = check_certificate(_redigest(bad))
    assert not res.ok and any("violated" in r for r in res.reasons)


def test_changed_params_are_rejected(controller_cert):
    bad = copy.deepcopy(controller_cert.to_dict())
    bad["params"]["design"]["s_R"] = -3.0
    res = check_certificate(_redigest(bad))
    assert not res.ok and any("Lyapunov inequality" in r for r in res.reasons)
    bad["params"]["design"]["s_R"] = 2.0
    res = check_certificate(_redigest(bad))
    assert not res.ok and any("params" in r and "s_R" in r for r in res.reasons)


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.pop("P"), "missing key"),
    (lambda d: d.__setitem__("P", "identity"), "nested list"),
    (lambda d: d.__setitem__("alpha_max", "0.5"), "alpha_max must be a finite number"),
    (lambda d: d.__setitem__("alpha_max", 2.0), "must lie in \\(0, pi/2\\)"),
    (lambda d: d.__setitem__("system", "plant"), "system 'plant'"),
    (lambda d: d.__setitem__("gamma", -1.0), "gamma must be"),
    (lambda d: d["method"].__setitem__("name", "eyeball"), "method name 'eyeball'"),
    (lambda d: d.__setitem__("status", "infeasible"), "status"),
])
def test_invalid_certificates_are_rejected(controller_cert, edit, match):
    d = copy.deepcopy(controller_cert.to_dict())
    edit(d)
    res = check_certificate(d)
    assert not res.ok
    assert any(__import__("re").search(match, r) for r in res.reasons), res.reasons


def test_bad_json_and_missing_file(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    assert "not valid JSON" in check_certificate(p).reasons[0]
    assert "does not exist" in check_certificate(tmp_path / "nope.json").reasons[0]
    p.write_text("[1, 2]")
    assert "JSON object" in check_certificate(p).reasons[0]


def test_checker_runs_without_cvxpy(controller_cert, tmp_path):
    path = controller_cert.write(tmp_path / "c.json")
    code = ("import sys; sys.modules['cvxpy'] = None\n"
            "from workbench.certify.check import check_certificate\n"
            f"r = check_certificate({str(path)!r}); print(r.ok)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"


# ------------------------------------------------------------ bad input, solver failure
@pytest.mark.parametrize("value, exc, match", [
    (0.0, DomainError, "alpha_max = 0.0 rad must be > 0"),
    (-0.3, DomainError, "alpha_max = -0.3"),
    (math.pi / 2, DomainError, "outside the design domain"),
    (2.0, DomainError, "alpha_max = 2.0 rad"),
    (float("nan"), DomainError, "not finite"),
    ("0.5", InputTypeError, "must be a number"),
])
def test_bad_alpha_max(value, exc, match):
    with pytest.raises(exc, match=match):
        certify("controller", alpha_max=value)


def test_bad_options():
    with pytest.raises(OptionError, match="unknown system 'plant'"):
        certify("plant", alpha_max=0.5)
    with pytest.raises(OptionError, match="not both"):
        certify("controller", alpha_max=0.5, maximize=True)
    with pytest.raises(OptionError, match="give alpha_max"):
        certify("controller")
    with pytest.raises(DomainError, match="gamma = -1"):
        certify("controller", alpha_max=0.5, gamma=-1)
    with pytest.raises(OptionError, match="unknown method 'magic'"):
        certify("controller", alpha_max=0.5, gamma=0.0, method="magic")
    with pytest.raises(OptionError, match="cells must be a positive integer, got 0"):
        certify("controller", alpha_max=0.5, gamma=0.0, cells=0)


def test_solver_failure_and_inaccurate_solve_are_reported(monkeypatch, params):
    from workbench.certify import lmi

    fam = system_family("controller", params)

    def failing(self, V, W, R, g, kappa):
        return lmi.LMISolution(None, None, "solver_error", "numerical trouble")

    monkeypatch.setattr(lmi.LyapunovLMI, "solve", failing)
    at = Engine(fam).attempt(0.5, 0.0)
    assert at.status == "solver_failure" and at.message == "numerical trouble"

    def lying(self, V, W, R, g, kappa):          # claims a margin with a useless P
        return lmi.LMISolution(np.eye(4), 1.0, "optimal")

    monkeypatch.setattr(lmi.LyapunovLMI, "solve", lying)
    cert = certify("controller", params, alpha_max=0.5, gamma=0.0, prove_limit=False)
    assert cert.status == "inaccurate" and "inaccurate solve" in cert.statement
    assert "independent check rejects" in cert.statement


def test_cli_certify_and_check(tmp_path, capsys):
    out = tmp_path / "certs"
    rc = main(["certify", "--system", "observer", "--alpha-max", "1.2", "--gamma", "2",
               "--out", str(out), "--json", str(tmp_path / "s.json")])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "observer (A_Ocl): certified" in text and "paper claim" in text
    files = sorted(out.glob("observer_*.json"))
    assert len(files) == 1 and len(list(out.glob("observer_*.pdf"))) == 1
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["systems"]["observer"]["status"] == "certified"
    assert main(["check-certificate", str(files[0])]) == 0
    assert "VALID" in capsys.readouterr().out
    d = json.loads(files[0].read_text())
    d["alpha_max"] = 1.3
    files[0].write_text(json.dumps(d))
    assert main(["check-certificate", str(files[0])]) == 1
    assert "REJECTED" in capsys.readouterr().out


def test_cli_infeasible_range_writes_nothing(tmp_path, capsys):
    out = tmp_path / "certs"
    rc = main(["certify", "--system", "controller", "--alpha-max", "0.8", "--gamma", "0",
               "--out", str(out), "--no-pdf"])
    text = capsys.readouterr().out
    assert rc == 1
    assert "no common quadratic Lyapunov function for |alpha| <= 0.8000 rad" in text
    assert "no certificate written" in text
    assert not out.exists() or not list(out.iterdir())


def test_cli_bad_input(tmp_path, capsys):
    assert main(["certify", "--alpha-max", "2.0", "--out", str(tmp_path)]) == 2
    # refused by the documented range before any work (workbench/commands/options.py)
    assert "--alpha-max = 2.0: expected a number in (0, pi/2) rad" in capsys.readouterr().err
    assert main(["certify", "--alpha-max", "0", "--out", str(tmp_path)]) == 2
    assert "--alpha-max = 0.0: expected a number in (0, pi/2) rad" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["certify", "--system", "plant"])
    assert exc.value.code == 2
    assert "invalid choice: 'plant'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["certify", "--alpha-max", "0.5", "--maximize"])
    assert "not allowed with argument" in capsys.readouterr().err
    assert main(["check-certificate", str(tmp_path / "missing.json")]) == 1
    assert "does not exist" in capsys.readouterr().out


def test_a_re_solved_sdp_does_not_depend_on_what_was_solved_before():
    # cvxpy re-uses Clarabel's solver object across solves of a cached problem unless
    # warm_start=False, and the bisections then depended (by ~1e-5 relative) on the values
    # solved before in the process: maps differed between one task and chunks on workers
    from workbench.certify import lmi, range_map

    after = range_map("observer", "s_O", [-10.0, -20.0, -40.0])
    lmi.lyapunov_problem.cache_clear()
    lmi.nonexistence_problem.cache_clear()
    fresh = range_map("observer", "s_O", [-40.0])
    for k in ("alpha_max", "gamma", "gamma_alpha"):
        assert getattr(after, k)[-1] == getattr(fresh, k)[0], k


@pytest.mark.slow      # ~15-25 s: the start of a 2-worker local Dask cluster dominates
def test_certify_map_tasks_give_identical_maps_in_process_and_on_a_local_cluster():
    import importlib.util
    from pathlib import Path

    from workbench.model.params import Parameters
    from workbench.parallel import map_tasks

    # loaded from its file and not registered in sys.modules, so Dask's cloudpickle sends
    # the task function to the workers by value
    path = Path(__file__).resolve().parents[1] / "analyses" / "certify_map.py"
    spec = importlib.util.spec_from_file_location("certify_map_under_test", path)
    cm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cm)
    prm = Parameters.default()
    values = [-10.0, -20.0, -40.0]

    def task(vals):
        return {"system": "observer", "parameter": "s_O", "values": vals, "params": prm,
                "gamma_fraction": 0.5}

    # the script without --workers: one task per map in this process
    one = map_tasks(cm.map_task, [task(values)])
    # with --workers 2: chunks of values on the cluster, merged in task order
    two = map_tasks(cm.map_task, [task(values[:2]), task(values[2:])], workers=2)
    assert one.ok and two.ok and two.where == "local cluster, 2 workers"
    a, b = one.results[0].to_dict(), cm._merge(two.results).to_dict()
    assert repr(a) == repr(b)        # repr: identical floats, and NaN cells compare equal
    assert len(a["values"]) == 3 and all(x > 0 for x in a["alpha_max"])
