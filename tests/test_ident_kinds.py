"""The diagnose verdict on every kind of run: upright closed loop, free swing, hanging;
the predictor, the held-out confirmation and the physically honest fits."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from workbench.errors import OptionError, ParameterError
from workbench.ident.evidence.confirm import confirm, split
from workbench.ident.search.diagnose import ONE_FINDING_MARGIN, ci_excludes_null, diagnose
from workbench.ident.fitting.problem import FitProblem, Horizon
from workbench.ident.search.ranking import (Candidate, _collinearity, fit_base, fit_candidate,
                                     score_against)
from workbench.ident.search.refit import refit
from workbench.ident.fitting.simulate import hidden_case
from workbench.studies.truth import (EXCITED_RATIO, effect_trace, magnitude_values, sensor_noise,
                                  truth_run)
from workbench.model.effects import DEFAULT_LIBRARY, JointQuadraticDrag

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"rates": (500.0,), "min_s": 5.0, "max_s": 5.0, "max_samples": 2500}


def test_upright_closed_loop_truth_nothing_missing():
    meas, model, truth, s = truth_run("upright_none", 7, **SHORT)
    d = diagnose(meas, model, auto=True)
    assert d.horizon["kind"] == "prediction"
    assert "diverges" in d.horizon["reason"]
    assert d.verdict["missing"] == [] and not d.verdict["significant"], d.verdict["reason"]
    assert not d.verdict["unexplained"], d.verdict["reason"]
    assert d.verdict["reason"].startswith("nothing significant is missing")


def test_predictor_does_not_see_the_error_of_the_restart_states():
    meas, model, truth, s = truth_run("upright_none", 3, **SHORT)
    prob = FitProblem(meas, model)
    assert prob.horizon.kind == "prediction" and prob.profiled() == (0, 1, 2, 3)
    clean = prob.evaluate()
    # a biased velocity estimate at every restart: the window states are re-estimated,
    # so the residual hardly changes (without that it would grow a lot)
    prob.xhat[:, 1] += 0.05
    biased = prob.evaluate()
    np.testing.assert_allclose(biased.sigma2["alpha"], clean.sigma2["alpha"], rtol=0.05)


def test_free_swing_passing_the_horizontal_is_simulated_with_the_carriage_fixed():
    meas, model, truth, s = truth_run("freeswing", 5, **SHORT)
    assert np.mean(np.cos(meas.alpha) > 0) > 0.02      # it does pass the horizontal
    prob = FitProblem(meas, model)
    assert prob.horizon.kind == "simulation", prob.horizon.reason
    assert "stays with the measurements" in prob.horizon.reason
    assert prob.carriage_fixed and prob.x0_names() == ["x0.alpha", "x0.alpha_dot"]
    d = diagnose(meas, model, auto=True)
    assert d.verdict["missing"] == [], d.verdict["reason"]
    assert d.final.x0[2] == 0.0 and d.final.x0[3] == 0.0


def test_hidden_dry_friction_in_free_swing_found_and_held_out_error_falls():
    meas, model, truth, s = truth_run("freeswing", 8, hidden="joint_coulomb", **SHORT)
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert d.verdict["missing"] == ["joint_coulomb"], d.verdict["reason"]
    acc = [it for it in d.iterations if it.get("accepted")]
    assert acc and all(it["heldout"]["confirmed"] and it["converged"] and
                       it["ci_excludes_null"] for it in acc)
    errs = [d.iterations[0]["heldout_error"]] + [it["heldout_error"] for it in acc]
    assert all(b < a for a, b in zip(errs, errs[1:]))
    # every candidate of every ranking has its held-out error before and after
    cands = d.iterations[0]["candidates"]
    assert {"effect", "heldout_before", "heldout_after"} <= set(cands[0])
    j = d.to_dict()
    assert j["settings"]["split"]["test_samples"] > 0
    assert "held-out err" in d.history_table()


def test_dry_friction_found_with_the_given_viscous_value_refitted():
    # calibration seed 102103: a subtle dry friction in a free swing. With b held at its
    # given value the first Coulomb refit did not converge, b was found off instead and
    # taken out again once the dry friction was found (the backward check, prune). With
    # the given friction refitted beside a new law (ranking.friction_partners) the dry
    # friction is found in the first step and b stays within its interval of the truth
    meas, model, truth, s = truth_run("freeswing", 102103, hidden="joint_coulomb",
                                      magnitude=1, rates=(200.0, 500.0), min_s=10.0,
                                      max_s=30.0, max_samples=5000)
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert d.verdict["missing"] == ["joint_coulomb"], d.verdict["reason"]
    first = next(it for it in d.iterations if it.get("accepted"))
    assert first["candidate"] == "joint_coulomb"
    assert first["refitted_with"] == ["joint_viscous.b"]
    assert "joint_viscous.b" in d.verdict["refitted"]
    assert "refitted with the new friction law: joint_viscous.b" in d.verdict["details"]
    fp = d.final_parameters()
    np.testing.assert_allclose(fp["joint_viscous.b"]["value"],
                               truth.effects["joint_viscous"]["b"], rtol=0.05)
    assert fp["joint_coulomb.epsilon"]["interval"] == "profile likelihood"
    assert "joint_coulomb" in d.params_final.effects


def test_effect_whose_interval_includes_the_null_is_not_significant():
    meas, model, truth = hidden_case([], None, duration=4.0, seed=21)
    rr = refit(meas, model, add=["joint_quadratic_drag"])
    ok, why = ci_excludes_null(rr.after, "joint_quadratic_drag")
    assert not ok and "includes the null value 0" in why[0]


def test_split_keeps_prediction_windows_whole_and_refuses_short_runs():
    sp = split(5000, 1e-3, Horizon("prediction", 100))
    assert sp.block_len % 100 == 0
    starts = np.flatnonzero(np.arange(5000) % 100 == 0)
    for a in starts:
        assert len(set(sp.train[a:a + 100])) == 1
    assert sp.test.sum() > 0 and sp.train[0]
    with pytest.raises(OptionError, match="too short for held-out confirmation"):
        split(100, 1e-3, Horizon("simulation"))


def test_confirm_checks_alpha_and_same_fit_is_not_confirmed():
    meas, model = hidden_case([], None, duration=4.0, seed=22)[:2]
    prob = FitProblem(meas, model)
    fr = prob.evaluate()
    sp = split(meas.n, meas.dt, prob.horizon)
    with pytest.raises(OptionError, match="alpha = 2"):
        confirm(fr, fr, prob.channels, prob._w, sp, alpha=2)
    res = confirm(fr, fr, prob.channels, prob._w, sp)
    assert not res["confirmed"] and res["p_value"] == 1.0


def _blocks(changes, L=10):
    """Fits and a split whose held-out blocks change the squared error by ``changes``."""
    from workbench.ident.evidence.confirm import Split

    nb = 2 * len(changes)
    block = np.arange(nb * L) // L
    before = np.ones((nb * L, 1))
    after = before.copy()
    for j, c in enumerate(changes):
        rows = block == 2 * j + 1
        after[rows, 0] = np.sqrt(1.0 + c / L)
    sp = Split(train=block % 2 == 0, test=block % 2 == 1, block=block, block_len=L)
    return SimpleNamespace(residuals=before), SimpleNamespace(residuals=after), sp


def test_confirm_decides_by_the_exact_sign_flip_test():
    from itertools import product

    from workbench.ident.evidence.confirm import PERM_EXACT_BLOCKS

    # ten blocks gain, two of them far more than the rest, five lose a little: the
    # t-test loses power to the unequal gains, the signed-rank test weighs the small
    # losses by rank; the sign-flip test weighs every block by its change
    db = np.array([-4.0, -0.3, -0.2, -0.4, -0.15, -2.5, -0.25, -0.18, -0.22, -0.3,
                   0.02, 0.01, 0.03, 0.015, 0.025])
    before, after, sp = _blocks(db)
    res = confirm(before, after, [0], np.ones(1), sp)
    # every one of the 2^15 sign patterns, counted here independently of scipy
    signs = np.array(list(product((-1.0, 1.0), repeat=db.size)))
    means = signs @ np.abs(db) / db.size
    exact = np.mean(means <= db.mean() + 1e-12)
    np.testing.assert_allclose(res["p_value"], exact, rtol=1e-9)
    assert res["test"].endswith(f"exact over 2^{db.size} patterns")
    assert res["confirmed"] and res["p_value"] < 0.005
    # the Bonferroni pair that decided before would have refused it
    assert 2 * min(res["p_t"], res["p_wilcoxon"]) > res["p_value"]
    # beyond PERM_EXACT_BLOCKS blocks: seeded random patterns, the same p every call
    rng = np.random.default_rng(3)
    big = rng.normal(-0.1, 1.0, PERM_EXACT_BLOCKS + 4)
    b2, a2, sp2 = _blocks(big)
    r1 = confirm(b2, a2, [0], np.ones(1), sp2)
    r2 = confirm(b2, a2, [0], np.ones(1), sp2)
    assert r1["p_value"] == r2["p_value"] and "random patterns, seed 0" in r1["test"]


def test_sign_flip_test_of_many_blocks_is_batched_to_the_same_p(monkeypatch):
    from scipy import stats

    from workbench.ident.evidence import confirm as cf

    # a 10-minute log has 1500 held-out blocks: all 65536 patterns at once are arrays
    # of 786 MB; 200 blocks already take several batches (the unbatched reference
    # below stays small)
    rng = np.random.default_rng(4)
    db = rng.normal(-0.05, 1.0, 200)
    seen = []
    real = stats.permutation_test

    def spy(*args, **kw):
        seen.append(kw["batch"])
        return real(*args, **kw)

    # confirm imports scipy.stats when it tests (not at import): patch the module itself
    monkeypatch.setattr(stats, "permutation_test", spy)
    p = cf._sign_flip(db, "less")
    assert seen[0] * db.size <= cf.PERM_BATCH_ELEMENTS and seen[0] < cf.PERM_RESAMPLES
    whole = real((db,), np.mean, permutation_type="samples", alternative="less",
                 n_resamples=cf.PERM_RESAMPLES, vectorized=True,
                 random_state=np.random.default_rng(cf.PERM_SEED), batch=None).pvalue
    assert p == whole


def test_beyond_resolution_keeps_only_the_part_outside_the_cell():
    from workbench.ident.evidence.confirm import beyond_resolution

    r = np.array([[0.3, 2e-6], [-0.7, -8e-6], [0.5, 0.0]])
    np.testing.assert_allclose(beyond_resolution(r, np.array([1.0, 0.0])),
                               [[0.0, 2e-6], [-0.2, -8e-6], [0.0, 0.0]], atol=1e-15)


def test_confirm_refuses_a_fit_of_the_quantisation():
    # held-out residuals inside the cell (|r| < q/2 = 0.5) before; after, a smaller
    # squared error overall, bought by leaving the cell on every block
    from workbench.ident.evidence.confirm import Split

    L, nb = 20, 30
    block = np.arange(nb * L) // L
    sp = Split(train=block % 2 == 0, test=block % 2 == 1, block=block, block_len=L)
    pattern = np.tile([0.45, -0.45, 0.45, -0.45, 0.0], L // 5)
    before = np.tile(pattern, nb)[:, None]
    after = np.tile(np.where(np.arange(L) % 5 == 4, 0.6, 0.2 * np.sign(pattern)), nb)[:, None]
    b, a = SimpleNamespace(residuals=before), SimpleNamespace(residuals=after)
    plain = confirm(b, a, [0], np.ones(1), sp)
    assert plain["confirmed"] and "beyond_resolution" not in plain
    res = confirm(b, a, [0], np.ones(1), sp, steps=np.array([1.0]))
    br = res["beyond_resolution"]
    assert br["rose"] and br["p_rise"] < 0.005 and br["before"] == 0.0
    np.testing.assert_allclose(br["after"], 0.1 ** 2 / 5)
    assert not res["confirmed"] and res["p_value"] == plain["p_value"]
    # a real improvement shrinks the error beyond the cell as well: still confirmed
    ok = confirm(SimpleNamespace(residuals=3 * before), b, [0], np.ones(1), sp,
                 steps=np.array([1.0]))
    assert ok["confirmed"] and not ok["beyond_resolution"]["rose"]
    with pytest.raises(OptionError, match=r"steps = .*expected 1 quantisation steps"):
        confirm(b, a, [0], np.ones(1), sp, steps=np.array([1.0, 2.0]))
    for bad in (np.array([-1.0]), ["fine"], [np.nan]):
        with pytest.raises(OptionError, match="steps = "):
            confirm(b, a, [0], np.ones(1), sp, steps=bad)


def test_quantisation_step_finds_the_grid():
    from workbench.ident.data.noise import quantisation_step

    rng = np.random.default_rng(0)
    y = np.round(rng.normal(0, 0.02, 500) / 0.003) * 0.003 + 0.0015
    np.testing.assert_allclose(quantisation_step(y), 0.003, rtol=1e-9)
    assert quantisation_step(rng.normal(0, 0.02, 500)) == 0.0
    assert quantisation_step(np.ones(10)) == 0.0


@pytest.fixture(scope="module")
def short_lag_run():
    # a calibration run: upright_none, a subtle extra lag, 10 s at 500 Hz (15 held-out
    # blocks); refused by the Bonferroni pair of t and signed-rank tests (p = 0.011)
    return truth_run("upright_none", 205104, "actuator_lag", 1, rates=[200.0, 500.0],
                     min_s=10.0, max_s=30.0, max_samples=5000)


def test_short_balancing_run_confirms_the_lag(short_lag_run):
    meas, model, _, _ = short_lag_run
    d = diagnose(meas, model, auto=True, max_steps=2)
    # T1 and actuator_lag are one finding; the refit of the given value is named
    assert d.verdict["missing"] == ["plant.T1"]
    assert d.verdict["findings"][0]["cannot_be_told_apart_from"] == ["actuator_lag"]
    ho = next(it for it in d.iterations[1:] if it.get("added") == "plant.T1")["heldout"]
    # confirmed by the sign-flip test; the Bonferroni pair would have refused it
    assert ho["p_value"] < ho["alpha"] <= 2 * min(ho["p_t"], ho["p_wilcoxon"])


def test_held_out_near_miss_says_a_longer_run_would_decide(short_lag_run, monkeypatch):
    # a stricter held-out level than the default: the T1 refit removes most of the
    # misfit on the training blocks and fails only the held-out test, and the verdict
    # must say so instead of hiding behind "the library does not name it"
    import functools
    import sys

    dmod = sys.modules["workbench.ident.search.diagnose"]
    monkeypatch.setattr(dmod, "confirm", functools.partial(confirm, alpha=1e-6))
    meas, model, _, _ = short_lag_run
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert d.verdict["missing"] == []
    assert "plant.T1 removes" in d.verdict["reason"]
    assert "a longer run (more than 15 held-out blocks) would decide" in d.verdict["reason"]


def test_final_fit_withdraws_a_value_it_puts_back(short_lag_run, monkeypatch):
    # the final fit of the whole run decides last: a nominal value found off on the way
    # whose final 95 % interval holds the given value again is not named (here the final
    # interval of T1 is widened to hold it; the loop's own steps are unchanged)
    import dataclasses
    import sys

    dmod = sys.modules["workbench.ident.search.diagnose"]
    real = dmod._final_fit
    given = short_lag_run[1].plant["T1"]

    def widened(*args, **kw):
        fr, prm, prob = real(*args, **kw)
        j = fr.names.index("T1")
        ci = fr.ci95.copy()
        ci[j] = [min(ci[j, 0], 0.9 * given), max(ci[j, 1], 1.1 * given)]
        return dataclasses.replace(fr, ci95=ci), prm, prob

    monkeypatch.setattr(dmod, "_final_fit", widened)
    meas, model, _, _ = short_lag_run
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert any(it.get("added") == "plant.T1" and it["accepted"] for it in d.iterations)
    assert "plant.T1" not in d.verdict["missing"]
    assert ("plant.T1 was found off on the way, but the final fit of the whole run puts it "
            "back: T1 = ") in d.verdict["reason"]
    assert f"includes the given value {given:.4g}; not named" in d.verdict["reason"]


def test_truth_run_checks_its_inputs():
    with pytest.raises(OptionError, match="kind = 'sideways'"):
        truth_run("sideways", 0)
    with pytest.raises(ParameterError, match="unknown effect 'backlash'"):
        truth_run("upright_none", 0, hidden="backlash")
    with pytest.raises(ParameterError, match=r"wrong = \('rail', 1.1\); expected"):
        truth_run("hanging", 0, wrong=("rail", 1.1))
    with pytest.raises(ParameterError, match="outside effect = 'backlash'"):
        truth_run("hanging", 0, outside="backlash")
    with pytest.raises(ParameterError, match="hidden_values = {'T2': 0.002} without hidden"):
        truth_run("hanging", 0, hidden_values={"T2": 0.002})
    with pytest.raises(ParameterError, match="unknown key effects.actuator_second_order.r"):
        truth_run("hanging", 0, hidden="actuator_second_order", hidden_values={"r": 1.0})


def test_truth_run_takes_the_hidden_effects_values_for_the_call_only():
    kw = dict(rates=(200.0,), min_s=4.0, max_s=4.0, max_samples=800)
    _, model, truth, _ = truth_run("hanging", 0, "actuator_second_order",
                                   hidden_values={"T2": 0.0123}, **kw)
    assert truth.effects["actuator_second_order"] == {"T2": 0.0123}
    assert "actuator_second_order" not in model.effects
    _, _, truth, _ = truth_run("hanging", 0, "actuator_second_order", **kw)
    assert truth.effects["actuator_second_order"] == magnitude_values(
        "hanging", "actuator_second_order", 0)


def test_closed_loop_magnitudes_keep_the_balancing_loop_alive():
    # the open-loop clear actuator lag (a loop twice as slow) loses the pendulum
    assert magnitude_values("hanging", "actuator_lag", 0) == {"r": 2.0}
    assert magnitude_values("upright_none", "actuator_lag", 0) == DEFAULT_LIBRARY.get(
        "actuator_lag").kind_magnitudes["upright_none"][0] == {"r": 1.3}
    meas, model, truth, s = truth_run("upright_none", 4, hidden="actuator_lag", **SHORT)
    assert s["status"] == "ok" and truth.effects["actuator_lag"]["r"] == 1.3


def test_dead_time_in_a_balancing_log_is_found():
    # the one declared plant carries dead time in the closed-loop rig too
    meas, model, truth, s = truth_run("upright_none", 2, hidden="input_delay", **SHORT)
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert d.horizon["kind"] == "prediction"
    assert d.verdict["missing"] == ["input_delay"], d.verdict["reason"]
    acc = [it for it in d.iterations if it.get("accepted")]
    assert acc[0]["heldout"]["confirmed"] and acc[0]["ci_excludes_null"]


def _calibration():
    spec = importlib.util.spec_from_file_location("ident_calibration",
                                                  ROOT / "analyses" / "ident_calibration.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_confusion_counts_a_collinear_twin_as_the_hidden_effect(tmp_path, capsys):
    # actuator_lag is ranked as plant.T1, one finding with it: the matrix puts it in its
    # own column, not "nothing found"
    spec = importlib.util.spec_from_file_location("ident_confusion",
                                                  ROOT / "analyses" / "ident_confusion.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "confusion.json"
    assert mod.main(["--effects", "actuator_lag", "--noise-runs", "0", "--out",
                     str(out)]) == 0
    import json

    j = json.loads(out.read_text())
    assert [r["ranked_first"] for r in j["records"]] == ["plant.T1", "plant.T1"]
    assert all(r["found"] and "actuator_lag" in r["collinear_with"] for r in j["records"])
    assert j["correct"] == 2
    assert re.search(r"1 actuator_lag\s+2\s+\.\s+\.", capsys.readouterr().out)
    # a study already written is never replaced by accident
    with pytest.raises(SystemExit):
        mod.main(["--effects", "actuator_lag", "--noise-runs", "0", "--out", str(out)])
    assert "exists (an earlier study)" in capsys.readouterr().err


def test_calibration_quick_writes_rates_with_intervals(tmp_path, capsys):
    cal = _calibration()
    out = tmp_path / "cal"
    assert cal.main(["--quick", "--workers", "1", "--kinds", "upright_none",
                     "--out", str(out)]) == 0
    import json

    j = json.loads(out.with_suffix(".json").read_text())
    rows = {(r["kind"], r["rate"], r["truth"]): r for r in j["rows"]}
    fdr = rows[("upright_none", "false discovery", "model = truth")]
    assert fdr["runs"] + fdr["errors"] + fdr["no_log"] == j["settings"]["runs"]
    assert fdr["bound"] >= fdr["value"] and isinstance(fdr["target_met"], bool)
    assert 0.0 <= fdr["ci_low"] <= fdr["value"] <= fdr["ci_high"] <= 1.0
    assert "false discovery" in out.with_suffix(".md").read_text()
    assert "95 % CI" in capsys.readouterr().out
    # an existing study is refused before anything runs, unless --force
    before = out.with_suffix(".json").read_text()
    with pytest.raises(SystemExit):
        cal.main(["--quick", "--workers", "1", "--kinds", "upright_none", "--out", str(out)])
    assert "exists (an earlier study)" in capsys.readouterr().err
    assert out.with_suffix(".json").read_text() == before


def test_calibration_only_reruns_the_named_runs_of_a_study(tmp_path, capsys):
    cal = _calibration()
    with pytest.raises(SystemExit):
        cal.main(["--quick", "--workers", "1", "--kinds", "freeswing", "--only", "12345",
                  "--out", str(tmp_path / "x")])
    assert "--only 12345: not among the seeds" in capsys.readouterr().err
    out = tmp_path / "one"
    assert cal.main(["--quick", "--workers", "1", "--kinds", "freeswing", "--only", "0",
                     "--out", str(out)]) == 0
    j = __import__("json").loads(out.with_suffix(".json").read_text())
    assert [r["seed"] for r in j["runs"]] == [0] and j["planned_runs"] == 1
    assert "only the runs with seeds 0 of a study" in out.with_suffix(".md").read_text()


@pytest.mark.slow
def test_calibration_quick_every_kind(tmp_path):
    cal = _calibration()
    assert cal.main(["--quick", "--workers", "1", "--out", str(tmp_path / "cal")]) == 0


@pytest.mark.slow
def test_issue_case_upright_1khz_4096_counts_nothing_missing():
    from workbench.ident.data.measurements import from_arrays
    from workbench.model.params import Parameters
    from workbench.sim import paper_trajectory, track

    prm = Parameters.default().replace(quant_alpha=2 * np.pi / 4096, noise_std_alpha=1e-4,
                                       quant_x=1e-5, noise_std_x=1e-5)
    res = track(prm, paper_trajectory(prm), compensation="none", seed=3)
    meas = from_arrays(res.time, res.inputs, res.measurements[:, 1], res.measurements[:, 0])
    d = diagnose(meas, prm, auto=True)
    assert d.verdict["missing"] == [], d.verdict["reason"]


@pytest.mark.slow      # about 80-120 s: a whole diagnose loop on 30,000 samples
def test_coarse_encoder_balancing_log_fits_no_quantisation():
    # the default-budget calibration's one false discovery (1240 counts, 30 s at 1 kHz):
    # rod_inertia, angle_scale and plant.a lowered the held-out error (p 0.0042, 0.0035,
    # 0.0021) by predicting angles outside the measured quantisation cells
    meas, model, truth, s = truth_run("upright_none", 200025, rates=[1000.0], min_s=30,
                                      max_s=30, max_samples=30000)
    assert s["counts"] == 1240 and meas.n == 30000
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert d.verdict["missing"] == [], d.verdict["reason"]
    tested = [it for it in d.iterations if "candidate" in it]
    assert tested and {it["candidate"] for it in tested} & {"rod_inertia", "plant.a"}
    for it in tested:
        br = it["heldout"]["beyond_resolution"]
        assert not it["accepted"] and br["rose"] and br["p_rise"] < 0.005
        assert any("beyond the encoders' resolution rises" in w for w in it["why_not"])
    assert "beyond the encoders' resolution" in d.verdict["criterion"]


@pytest.mark.slow      # about 50 s: a diagnose set-up and ranking on 5000 samples
def test_refit_that_fits_the_quantisation_is_said_and_kept():
    # the true rod is 15 % longer than the model's; the refit of a on this
    # 3632-count balancing log comes out 10 % short of the model's, with an interval that
    # excludes the truth (analyses/refit_check.py)
    meas, model, truth, s = truth_run("upright_none", 200002, rates=[200.0, 500.0],
                                      min_s=10.0, max_s=30.0, max_samples=5000,
                                      wrong=("a", 1.15))
    assert s["counts"] == 3632
    d = diagnose(meas, model, refit=["a"])
    it = d.iterations[1]
    lo, hi = it["parameters"]["a"]["ci95"]
    assert not lo <= truth.plant["a"] <= hi
    assert it["beyond_resolution"]["rose"] and it["beyond_resolution"]["p_rise"] < 0.005
    w = d.verdict["refit_warning"]
    assert w == it["warning"] and "fits the encoders' quantisation" in w
    assert d.verdict["reason"].startswith(w)
    # kept as asked, not silently put back (the final fit uses the whole run, so its
    # value is the refit's on more data: within the training refit's interval)
    assert lo <= d.params_final.plant["a"] <= hi < model.plant["a"]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["hanging", "upright_observer"])
def test_other_kinds_truth_nothing_missing(kind):
    meas, model, truth, s = truth_run(kind, 11, rates=(1000.0,), min_s=10.0, max_s=10.0)
    d = diagnose(meas, model, auto=True)
    assert d.verdict["missing"] == [], d.verdict["reason"]


def test_real_free_swing_shared_record_verdict(shared_dir):
    from importlib.resources import files

    from workbench.ident.data.measurements import load_measurement
    from workbench.model.params import Parameters

    path = shared_dir / "data" / "multiarm-single-freeswing" / \
        "SingleDataFreeSwing_1_Dt_0_0001.mat"
    if not path.is_file():
        pytest.skip(f"{path} not present")
    # 60..67 s: the swing and its stop. On 60..64 s alone a refit of the given b (8 times
    # the authors' value) and Coulomb beside a refitted b cannot be told apart (scores
    # -121 and -119): the stop decides
    meas = load_measurement(path, columns="t=Theta1.time,alpha=Theta1.signals.values",
                            time_range="60:67", resample=1e-3)
    prm = Parameters.load(files("workbench") / "data" / "multiarm_freeswing_authors.toml")
    d = diagnose(meas, prm, auto=True, max_steps=2,
                 candidates=["joint_coulomb", "joint_quadratic_drag", "angle_offset"])
    assert d.horizon["kind"] == "simulation"
    assert d.problems["final"].carriage_fixed      # no x in the data: no invented kick
    assert d.final.x0[2] == 0.0 and d.final.x0[3] == 0.0
    assert "joint_coulomb" in d.verdict["missing"], d.verdict["reason"]
    first = d.iterations[1]
    assert first["candidate"] == "joint_coulomb" and first["accepted"]
    # the given viscous coefficient is questioned twice: as a candidate of its own (the
    # nominal values are candidates by default) and refitted beside the dry friction
    # (ranking.friction_partners). Dry friction with b refitted ranks first and is named;
    # b moves with it, and the verdict says so
    assert d.ranking.best.effect == "joint_coulomb"
    assert d.ranking.best.parameters["joint_viscous.b"]["refitted_with"] == "joint_coulomb"
    assert "joint_viscous.b" not in d.verdict["missing"]
    assert d.verdict["findings"][0]["name"] == "joint_coulomb"
    assert first["refitted_with"] == ["joint_viscous.b"]
    assert "joint_viscous.b" in d.verdict["refitted"]
    assert first["heldout"]["after"] < first["heldout"]["before"]
    assert first["converged"] and first["ci_excludes_null"]


@pytest.mark.parametrize("kind, outside", [("freeswing", "joint_cogging"),
                                           ("upright_none", "carriage_ripple")])
def test_effect_outside_the_library_is_said_with_what_remains(kind, outside):
    meas, model, truth, s = truth_run(kind, 1, outside=outside, **SHORT)
    assert outside in truth.effects and outside in truth.library
    assert outside not in DEFAULT_LIBRARY and model.library is DEFAULT_LIBRARY
    d = diagnose(meas, model, auto=True, max_steps=2)
    v = d.verdict
    assert v["unexplained"], v["reason"]
    assert "something is missing that the library does not name" in v["reason"]
    assert "nothing significant is missing" not in v["reason"]
    assert "Where:" in v["reason"] and "outside the noise band" in v["reason"]
    if v["missing"]:
        # a library effect that explains part of the misfit is named with what remains
        assert "% remains" in v["reason"]
        assert 0.0 <= v["unexplained_detail"]["explained"] < 1.0
    assert v["unexplained_detail"]["ratio"] > 1.5


def test_a_library_with_an_outside_effect_is_a_new_one():
    from workbench.errors import ParameterError as PE
    from workbench.studies.outside import OUTSIDE, OUTSIDE_LIBRARY

    eff = OUTSIDE_LIBRARY.get("joint_cogging")
    # its truth value and kinds are the class's
    assert OUTSIDE["joint_cogging"] == (eff, {"A": 0.003}, ("hanging", "freeswing"))
    lib = DEFAULT_LIBRARY.with_effects(eff)
    assert "joint_cogging" in lib and "joint_cogging" not in DEFAULT_LIBRARY
    assert lib == DEFAULT_LIBRARY.with_effects(eff) and lib != DEFAULT_LIBRARY
    with pytest.raises(PE, match="'joint_cogging' is already in the library"):
        lib.with_effects(eff)
    with pytest.raises(AttributeError, match="immutable"):
        lib._effects = {}


@pytest.mark.parametrize("key, factor, twin", [("a", 1.15, None), ("T1", 1.4, "actuator_lag")])
def test_wrong_nominal_value_is_named_as_such(key, factor, twin):
    from workbench.ident.fitting.simulate import multisine, synthetic_run
    from workbench.model.params import Parameters

    prm = Parameters.default()
    truth = prm.replace(**{key: prm.plant[key] * factor})
    t, u = multisine(4.0, 2e-3, seed=4)
    meas = synthetic_run(truth, t, u, [np.pi - 0.2, 0, 0, 0], seed=4)
    # the nominal values are candidates by default
    d = diagnose(meas, prm, auto=True, max_steps=1, candidates=["rod_inertia", "actuator_lag"])
    assert d.verdict["missing"][0] == f"plant.{key}", d.verdict["reason"]
    assert f"plant.{key} is off by +{100 * (factor - 1):.1f} %" in d.ranking.best.explanation
    np.testing.assert_allclose(d.params_final.plant[key], truth.plant[key], rtol=0.01)
    if twin:
        assert twin in d.verdict["findings"][0]["cannot_be_told_apart_from"]
        assert "one finding with" in d.verdict["reason"]


def test_calibration_table_made_again_from_a_study_json(tmp_path):
    cal = _calibration()
    runs = [{"kind": "freeswing", "hidden": None, "magnitude": None, "seed": 1, "status": "ok",
             "missing": [], "unexplained": False, "samples": 100,
             "sensors": {"rate_hz": 500.0}},
            {"kind": "freeswing", "hidden": "joint_viscous", "magnitude": 0, "seed": 2,
             "status": "ok", "missing": ["joint_viscous"], "unexplained": True,
             "samples": 100, "sensors": {"rate_hz": 500.0}}]
    study = {"settings": {"runs": 1, "det_runs": 1, "budget_min": None, "seed": 0,
                          "rates": [500.0], "min_s": 4.0, "max_s": 4.0, "max_samples": 2000,
                          "workers": 1},
             "wall_s": 1.0, "cut_short": False, "planned_runs": 2, "runs": runs}
    src = tmp_path / "study.json"
    src.write_text(__import__("json").dumps(study))
    with pytest.raises(SystemExit):
        cal.main(["--from-json", str(src), "--out", str(tmp_path / "study")])
    assert cal.main(["--from-json", str(src), "--out", str(tmp_path / "again")]) == 0
    rows = {r["truth"]: r for r in __import__("json").loads(
        (tmp_path / "again.json").read_text())["rows"]}
    assert rows["model = truth"]["count"] == 0 and rows["model = truth"]["runs"] == 1
    assert rows["joint_viscous (clear)"]["unexplained_too"] == 1
    assert "unexpl. too" in (tmp_path / "again.md").read_text()


def test_oracle_sees_a_fault_above_the_sensors_and_not_below():
    # the same run without noise: the model that is the truth follows it exactly
    clean, model, truth, s = truth_run("hanging", 3, **SHORT, clean=True)
    noisy = truth_run("hanging", 3, **SHORT)[0]
    assert np.ptp(clean.alpha - noisy.alpha) > 0 and clean.n == noisy.n
    null = effect_trace(clean, model, s)
    assert null["ratio"] < 1e-3 and not null["excited"]
    assert sensor_noise(s)["alpha"] >= s["quant_alpha"] / np.sqrt(12)
    # dry friction under a rich input leaves a trace far above the encoder's resolution
    clean, model, _, s = truth_run("hanging", 3, hidden="joint_coulomb", **SHORT, clean=True)
    seen = effect_trace(clean, model, s)
    assert seen["excited"] and seen["ratio"] > 5 * EXCITED_RATIO
    # while balancing the joint barely moves: viscous friction stays below the encoder's
    # resolution (the calibration counts such runs as not excited, apart)
    clean, model, _, s = truth_run("upright_none", 3, hidden="joint_viscous", **SHORT,
                                   clean=True)
    below = effect_trace(clean, model, s)
    assert below["horizon"] == "prediction" and not below["excited"]
    # a sensor effect is in the clean closed-loop outputs too
    clean, model, truth, s = truth_run("upright_none", 3, hidden="angle_offset", **SHORT,
                                       clean=True)
    off = truth.effects["angle_offset"]
    np.testing.assert_allclose(np.mean(clean.alpha - truth_run(
        "upright_none", 3, hidden=None, **SHORT, clean=True)[0].alpha), next(iter(off.values())),
        rtol=0.5)


def test_calibration_counts_detection_over_excited_runs_and_one_findings():
    cal = _calibration()
    base = {"kind": "hanging", "magnitude": 0, "status": "ok", "unexplained": False,
            "samples": 100, "sensors": {"rate_hz": 500.0}}
    runs = [{**base, "hidden": "angle_offset", "seed": 1, "missing": ["angle_scale"],
             "findings": [{"name": "angle_scale",
                           "cannot_be_told_apart_from": ["angle_offset"]}],
             "oracle": {"ratio": 5.0, "excited": True}},
            {**base, "hidden": "angle_offset", "seed": 2, "missing": ["angle_scale"],
             "findings": [{"name": "angle_scale", "cannot_be_told_apart_from": []}],
             "oracle": {"ratio": 3.0, "excited": True}},
            {**base, "hidden": "angle_offset", "seed": 3, "missing": [], "findings": [],
             "oracle": {"ratio": 0.2, "excited": False}}]
    row = [r for r in cal.summarise(runs) if r["truth"] == "angle_offset (clear)"][0]
    assert (row["count"], row["runs"], row["made"], row["not_excited"]) == (1, 2, 3, 1)
    assert row["other_named"] == 1 and row["found_all"] == 1
    assert row["oracle_ratio"] == [0.2, 5.0]
    assert "not excited" not in cal.table([row]) and "2 / 3" in cal.table([row])
    pooled = [r for r in cal.summarise(runs) if "pooled" in r["truth"]][0]
    # pooled over the kind's effects, judged on the one-sided lower bound
    assert (pooled["count"], pooled["runs"]) == (1, 2) and not pooled["target_met"]
    none = [r for r in cal.summarise(runs[2:]) if r["rate"] == "detection"][0]
    assert none["runs"] == 0 and "not excited" in cal.table([none])


def test_calibration_counts_not_excited_extra_rounds_in_the_excited_column_only():
    cal = _calibration()
    base = {"kind": "upright_none", "hidden": "rod_inertia", "magnitude": 0,
            "samples": 100, "sensors": {"rate_hz": 200.0}}
    # an ordinary round (diagnosed, then judged), and three extra rounds: one excited and
    # diagnosed, two the oracle found not excited (never diagnosed)
    runs = [{**base, "seed": 1, "status": "ok", "missing": [], "findings": [],
             "unexplained": False, "oracle": {"ratio": 0.3, "excited": False}},
            {**base, "seed": 2, "status": "ok", "missing": ["rod_inertia"], "findings": [],
             "unexplained": True, "excited_only": True,
             "oracle": {"ratio": 4.0, "excited": True}},
            {**base, "seed": 3, "status": "not excited", "missing": None,
             "excited_only": True, "oracle": {"ratio": 0.1, "excited": False},
             "samples": 50},
            {**base, "seed": 4, "status": "not excited", "missing": None,
             "excited_only": True, "oracle": {"ratio": 0.2, "excited": False}}]
    rows = {r["truth"]: r for r in cal.summarise(runs)}
    for row in (rows["rod_inertia (clear)"], rows["every library effect (pooled)"]):
        assert (row["excited"], row["judged"], row["not_excited"]) == (1, 4, 3)
        assert (row["count"], row["runs"], row["made"], row["found_all"]) == (1, 1, 2, 1)
        assert (row["errors"], row["no_log"], row["unexplained_too"]) == (0, 0, 1)
        assert row["oracle_ratio"] == [0.1, 4.0] and row["samples"] == [50, 100]
    line = cal.table([rows["rod_inertia (clear)"]]).splitlines()[-1].split()
    # excited 1 / 4, k / n 1 / 1, found, all runs 1 / 2
    assert line[4:7] == ["1", "/", "4"] and line[8:11] == ["1", "/", "1"]
    assert "1 / 2" in " ".join(line)
    # every extra run not excited: no detection rate, the row says so
    none = cal.summarise(runs[2:])[0]
    assert (none["runs"], none["made"], none["judged"]) == (0, 0, 2)
    assert "not excited" in cal.table([none])


def _plan_args(**kw):
    from argparse import Namespace

    cal = _calibration()
    a = dict(runs=3, det_runs=2, excited_runs=0, kinds=["freeswing", "upright_none"],
             rates=[500.0], min_s=4.0, max_s=4.0, max_samples=2000, max_steps=2,
             range_runs=1, seed=1, quick=False)
    return cal, Namespace(**{**a, **kw})


def test_calibration_plan_without_extra_rounds_is_the_study_as_before():
    cal, args = _plan_args()
    jobs = cal.plan(args)
    # the order of the study before --excited-runs (seed 1; the kinds numbered as given:
    # freeswing 0, upright_none 1); a detection round is 14 + 1 + 1 (freeswing) or
    # 16 + 2 + 1 runs, placed before null rounds 0 and 2 (of 4: the range run is third)
    fs, up = 1_000_000, 1_100_000
    def rnd(base, n_eff, n_wrong, outs, i):
        return ([base + 1000 * (e + 1) + 100 * m + i for e in range(n_eff) for m in (0, 1)]
                + [base + 60_000 + 1000 * (w + 1) + i for w in range(n_wrong)]
                + [base + 50_000 + 1000 * (o + 1) + i for o in range(outs)])
    want = (rnd(fs, 7, 1, 1, 0) + rnd(up, 8, 2, 1, 0) + [fs, up, fs + 1, up + 1]
            + rnd(fs, 7, 1, 1, 1) + rnd(up, 8, 2, 1, 1) + [fs + 70_000, up + 70_000, fs + 2,
                                                            up + 2])
    assert [j["seed"] for j in jobs] == want
    assert not any("excited_only" in j for j in jobs)


def test_calibration_plan_puts_extra_rounds_last_interleaved_with_fresh_seeds():
    cal, args = _plan_args(excited_runs=2)
    before = cal.plan(_plan_args()[1])
    jobs = cal.plan(args)
    assert jobs[:len(before)] == before
    extra = jobs[len(before):]
    assert all(j["excited_only"] for j in extra)
    # per round and kind: every effect and magnitude and the wrong values, not outside
    assert len(extra) == 2 * (7 * 2 + 1 + 8 * 2 + 2)
    assert not any(j.get("outside") or (j["hidden"] is None and not j.get("wrong"))
                   for j in extra)
    assert {j["seed"] % 100 for j in extra} == {2, 3}
    assert [j["kind"] for j in extra[:4]] == ["freeswing", "upright_none"] * 2
    # a cut within a round leaves both kinds within a run of each other
    for n in (7, 30):
        cut = [j["kind"] for j in extra[:n]]
        assert abs(cut.count("freeswing") - cut.count("upright_none")) <= 1
    # seeds unique over every row up to 30 detection rounds
    for d in (0, 2, 30):
        _, a = _plan_args(kinds=list(cal.KINDS), runs=60, det_runs=d, excited_runs=30 - d,
                          range_runs=30)
        seeds = [j["seed"] for j in cal.plan(a)]
        assert len(seeds) == len(set(seeds))


def test_calibration_merge_assembles_one_plan_and_says_which_code_made_which_runs(tmp_path,
                                                                                 capsys):
    import json

    cal, args = _plan_args()
    jobs = cal.plan(args)
    settings = {**vars(args), "workers": 2, "budget_min": None}

    def rec(j, missing=()):
        return {**j, "opts": None, "status": "ok", "missing": list(missing),
                "unexplained": False, "samples": 2000, "sensors": {"rate_hz": 500.0}}

    # the first study cut after half its runs, without a recorded commit; the second ran
    # the rest and one run again, whose verdict changed
    half = len(jobs) // 2
    k = next(i for i, j in enumerate(jobs) if j["hidden"] is None
             and not (j.get("wrong") or j.get("outside") or j.get("range")))
    assert k < half
    a = {"settings": {**settings, "budget_min": 5.0}, "wall_s": 60.0, "cut_short": True,
         "planned_runs": len(jobs), "runs": [rec(j) for j in jobs[:half]]}
    b = {"settings": {**settings, "commit": "bbbbbbb", "only": [j["seed"] for j in jobs]},
         "wall_s": 30.0, "cut_short": False, "planned_runs": len(jobs) - half + 1,
         "runs": [{**rec(j), "commit": "bbbbbbb"} for j in jobs[half:]]
         + [{**rec(jobs[k], ["angle_scale"]), "commit": "bbbbbbb"}]}
    fa, fb = tmp_path / "a.json", tmp_path / "b.json"
    fa.write_text(json.dumps(a))
    fb.write_text(json.dumps(b))
    out = tmp_path / "ab"
    assert cal.main(["--merge", f"{fa}=aaaaaaa", str(fb), "--out", str(out)]) == 0
    j = json.loads(out.with_suffix(".json").read_text())
    assert sorted(r["seed"] for r in j["runs"]) == sorted(x["seed"] for x in jobs)
    assert not j["cut_short"] and j["planned_runs"] == len(jobs) and j["wall_s"] == 90.0
    assert [(m["commit"], m["kept"]) for m in j["settings"]["merged_from"]] == [
        ("aaaaaaa", half - 1), ("bbbbbbb", len(jobs) - half + 1)]
    (rc,) = j["rechecked"]
    assert rc["seed"] == jobs[k]["seed"] and not rc["same"] and rc["row"] == "null"
    assert rc["before"]["commit"] == "aaaaaaa" and rc["after"]["missing"] == ["angle_scale"]
    head = out.with_suffix(".md").read_text()
    assert "assembled by --merge" in head and "0 with the same verdict" in head
    null = next(r for r in j["rows"] if r["truth"] == "model = truth"
                and r["kind"] == jobs[k]["kind"])
    # its null row: two runs of the first study, the third and the changed one of the second
    assert null["count"] == 1 and null["commits"] == {"aaaaaaa": 1, "bbbbbbb": 2}
    # a third part made by the same code as the second: runs kept are counted per part
    fb2 = tmp_path / "b2.json"
    fb2.write_text(json.dumps({**b, "runs": [{**rec(jobs[-1]), "commit": "bbbbbbb"}]}))
    assert cal.main(["--merge", f"{fa}=aaaaaaa", str(fb), str(fb2), "--out",
                     str(tmp_path / "abb")]) == 0
    j = json.loads((tmp_path / "abb.json").read_text())
    assert [(m["commit"], m["kept"]) for m in j["settings"]["merged_from"]] == [
        ("aaaaaaa", half - 1), ("bbbbbbb", len(jobs) - half), ("bbbbbbb", 1)]
    # studies of another plan, a commit the study contradicts, one study: refused
    fc = tmp_path / "c.json"
    fc.write_text(json.dumps({**b, "settings": {**b["settings"], "max_steps": 3}}))
    for argv, msg in (([str(fa), str(fc)], "max_steps = 3, but .* has 2"),
                      ([str(fa), f"{fb}=ccccccc"], "records commit bbbbbbb"),
                      ([str(fa)], "expected two or more")):
        with pytest.raises(SystemExit):
            cal.main(["--merge", *argv, "--out", str(tmp_path / "x")])
        assert re.search(msg, capsys.readouterr().err)
    assert not (tmp_path / "x.json").exists()


def test_calibration_extra_rounds_per_kind():
    cal, _ = _plan_args()
    kinds = ["freeswing", "upright_none"]
    assert cal._parse_extra(["3"], kinds) == {"freeswing": 3, "upright_none": 3}
    assert cal._parse_extra(["upright_none=4", "1"], kinds) == {"freeswing": 1,
                                                                 "upright_none": 4}
    for bad, msg in ((["hanging=2"], "not among"), (["x"], "expected N or KIND=N"),
                     (["freeswing=-1"], "expected N >= 0")):
        with pytest.raises(ValueError, match=msg):
            cal._parse_extra(bad, kinds)
    _, args = _plan_args(excited_runs={"freeswing": 1, "upright_none": 3})
    extra = [j for j in cal.plan(args) if j.get("excited_only")]
    assert sum(j["kind"] == "freeswing" for j in extra) == 1 * (7 * 2 + 1)
    assert sum(j["kind"] == "upright_none" for j in extra) == 3 * (8 * 2 + 2)
    # an older study's settings (one int for every kind) still read
    assert cal.extra_rounds(2, kinds) == {"freeswing": 2, "upright_none": 2}


@pytest.mark.parametrize("seed, hidden, excited", [
    (7000, "rod_inertia", False),
    pytest.param(2000, "joint_coulomb", True, marks=pytest.mark.slow)])
def test_calibration_extra_round_judges_on_the_loops_horizon_before_diagnosing(seed, hidden,
                                                                               excited):
    cal = _calibration()
    opts = {"rates": [200.0], "min_s": 10.0, "max_s": 10.0, "max_samples": 2000,
            "max_steps": 2}
    job = {"kind": "upright_none", "hidden": hidden, "magnitude": 0, "seed": seed,
           "opts": opts}
    # the ordinary round: diagnose, then the oracle on the horizon diagnose used
    ordinary = cal.one(job)
    extra = cal.one({**job, "excited_only": True})
    assert ordinary["status"] == "ok" and extra["oracle"] == ordinary["oracle"]
    assert extra["oracle"]["excited"] is excited
    if excited:
        assert extra["status"] == "ok" and extra["missing"] == ordinary["missing"]
    else:
        assert (extra["status"], extra["missing"]) == ("not excited", None)
        assert "findings" not in extra and "error" not in extra
        assert extra["samples"] == ordinary["samples"]


def test_calibration_refuses_extra_rounds_whose_seeds_collide(tmp_path, monkeypatch, capsys):
    cal = _calibration()

    def run(job):
        raise RuntimeError("the study started")

    # a study that gets past the checks fails at once instead of running
    monkeypatch.setattr(cal, "one", run)
    for bad, said in ((["--det-runs", "50", "--excited-runs", "51"], "sharing the seeds"),
                      (["--excited-runs", "-1"], "--excited-runs '-1'; expected N >= 0")):
        with pytest.raises(SystemExit):
            cal.main(bad + ["--workers", "1", "--out", str(tmp_path / "c")])
        assert said in capsys.readouterr().err
    with pytest.raises(RuntimeError, match="started"):
        cal.main(["--det-runs", "50", "--excited-runs", "50", "--workers", "1",
                  "--out", str(tmp_path / "c")])


def test_near_tied_candidates_are_tried_in_the_order_of_their_heldout_error():
    from types import SimpleNamespace as NS

    from workbench.ident.search.diagnose import near_tie_order

    fits = {n: NS(err=e) for n, e in (("input_delay", 0.53), ("actuator_second_order", 0.39),
                                      ("rod_inertia", 0.1))}
    sig = [NS(effect="input_delay", score=-1081.1, fit=fits["input_delay"]),
           NS(effect="actuator_second_order", score=-1077.0, fit=fits["actuator_second_order"]),
           NS(effect="rod_inertia", score=-105.1, fit=fits["rod_inertia"])]
    order, tie = near_tie_order(sig, lambda f: f.err)
    # rod_inertia's held-out error is lowest, but its score is no tie: it stays last
    assert [c.effect for c in order] == ["actuator_second_order", "input_delay", "rod_inertia"]
    assert [c["effect"] for c in tie["candidates"]] == ["actuator_second_order", "input_delay"]
    # already in held-out order, or clearly ahead: the score's order, no tie recorded
    assert near_tie_order(sig[1:], lambda f: f.err)[1] is None
    # one finding (the data cannot tell them apart): the best scored is named first,
    # unless another leaves a held-out error lower by more than ONE_FINDING_MARGIN
    sig[0].collinear_with = ["actuator_second_order"]
    order, tie = near_tie_order(sig, lambda f: f.err)
    assert [c.effect for c in order] == ["actuator_second_order", "input_delay", "rod_inertia"]
    fits["actuator_second_order"].err = 0.53 * (1 - ONE_FINDING_MARGIN / 2)
    assert near_tie_order(sig, lambda f: f.err) == (sig, None)
    fits["actuator_second_order"].err = 0.39
    sig[0].collinear_with = []
    sig[1].score = -900.0
    assert near_tie_order(sig, lambda f: f.err) == (sig, None)


def test_calibration_keeps_the_range_runs_apart():
    cal = _calibration()
    base = {"kind": "upright_none", "hidden": None, "magnitude": None, "status": "ok",
            "unexplained": False, "samples": 600000, "sensors": {"rate_hz": 10000.0}}
    runs = [{**base, "seed": 1, "missing": []},
            {**base, "seed": 2, "missing": ["actuator_lag"], "range": True}]
    rows = {r["truth"]: r for r in cal.summarise(runs)}
    assert rows["model = truth"]["count"] == 0 and rows["model = truth"]["runs"] == 1
    wide = rows["model = truth, 1-10 kHz, 10 s-5 min (size guard)"]
    assert (wide["count"], wide["runs"], wide["rate"]) == (1, 1, "false discovery")


def test_explained_share_never_reads_all_or_nothing_unless_it_is():
    from workbench.ident.search.diagnose import _share

    assert _share(0.995) == ("99.5 %", "0.5 %")
    assert _share(0.9999) == ("99.99 %", "0.01 %")
    assert _share(0.98) == ("98 %", "2 %")
    assert _share(1.0) == ("100 %", "0 %") and _share(0.0) == ("0 %", "100 %")


# -- the calibration's misses (per-kind magnitudes, one finding, the start state) ---------
CAL = {"rates": (200.0, 500.0), "min_s": 10.0, "max_s": 30.0, "max_samples": 5000}


def test_magnitude_values_per_kind_and_checks():
    # a free swing has its own quadratic drag; the hanging run keeps the library's
    assert magnitude_values("hanging", "joint_quadratic_drag", 0) == {"c": 0.04}
    assert magnitude_values("freeswing", "joint_quadratic_drag", 0) == JointQuadraticDrag.\
        kind_magnitudes["freeswing"][0] == {"c": 1e-4}
    assert magnitude_values("freeswing", "joint_viscous", 1) == {"b": 2e-3}
    assert magnitude_values("upright_observer", "input_delay", 0) == {"d": 0.003}
    assert magnitude_values("upright_none", "input_delay", 0) == {"d": 0.02}
    with pytest.raises(OptionError, match="kind = 'sideways'"):
        magnitude_values("sideways", "joint_viscous", 0)
    with pytest.raises(OptionError, match="magnitude = 2; expected 0"):
        magnitude_values("hanging", "joint_viscous", 2)
    with pytest.raises(ParameterError, match="hidden = 'backlash' has no magnitudes"):
        magnitude_values("hanging", "backlash", 0)


@pytest.mark.parametrize("magnitude", [0, 1])
def test_free_swing_quadratic_drag_found_at_its_own_magnitudes(magnitude):
    # calibration seeds 104000 / 104100: the hanging run's c = 0.04 N m s^2 stopped the
    # swing within seconds and was missed (an unexplained misfit instead)
    seed = 100_000 + 4000 + 100 * magnitude
    meas, model, truth, _ = truth_run("freeswing", seed, "joint_quadratic_drag", magnitude,
                                      **CAL)
    assert truth.effects["joint_quadratic_drag"]["c"] < 1e-3
    d = diagnose(meas, model, auto=True, max_steps=2)
    # found, or named as one finding with a refit of the given viscous value that the
    # data cannot tell apart from it (the calibration counts both as found: at c = 3e-6
    # the drag leaves 1.7..3.9 times the noise, as much as a 2 % larger b)
    named = {f["name"]: f["cannot_be_told_apart_from"] for f in d.verdict["findings"]}
    assert d.verdict["missing"] in (["joint_quadratic_drag"], ["joint_viscous.b"]), \
        d.verdict["reason"]
    assert ("joint_quadratic_drag" in named
            or "joint_quadratic_drag" in named["joint_viscous.b"]), d.verdict["reason"]
    if magnitude == 0:
        assert d.verdict["missing"] == ["joint_quadratic_drag"], d.verdict["reason"]
    assert not d.verdict["unexplained"]


def test_candidate_fit_starts_from_the_state_read_off_the_data():
    # calibration seed 9100: the model without the hidden acceleration limit fits an
    # absurd initial state (the carriage at -3.7 m/s); the limit's fit stalled there
    meas, model, truth, _ = truth_run("hanging", 9100, "acceleration_limit", 1, **CAL)
    base, w, prob = fit_base(meas, model)
    assert abs(base.x0[3]) > 1.0
    fr, p = fit_candidate(meas, model, base, "acceleration_limit", w, prob.horizon,
                          evidence={"xdd_abs_q95": 1.3})
    np.testing.assert_allclose(fr.value("acceleration_limit.a_max"), 1.2, rtol=0.02)
    assert score_against(base, fr, 1)["score"] < -1000
    # better_state picks the lower-cost state and refuses an empty list
    bad = p.x0_guess.copy()
    bad[3] = -3.7
    np.testing.assert_array_equal(p.better_state([bad, p.x0_guess], theta=fr.theta),
                                  p.x0_guess)
    with pytest.raises(OptionError, match="states is empty"):
        p.better_state([])


@pytest.mark.slow      # about 12 s: a whole diagnose loop on 4811 samples
def test_subtle_acceleration_limit_found_alone():
    meas, model, truth, _ = truth_run("hanging", 9100, "acceleration_limit", 1, **CAL)
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert d.verdict["missing"] == ["acceleration_limit"], d.verdict["reason"]
    assert not d.verdict["unexplained"]


def _cand(effect, V, tau, resid):
    fit = SimpleNamespace(V=V, tau=tau, n_samples=resid.shape[0], residuals=resid)
    return Candidate(effect=effect, score=V / tau + np.log(resid.shape[0] / tau),
                     parameters={f"{effect}.p": {}}, fit=fit)


def test_collinear_candidates_compared_on_one_tau():
    # the numbers of calibration seed 11100 (angle_offset subtle): equal V to 7 in 3300,
    # the scores 527 apart only because the autocorrelation times differ (1.0 and 1.19)
    rng = np.random.default_rng(0)
    r0 = rng.normal(size=(1823, 1))
    base = SimpleNamespace(residuals=r0, fit_percent={"alpha": 90.0})
    corr = 0.6 * r0 + 1e-3 * rng.normal(size=r0.shape)
    a = _cand("angle_scale", -3308.5, 1.0, r0 - corr)
    b = _cand("angle_offset", -3301.1, 1.187, r0 - corr * 1.001)
    assert abs(a.score - b.score) > 500
    _collinearity(base, [a, b], {"alpha": 1.0})
    assert a.collinear_with == ["angle_offset"] and b.collinear_with == ["angle_scale"]
    # the clear magnitude (seed 11000): V 240 apart, told apart although as parallel
    a = _cand("angle_offset", -7517.6, 1.076, r0 - corr)
    b = _cand("angle_scale", -7277.3, 5.567, r0 - corr * 1.001)
    _collinearity(base, [a, b], {"alpha": 1.0})
    assert a.collinear_with == [] and b.collinear_with == []


@pytest.mark.slow      # about 15 s: two diagnose loops
def test_offset_and_scale_one_finding_when_close():
    # subtle offset near the hanging position: one finding naming both
    meas, model, _, _ = truth_run("hanging", 11100, "angle_offset", 1, **CAL)
    v = diagnose(meas, model, auto=True, max_steps=2).verdict
    assert len(v["findings"]) == 1, v["reason"]
    f = v["findings"][0]
    assert {f["name"], *f["cannot_be_told_apart_from"]} == {"angle_offset", "angle_scale"}
    assert "the data cannot tell them apart" in v["reason"]
    # clear offset: found alone
    meas, model, _, _ = truth_run("hanging", 11000, "angle_offset", 0, **CAL)
    v = diagnose(meas, model, auto=True, max_steps=2).verdict
    assert v["findings"] == [{"name": "angle_offset", "cannot_be_told_apart_from": []}]


def test_wrong_rod_length_in_a_free_swing_refitted_from_the_candidates_state():
    # the base fit's initial state made up for the wrong rod length (alpha_dot 5 rad/s
    # where the swing starts at rest); the refit of plant.a that started from it with the
    # ranking's a fell into a worse minimum and kept the start (seed found in the
    # false-discovery and wrong-value check of the default candidates)
    meas, model, truth, s = truth_run("freeswing", 900101, rates=(200.0, 500.0), min_s=10.0,
                                      max_s=30.0, max_samples=5000, wrong=("a", 1.15))
    d = diagnose(meas, model, auto=True, max_steps=1)
    assert d.verdict["missing"] == ["plant.a"], d.verdict["reason"]
    step = d.iterations[1]
    assert step["candidate"] == "plant.a" and step["kept"] == "refit" and step["accepted"]
    np.testing.assert_allclose(d.params_final.plant["a"], truth.plant["a"], rtol=0.01)


@pytest.mark.slow
def test_after_an_actuator_finding_the_weights_are_reestimated():
    # a second-order velocity loop leaves x 100 times its noise under the nominal model:
    # with the nominal model's loose x weight kept, the next step set the dry friction to
    # zero to "explain" what the window states traded away
    meas, model, _, _ = truth_run("upright_none", 206000, "actuator_second_order", 0,
                                  **{**CAL, "rates": (200.0, 500.0)})
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert d.verdict["missing"] == ["actuator_second_order"]
    step = d.iterations[1]
    assert step["reweighted"]["weights"]["x"] < 0.1 * d.settings["weights_initial"]["x"]
    assert "final weights" in d.history_table()


def test_truth_pair_is_the_run_and_its_noise_free_twin_from_one_simulation():
    from workbench.studies.truth import truth_pair

    for kind in ("hanging", "upright_none"):
        meas, clean, model, truth, s = truth_pair(kind, 5, hidden="angle_offset", **SHORT)
        alone = truth_run(kind, 5, hidden="angle_offset", **SHORT)
        np.testing.assert_array_equal(meas.outputs, alone[0].outputs)
        np.testing.assert_array_equal(
            clean.outputs, truth_run(kind, 5, hidden="angle_offset", **SHORT,
                                     clean=True)[0].outputs)
        assert s == alone[3] and truth.effects == alone[2].effects
        assert np.ptp(meas.alpha - clean.alpha) > 0


# -- restart states of the prediction windows ------------------------------------------------
@pytest.fixture(scope="module")
def null_balancing_run():
    # a calibration null run (8880 counts, 500 Hz): the model is the truth
    from workbench.studies.truth import truth_run

    return truth_run("upright_none", 200000, None, 0, rates=[200.0, 500.0], min_s=10.0,
                     max_s=30.0, max_samples=5000)


def test_fitted_restart_states_remove_the_dry_friction_bias(null_balancing_run):
    from workbench.ident.fitting.problem import FitProblem
    from workbench.studies.truth import sensor_noise

    meas, model, truth, s = null_balancing_run
    w = {nm: v for nm, v in sensor_noise(s).items()}
    z = {}
    for it in (0, 3):
        prob = FitProblem(meas, model, weights=w, restart_iterations=it)
        assert prob.horizon.kind == "prediction"
        f = prob.fit(["joint_coulomb.m_R0"])
        z[it] = (f.values[0] - model.effects["joint_coulomb"]["m_R0"]) / f.stderr[0]
    # restarted from differentiated angles the refit sits over 3 standard errors low
    # (analyses/restart_bias.py, seed 200000); from the fitted window states it does not
    assert z[0] < -3.0
    assert abs(z[3]) < 1.0


def test_fitted_restart_states_follow_the_clean_run_better(null_balancing_run):
    from workbench.ident.fitting.problem import restart_states
    from workbench.ident.fitting.simulate import state_estimate
    from workbench.ident.fitting.model import pendulum_model
    from workbench.studies.truth import sensor_noise, truth_pair

    meas, clean, model, truth, s = truth_pair("upright_none", 200000, None, 0,
                                              rates=[200.0, 500.0], min_s=10.0, max_s=30.0,
                                              max_samples=5000)
    w = sensor_noise(s)
    k = 68
    st = restart_states(meas, truth, k, w, (0, 1, 2, 3))
    raw = state_estimate(meas, pendulum_model(tuple(truth.effects)))[::k, :4]
    # the true alpha_dot at the restarts: from the noise-free run's fitted states
    ref = restart_states(clean, truth, k, w, (0, 1, 2, 3))
    err_fit = np.sqrt(np.mean((st[:, 1] - ref[:, 1]) ** 2))
    err_raw = np.sqrt(np.mean((raw[:, 1] - ref[:, 1]) ** 2))
    assert st.shape == (int(np.ceil(meas.n / k)), 4)
    assert err_fit < 0.5 * err_raw


def test_restart_iterations_must_be_a_count(null_balancing_run):
    from workbench.errors import OptionError
    from workbench.ident.fitting.problem import FitProblem

    meas, model, _, _ = null_balancing_run
    for bad in (-1, 1.5, True):
        with pytest.raises(OptionError, match="restart_iterations"):
            FitProblem(meas, model, restart_iterations=bad)


def test_criterion_gradient_matches_finite_differences_once_restarts_are_fitted(
        null_balancing_run):
    from workbench.errors import OptionError
    from workbench.ident.fitting.problem import FitProblem
    from workbench.studies.truth import sensor_noise

    meas, model, _, s = null_balancing_run
    w = sensor_noise(s)
    fitted = FitProblem(meas, model, weights=w)
    raw = FitProblem(meas, model, weights=w, restart_iterations=0)
    for nm in ("a", "joint_coulomb.m_R0"):
        g = fitted.gradient_check(nm)
        np.testing.assert_allclose(g["analytic"], g["finite_difference"], rtol=1e-3)
        assert g["cosine"] > 0.999
    # from the differentiated angles the first-order projection misleads the fit's steps
    g = raw.gradient_check("a")
    assert abs(g["analytic"] / g["finite_difference"] - 1) > 0.1
    with pytest.raises(OptionError, match="rel_step"):
        fitted.gradient_check("a", rel_step=0.5)


def test_truth_run_without_quantisation_keeps_the_error_rms():
    from workbench.errors import OptionError
    from workbench.studies.truth import sensor_noise

    meas, _, _, s = truth_run("hanging", 3, **SHORT)
    white, _, _, w = truth_run("hanging", 3, **SHORT, quantise=False)
    np.testing.assert_allclose(sensor_noise(w)["alpha"], sensor_noise(s)["alpha"])
    assert w["quant_alpha"] == 0.0 and w["quantised"] is False
    # the quantised angle sits on the encoder grid, the white one does not
    q = s["quant_alpha"]

    def on_grid(a):
        return np.allclose(a / q, np.round(a / q), atol=1e-6)

    assert on_grid(meas.alpha) and not on_grid(white.alpha)
    with pytest.raises(OptionError, match="quantise"):
        truth_run("hanging", 3, **SHORT, quantise="no")


def test_restart_states_under_the_right_model_let_the_right_candidate_win():
    # a rod inertia in the truth: with the restart states fitted under the nominal model
    # (shared by the ranking's candidates, no alternation) the refit of a fits better
    # than the rod inertia's; under the truth, and after one alternation (the default),
    # the rod inertia reaches the truth's criterion (analyses/restart_sharing.py, 307001)
    from workbench.studies.truth import sensor_noise

    meas, model, truth, s = truth_run("upright_observer", 307001, "rod_inertia", 0,
                                      rates=[200.0, 500.0], min_s=10.0, max_s=30.0,
                                      max_samples=5000)
    w = sensor_noise(s)
    eff = tuple(model.effects) + ("rod_inertia",)
    v_truth = FitProblem(meas, truth, weights=w).evaluate().V
    V = {}
    for under, rp, alt in (("shared", None, 0), ("truth", truth, 0),
                           ("alternated", None, 1)):
        fa = FitProblem(meas, model, weights=w, restart_params=rp, alternations=alt
                        ).fit(["a"])
        fr = FitProblem(meas, model, effects=eff, weights=w, restart_params=rp,
                        alternations=alt).fit(["rod_inertia.r"])
        assert fa.alternations == fr.alternations == alt
        V[under] = (fa.V, fr.V)
    assert V["shared"][0] < V["shared"][1]
    for under in ("truth", "alternated"):
        assert V[under][1] < V[under][0]
        np.testing.assert_allclose(V[under][1], v_truth, atol=1.0)
    with pytest.raises(OptionError, match="restart_params"):
        FitProblem(meas, model, restart_params={"a": 0.5})
    with pytest.raises(OptionError, match="alternations = -1"):
        FitProblem(meas, model, alternations=-1)
    with pytest.raises(OptionError, match="alternations = 0.5"):
        FitProblem(meas, model).fit(["a"], alternations=0.5)


def test_alternation_leaves_the_problem_and_an_initial_state_fit_alone(null_balancing_run):
    from workbench.studies.truth import sensor_noise

    meas, model, _, s = null_balancing_run
    prob = FitProblem(meas, model, weights=sensor_noise(s))
    before = prob.xhat.copy()
    f0 = prob.fit(prob.x0_names(), max_nfev=5)
    assert f0.alternations == 0          # only the initial state: nothing to alternate
    fa = prob.fit(["a"], max_nfev=10)
    assert fa.alternations == 1 and fa.nfev > 0
    np.testing.assert_array_equal(prob.xhat, before)
    assert prob.evaluate().alternations == 0


def test_ranking_fits_each_candidate_in_its_own_weights():
    # a second-order velocity loop on a balancing run (200 Hz, 1272 counts): in the given
    # model's weights (x loose: the missing effect spoils it) a dead time looked as good
    # and was named with T1; each candidate refitted in its own ML weights finds the loop
    # (calibration seed 206007; the JSON of the study before FitProblem.alternate's
    # weights named input_delay and plant.T1)
    from workbench.ident.search.diagnose import diagnose

    meas, model, _, _ = truth_run("upright_none", 206007, "actuator_second_order", 0,
                                  rates=[200.0, 500.0], min_s=10.0, max_s=30.0,
                                  max_samples=5000)
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert d.verdict["missing"] == ["actuator_second_order"]


def test_alternation_weights_are_checked_and_not_kept(null_balancing_run):
    from workbench.studies.truth import sensor_noise

    meas, model, _, s = null_balancing_run
    w = sensor_noise(s)
    prob = FitProblem(meas, model, weights=w)
    f = prob.fit(["a"], max_nfev=10, alternations=0)
    loose = {nm: 10 * v for nm, v in prob.weights.items()}
    fa = prob.alternate(f, max_nfev=10, weights=loose)
    assert fa.alternations == 1
    assert prob.weights == {nm: float(w[nm]) for nm in prob.channel_names}
    np.testing.assert_allclose(prob._w, [w[nm] for nm in prob.channel_names])
    with pytest.raises(OptionError, match="missing"):
        prob.alternate(f, weights={"alpha": 1.0})
