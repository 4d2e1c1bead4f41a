"""The diagnose loop's acceptance tests as named check objects (search/acceptance.py):
each passes or fails one candidate with its own threshold and says why not; the loop
accepts a candidate when all of them pass (tests/test_ident_kinds.py runs them in the
loop)."""

from types import SimpleNamespace

import numpy as np
import pytest

from workbench.ident.search import acceptance as acc
from workbench.ident.search.acceptance import (ACCEPTANCE, AboveNoiseFloor, Converged,
                                               HeldOutFalls, InformationCriterion,
                                               IntervalExcludesNull, NoRiseBeyondResolution,
                                               Trial, judge)
from workbench.ident.search.ranking import MIN_IMPROVEMENT, SCORE_THRESHOLD


def fit(names, values, ci):
    return SimpleNamespace(names=list(names), values=np.asarray(values, float),
                           ci95=np.asarray(ci, float))


def trial(**kw):
    after = fit(["joint_viscous.b"], [0.5], [[0.4, 0.6]])
    base = dict(candidate="joint_viscous",
                refit=SimpleNamespace(after=after, attempt=None, kept="refit"),
                converged=True, score={"score": -40.0, "delta_bic": -40.0, "improvement": 0.2},
                heldout={"fell": True, "before": 2.0, "after": 1.0, "p_value": 1e-4,
                         "n_blocks": 12, "alpha": 0.005},
                residual_to_noise={"alpha": 3.0, "x": 1.0}, max_nfev=40)
    base.update(kw)
    return Trial(**base)


def test_every_check_has_a_name_and_the_loop_runs_them_in_the_order_of_its_reasons():
    assert [c.name for c in ACCEPTANCE] == [
        "above_noise_floor", "in_sample_significant", "converged", "ci_excludes_null",
        "heldout_falls", "no_rise_beyond_resolution"]
    assert AboveNoiseFloor().threshold == acc.NOISE_RATIO == 1.1
    assert InformationCriterion().threshold == SCORE_THRESHOLD
    assert InformationCriterion().min_improvement == MIN_IMPROVEMENT
    v = judge(trial())
    assert list(v) == [c.name for c in ACCEPTANCE]
    assert all(x.passed and x.reasons == () for x in v.values())


def test_noise_floor_fails_a_residual_at_its_noise_level_and_says_so():
    v = AboveNoiseFloor()(trial(residual_to_noise={"alpha": 1.05, "x": 0.9}))
    assert not v.passed
    assert v.reasons == ("the residual of the current model is at its noise level (alpha RMS "
                         "1.05 x the noise, x RMS 0.9 x the noise, needs > 1.1 in one "
                         "output): nothing left to explain",)
    assert AboveNoiseFloor(threshold=1.0)(trial(residual_to_noise={"alpha": 1.05})).passed


def test_information_criterion_needs_the_score_and_the_improvement():
    ic = InformationCriterion()
    weak = ic(trial(score={"score": -40.0, "delta_bic": -40.0, "improvement": 0.005}))
    assert not weak.passed
    assert "residual variance -0.50 %, needs >= 1 %" in weak.reasons[0]
    flat = ic(trial(score={"score": -5.0, "delta_bic": -5.0, "improvement": 0.2}))
    assert not flat.passed and "score -5.0, needs < -10" in flat.reasons[0]
    # a refit that did not converge fails without a reason of its own (Converged says it)
    none = ic(trial(converged=False, score={"score": None, "delta_bic": None,
                                            "improvement": None}))
    assert not none.passed and none.reasons == ()


def test_a_refit_that_did_not_converge_fails_with_its_message():
    rr = SimpleNamespace(after=None, attempt=SimpleNamespace(message="max nfev", nfev=40),
                         kept="start")
    v = Converged()(trial(converged=False, refit=rr))
    assert not v.passed
    assert v.reasons == ("the refit did not converge (max nfev; 40 evaluations, at most 40 "
                         "per pass); the start was kept",)


def test_the_interval_must_exclude_the_null_value_or_the_given_value():
    after = fit(["joint_viscous.b"], [0.05], [[-0.1, 0.2]])
    v = IntervalExcludesNull()(trial(refit=SimpleNamespace(after=after, attempt=None,
                                                           kept="refit")))
    assert not v.passed and "includes the null value 0" in v.reasons[0]
    given = fit(["a"], [0.31], [[0.29, 0.33]])
    v = IntervalExcludesNull()(trial(candidate="plant.a", free_name="a", null_value=0.3,
                                     refit=SimpleNamespace(after=given, attempt=None,
                                                           kept="refit")))
    assert not v.passed
    assert v.reasons == ("a = 0.31, 95 % interval [0.29, 0.33] includes the given value 0.3",)
    assert IntervalExcludesNull()(trial(candidate="plant.a", free_name="a", null_value=0.2,
                                        refit=SimpleNamespace(after=given, attempt=None,
                                                              kept="refit"))).passed


def test_the_heldout_error_must_fall_and_not_rise_beyond_the_resolution():
    ho = {"fell": False, "before": 2.0, "after": 1.9, "p_value": 0.2, "n_blocks": 12,
          "alpha": 0.005}
    v = HeldOutFalls()(trial(heldout=ho))
    assert not v.passed
    assert v.reasons == ("the held-out error does not fall significantly (2 -> 1.9, "
                         "one-sided p = 0.2 over 12 held-out blocks, needs < 0.005)",)
    rose = {**trial().heldout, "beyond_resolution": {"before": 1.0, "after": 1.5,
                                                     "p_rise": 1e-3, "rose": True}}
    v = NoRiseBeyondResolution()(trial(heldout=rose))
    assert not v.passed and v.reasons[0].startswith(
        "its held-out error beyond the encoders' resolution rises (1 -> 1.5")
    assert NoRiseBeyondResolution()(trial()).passed


def test_a_free_swing_friction_law_passes_on_its_energy_balance():
    ho = {"fell": False, "before": 1.007, "after": 0.75, "p_value": 0.14, "n_blocks": 23,
          "alpha": 0.005}
    energy = {"applies": True, "half_cycles": 13, "p_value": 2.4e-4, "confirmed": True}
    assert HeldOutFalls()(trial(heldout={**ho, "energy": energy,
                                         "energy_confirms": True})).passed
    v = HeldOutFalls()(trial(heldout={**ho, "energy": {**energy, "p_value": 0.03,
                                                       "confirmed": False},
                                      "energy_confirms": False}))
    assert not v.passed
    assert v.reasons == ("the held-out error does not fall significantly (1.007 -> 0.75, "
                         "one-sided p = 0.14 over 23 held-out blocks, needs < 0.005; the "
                         "energy balance of 13 half cycles: one-sided p = 0.03)",)


@pytest.mark.parametrize("kw, failed", [
    ({"residual_to_noise": {"alpha": 1.0}}, {"above_noise_floor"}),
    ({"converged": False}, {"in_sample_significant", "converged", "ci_excludes_null"}),
])
def test_a_candidate_is_accepted_only_when_every_check_passes(kw, failed):
    v = judge(trial(**kw))
    assert {n for n, x in v.items() if not x.passed} == failed
