"""Pointwise verification and the audit of the printed equations."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.conftest import random_params
from workbench.errors import OptionError
from workbench.model.symbolic import STATE_NAMES
from workbench.status import Verdict
from workbench.verify import printed as P
from workbench.verify.audit import audit
from workbench.files import save_figure
from workbench.verify.plots import plot_verification
from workbench.verify.pointwise import default_grid, verify

REQUIRED_IDS = ["6", "12", "16.kR1", "16.kR2", "16.kR3", "16.kR4", "24.kV0", "24.kV1",
                "24.kV2", "24.kV3", "29.h11", "29.h21", "29.h32", "29.h42", "29.h51", "28",
                "30", "35", "36", "43", "44"]


def test_default_grid_covers_zero_and_ends():
    g = default_grid()
    assert g.size >= 2001 + 1
    assert 0.0 in g
    assert np.max(np.abs(g)) < math.pi / 2
    assert np.sum(math.pi / 2 - np.abs(g) < 1e-3) >= 8
    with pytest.raises(OptionError, match="grid size n = 2"):
        default_grid(2)


def test_verify_all_checks_hold_or_degrade_at_ends(params, tmp_path):
    res = verify(params, default_grid(201))
    st = {c.name: c.status for c in res.checks}
    assert {type(v) for v in st.values()} == {Verdict}
    assert st["controller_poles"] == "holds"
    assert st["observer_poles"] == "holds"
    assert st["feedforward"] == "holds"
    assert st["compensation"] == "holds"
    assert st["observability"] == "holds"
    assert st["controllability"] in ("holds", "degrades")
    ctrb = next(c for c in res.checks if c.name == "controllability")
    assert ctrb.extra["min_rank"] == len(STATE_NAMES)
    assert ctrb.extra["det_Q_S_vs_derived_rel"] < 1e-9
    # the compensation is first order only: the s^2 term does not vanish
    comp = next(c for c in res.checks if c.name == "compensation")
    assert comp.extra["min_s2_term_rel"] > 1e-6
    figs = plot_verification(res)
    assert set(figs) == {"pole_deviation", "controllability"}
    assert all(len(f.axes) == 1 and f.axes[0].lines for f in figs.values())
    assert save_figure(figs["pole_deviation"], tmp_path / "p.pdf").read_bytes()[:4] == b"%PDF"
    json.dumps(res.to_dict())


def test_verify_detects_wrong_placement(params, monkeypatch):
    # a verification that could not fail would pass this too: perturb the gains
    import workbench.verify.pointwise as pw

    real = pw.evaluate

    def wrong(name, al, prm, *a, **k):
        out = real(name, al, prm, *a, **k)
        if name == "A_R":
            out = out.copy()
            out[:, 1, 1] += 1e-3
        return out

    monkeypatch.setattr(pw, "evaluate", wrong)
    res = pw.verify(params, default_grid(21))
    assert next(c for c in res.checks if c.name == "controller_poles").status == "fails"


@pytest.fixture(scope="module")
def audit_result():
    return audit(n_samples=200)


def test_audit_covers_required_equations(audit_result):
    ids = {e.id for e in audit_result.entries}
    assert set(REQUIRED_IDS) <= ids
    assert {type(e.status) for e in audit_result.entries} == {Verdict}
    d = audit_result.to_dict()
    for e in d["equations"]:
        assert e["status"] in ("holds", "fails")
        assert isinstance(e["evidence"], str) and e["evidence"]
        assert e["max_abs_error"] is None or math.isfinite(e["max_abs_error"])
    json.dumps(d, allow_nan=False)


def test_audit_verdicts(audit_result):
    st = {e.id: e for e in audit_result.entries}
    assert st["6"].status == "holds"
    # the sign error of k_R4 survives every reading
    assert st["16.kR4"].status == "fails" and st["16.kR4"].status_si_reading == "fails"
    for k in ("16.kR1", "16.kR2", "16.kR3", "24.kV2", "24.kV3", "35", "36", "29.h21"):
        assert st[k].status_si_reading == "holds", k
    assert st["24.kV0"].status == "holds" and st["24.kV1"].status == "holds"
    for k in ("29.h11", "29.h32", "29.h42", "29.h51", "28", "30"):
        assert st[k].status == "fails", k
    assert st["43"].status == "fails" and st["43"].dimensionally_consistent is False
    assert st["44"].status == "fails"
    assert st["45"].status == "holds" and st["42"].status == "holds"
    assert st["12"].status == "fails" and st["12"].status_si_reading == "holds"
    for k in ("25", "26", "40"):
        assert st[k].status == "fails" and st[k].corrected, k
    assert "k_R4" in st["16"].evidence and "k_R1" not in st["16"].evidence
    failures_first = [e.status for e in audit_result.ordered()]
    assert failures_first == sorted(failures_first, key=lambda s: s != "fails")


def test_audit_detects_corrupted_transcription():
    corrupted = dict(P.PRINTED)
    corrupted["24.kV0"] = lambda c: -P.p24_kV0(c)        # flip a sign
    corrupted["45"] = lambda c: c.T1 * c.v - c.x_dot     # flip a sign
    res = {e.id: e for e in audit(n_samples=50, printed=corrupted).entries}
    assert res["24.kV0"].status == "fails"
    assert res["45"].status == "fails"


def test_audit_other_parameter_set(rng):
    res = {e.id: e for e in audit(random_params(rng), n_samples=50).entries}
    assert res["16.kR4"].status == "fails" and res["24.kV1"].status == "holds"


def test_audit_bad_options():
    with pytest.raises(OptionError, match="n_samples = 3"):
        audit(n_samples=3)


def test_audit_verdicts_are_computed_not_typed_in(monkeypatch):
    # corrected transcriptions of the items whose print is wrong must turn them to "holds"
    import numpy as np

    fixed = dict(P.PRINTED)
    fixed["26.A21"] = lambda c: c.g / c.a * np.sinc(c.alpha / np.pi)     # (g/a) si(alpha)
    fixed["40"] = lambda n_z, n_train: n_z
    fixed["29.h11"] = lambda c: -P.p29_h11(c)
    fixed["29.h21"] = lambda c: 3 * c.s_O ** 2 + c.g * np.sinc(c.alpha / np.pi) / c.a
    fixed["29.h32"] = lambda c: -(2 * c.s_O * c.T1 + 1) / c.T1
    fixed["29.h42"] = lambda c: (c.s_O * c.T1 + 1) ** 2 / c.T1 ** 2
    fixed["29.h51"] = lambda c: -P.p29_h51(c)
    monkeypatch.setattr(P, "P26_ERROR_ORDER", ("alpha", "x"))
    monkeypatch.setattr(P, "P25_Y_ORDER", ("alpha", "x"))
    res = {e.id: e for e in audit(n_samples=50, printed=fixed).entries}
    for eid in ("25", "26", "28", "40", "29.h11", "29.h21", "29.h51"):
        assert res[eid].status == "holds", (eid, res[eid].evidence)
        assert res[eid].corrected == ""
