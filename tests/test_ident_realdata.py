"""Diagnose on logs the workbench did not write (issue 26): a start that is not free,
friction laws that compete, refits stopped at their cap, intervals of nonlinear
parameters."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.errors import OptionError
import importlib
from workbench.ident.data.measurements import from_arrays
from workbench.ident.fitting.problem import FitProblem
from workbench.ident.fitting.profile import needs_profile, profile_interval
from workbench.ident.search.ranking import friction_partners
from workbench.ident.search.stretch import equation_error, free_run
from workbench.studies.truth import truth_run
from workbench.model.params import Parameters

# the module (the package exports its function under the same name)
refit_mod = importlib.import_module("workbench.ident.search.refit")


@pytest.fixture(scope="module")
def freeswing():
    """A seeded 12 s free swing at 500 Hz with its model (viscous + Coulomb given)."""
    meas, model, truth, s = truth_run("freeswing", 3, rates=(500.0,), min_s=12.0,
                                      max_s=12.0)
    return meas, model


def _held(meas, hold_s: float):
    """The same swing with its first ``hold_s`` seconds held at the release angle (the
    rest shifted later): a hand release as a real rig's log begins."""
    n_hold = int(round(hold_s / meas.dt))
    alpha = np.concatenate([np.full(n_hold, meas.alpha[0]), meas.alpha[:-n_hold]])
    x = np.concatenate([np.full(n_hold, meas.x[0]), meas.x[:-n_hold]])
    u = np.concatenate([np.zeros(n_hold), meas.u[:-n_hold]])
    return from_arrays(meas.time, u, x, alpha)


def test_free_swing_is_not_cut(freeswing):
    meas, model = freeswing
    fr = free_run(meas, model)
    assert not fr.cut
    assert fr.describe(meas.time[0], meas.time[-1]) == ""


def test_held_start_is_found_and_located(freeswing):
    meas, model = freeswing
    fr = free_run(_held(meas, 0.3), model)
    assert fr.cut and fr.trail == 0
    # the hold and at most two windows of the filter's smear
    assert 0.3 <= fr.lead <= 0.3 + 2 * fr.window_s + 1e-9
    text = fr.describe(meas.time[0], meas.time[-1])
    assert text.startswith(f"the first {fr.lead:.3g} s fits no model")
    assert f"the loop ran on {fr.start:.4g}" in text


def test_equation_error_is_small_where_the_model_is_right(freeswing):
    meas, model = freeswing
    e = equation_error(meas, model)
    acc_scale = np.sqrt(np.mean(np.gradient(np.gradient(meas.alpha, meas.dt), meas.dt)[50:-50] ** 2))
    # inside the run (the filter's ends aside) the model explains the acceleration
    assert np.sqrt(np.mean(e[100:-100] ** 2)) < 0.2 * acc_scale


def test_trim_option_is_checked(freeswing):
    from workbench.ident.search.diagnose import diagnose
    meas, model = freeswing
    with pytest.raises(OptionError, match="trim = 'sometimes'; expected 'auto' or 'off'"):
        diagnose(meas, model, trim="sometimes")


def test_friction_partners():
    p = Parameters.default()            # joint_viscous and joint_coulomb given
    assert set(p.effects) >= {"joint_viscous", "joint_coulomb"}
    got = friction_partners("joint_quadratic_drag", p)
    assert got == [f"{e}.{pn}" for e in p.effects if e in ("joint_viscous", "joint_coulomb")
                   for pn in {"joint_viscous": ["b"], "joint_coulomb": ["m_R0"]}[e]]
    # a value already estimated is not counted twice; other entries have no partners
    assert "joint_viscous.b" not in friction_partners("joint_quadratic_drag", p,
                                                      ["joint_viscous.b"])
    assert friction_partners("input_delay", p) == []


def test_capped_refit_is_continued(freeswing, monkeypatch):
    """A refit stopped by its evaluation cap gets further passes, and the note says so."""
    meas, model = freeswing
    calls = []
    orig = FitProblem.fit

    def counting(self, *a, **k):
        calls.append(k.get("max_nfev"))
        return orig(self, *a, **k)

    monkeypatch.setattr(FitProblem, "fit", counting)
    rr = refit_mod.refit(meas, model, add=["joint_quadratic_drag"], max_nfev=2)
    # the start fit, the first pass and the continued passes
    assert len(calls) >= 3
    assert any("continued" in n for n in rr.notes)
    if not rr.success:
        assert any("not scored" in n for n in rr.notes)


def test_profile_interval_covers_and_brackets(freeswing):
    meas, model = freeswing
    prob = FitProblem(meas, model, horizon="simulation")
    names = prob.x0_names() + ["joint_coulomb.m_R0", "joint_coulomb.epsilon"]
    fit = prob.fit(names, max_nfev=60)
    assert needs_profile("joint_coulomb.epsilon") and not needs_profile("joint_coulomb.m_R0")
    assert not needs_profile("x0.alpha") and not needs_profile("a")
    pi = profile_interval(prob, fit, "joint_coulomb.epsilon", max_nfev=8)
    v = fit.value("joint_coulomb.epsilon")
    assert pi.lower <= v <= pi.upper
    lo, hi = prob.bounds("joint_coulomb.epsilon")
    assert lo <= pi.lower and pi.upper <= hi
    # an unbounded side sits on the fit bound, a bounded one inside it
    assert pi.lower_bounded or pi.lower == pytest.approx(lo)
    assert pi.upper_bounded or pi.upper == pytest.approx(hi)
    assert pi.evaluations >= 2
    d = pi.to_dict()
    assert d["method"] == "profile likelihood" and d["ci95"] == [pi.lower, pi.upper]
