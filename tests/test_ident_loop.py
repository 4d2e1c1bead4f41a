"""The loop on data with hidden effects, on noise-only data and on the real free swing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.commands import main
from workbench.errors import OptionError
from workbench.ident.search.diagnose import diagnose
from workbench.ident.data.measurements import load_measurement
from workbench.ident.search.ranking import rank_effects
from workbench.ident.search.refit import GreyBoxEstimator, refit
from workbench.ident.fitting.simulate import hidden_case
from workbench.model.effects import DEFAULT_LIBRARY, EffectParamSpec, joint_torque_effect
from workbench.model.params import Parameters
from importlib.resources import files

EXCERPT = files("workbench") / "data" / "multiarm_freeswing_excerpt.csv"
AUTHORS = files("workbench") / "data" / "multiarm_freeswing_authors.toml"


def test_hidden_dry_friction_ranked_first_and_fit_rises():
    meas, model, truth = hidden_case(["joint_coulomb"], 0, duration=8.0, seed=1)
    r = rank_effects(meas, model)
    assert r.best.effect == "joint_coulomb" and r.significant
    assert "dry friction" in r.best.explanation
    m_R0 = r.best.parameters["joint_coulomb.m_R0"]
    lo, hi = m_R0["ci95"]
    true_m_R0 = truth.effects["joint_coulomb"]["m_R0"]
    assert lo < true_m_R0 * 1.1 and hi > 0.9 * true_m_R0
    rr = refit(meas, model, add=["joint_coulomb"])
    assert rr.after.fit_percent["alpha"] > max(99.0, rr.before.fit_percent["alpha"] + 10)
    np.testing.assert_allclose(rr.params.effects["joint_coulomb"]["m_R0"], true_m_R0, rtol=0.05)


def test_hidden_input_delay_found():
    meas, model, truth = hidden_case(["input_delay"], 0, duration=8.0, seed=2)
    r = rank_effects(meas, model)
    assert r.best.effect == "input_delay" and r.significant
    np.testing.assert_allclose(r.best.parameters["input_delay.d"]["value"],
                               truth.effects["input_delay"]["d"], rtol=0.1)


@pytest.mark.slow     # about 13 s: two full diagnose loops
def test_two_hidden_effects_found_in_two_steps():
    meas, model, truth = hidden_case(["joint_coulomb", "input_delay"], 0, duration=8.0, seed=3)
    d = diagnose(meas, model, auto=True)
    added = [it["added"] for it in d.iterations[1:]]
    # the given viscous coefficient is a candidate too and one finding with dry friction
    # (held-out errors within ONE_FINDING_MARGIN): refitted first, it soaks up the dry
    # friction until that is added; the backward check then finds the model does not
    # need it beside the other two and puts it back at the given value
    assert added == ["joint_viscous.b", "input_delay", "joint_coulomb"], added
    assert "joint_viscous.b was found on the way, but beside" in d.verdict["reason"]
    assert [(r["finding"], r["removed"]) for r in d.verdict["pruned"]] == [
        ("joint_viscous.b", True), ("input_delay", False)]
    np.testing.assert_allclose(d.params_final.effects["joint_viscous"]["b"],
                               truth.effects["joint_viscous"]["b"], rtol=0.05)
    fits = [it["fit_percent"]["alpha"] for it in d.iterations]
    assert all(a < b for a, b in zip(fits, fits[1:])) and fits[-1] > 99
    assert d.verdict["significant"] and set(d.verdict["missing"]) == {"joint_coulomb",
                                                                     "input_delay"}
    j = d.to_dict()
    for key in ("initial", "ranking", "iterations", "verdict", "final"):
        assert key in j
    assert set(j["ranking"][0]) >= {"effect", "score", "delta_fit_percent", "parameters",
                                    "explanation"}


@pytest.mark.parametrize("seed", [11, 12])
def test_noise_only_data_nothing_significant(seed):
    meas, model, truth = hidden_case([], None, duration=8.0, seed=seed)
    r = rank_effects(meas, model)
    assert not r.significant, r.table()
    assert r.reason.startswith("nothing significant is missing")


def test_user_effect_from_one_function_is_ranked():
    name = "joint_cubic_test"
    assert name not in DEFAULT_LIBRARY

    @joint_torque_effect(name, "cubic damping, tau = c3 alpha_dot^3",
                         [EffectParamSpec("c3", 0.0, "N m s^3", 0.0, 1.0, "coefficient")],
                         null={"c3": 0.0})
    def cubic(alpha, alpha_dot, theta):
        return theta["c3"] * alpha_dot ** 3

    lib = DEFAULT_LIBRARY.with_effects(cubic)
    prm = Parameters.default(lib)
    prm.set_effect(name, {"c3": 0.0})
    assert name in prm.to_toml() and name not in DEFAULT_LIBRARY
    meas, model, truth = hidden_case(["joint_coulomb"], 0, duration=4.0, seed=4)
    r = rank_effects(meas, model, candidates=[name, "joint_coulomb"], library=lib)
    assert [c.effect for c in r.candidates][0] == "joint_coulomb"


def test_estimator_follows_sklearn_conventions():
    meas, model, truth = hidden_case(["joint_coulomb"], 0, duration=4.0, seed=5)
    est = GreyBoxEstimator(model, add=["joint_coulomb"])
    assert est.fit(meas) is est
    assert est.fit_percent_["alpha"] > 99
    assert "joint_coulomb" in est.params_.effects


def _real_checks(d):
    assert d.iterations[1]["added"] == "joint_coulomb"
    assert d.final.fit_percent["alpha"] > d.initial.fit_percent["alpha"] + 40
    assert "x" not in d.initial.fit_percent
    assert "x is not excited" in d.to_dict()["initial"]["note"]


def test_real_free_swing_excerpt_dry_friction_found():
    meas = load_measurement(EXCERPT, columns="t=t,alpha=alpha")
    prm = Parameters.load(AUTHORS)
    d = diagnose(meas, prm, auto=True, max_steps=2)
    _real_checks(d)


@pytest.mark.slow     # about 16 s: the whole 10 kHz record (the excerpt test is the default)
def test_real_free_swing_full_file(shared_dir):
    path = shared_dir / "data" / "multiarm-single-freeswing" / "SingleDataFreeSwing_1_Dt_0_0001.mat"
    before = path.read_bytes()
    meas = load_measurement(path, columns="t=Theta1.time,alpha=Theta1.signals.values",
                            time_range="60:66")
    assert meas.dt == pytest.approx(1e-4, rel=1e-6)
    prm = Parameters.load(AUTHORS)
    r = rank_effects(meas, prm, candidates=["joint_coulomb", "joint_quadratic_drag",
                                             "angle_offset"])
    assert r.best.effect == "joint_coulomb" and r.significant
    assert path.read_bytes() == before


def _cli_case(tmp_path):
    """A 4 s hanging run with hidden dry friction as a CSV file, and its model file."""
    meas, model, _ = hidden_case(["joint_coulomb"], 0, duration=4.0, seed=6)
    csv = tmp_path / "run.csv"
    np.savetxt(csv, np.column_stack([meas.time, meas.u, meas.x, meas.alpha]), delimiter=",",
               header="t,u,x,alpha", comments="", fmt="%.10g")
    return csv, model.save(tmp_path / "model_in.toml")


def test_cli_diagnose_writes_json_and_model(tmp_path, capsys):
    csv, pf = _cli_case(tmp_path)
    rc = main(["diagnose", str(csv), "--params", str(pf), "--add", "joint_coulomb",
               "--json", str(tmp_path / "d.json"), "--out", str(tmp_path / "out"),
               "--no-progress", "--candidates", "joint_coulomb", "angle_offset"])
    assert rc == 0
    j = json.loads((tmp_path / "d.json").read_text())
    assert j["iterations"][1]["added"] == "joint_coulomb"
    assert j["iterations"][1]["kept"] == "refit" and j["iterations"][1]["converged"] is True
    assert j["final"]["fit_percent"]["alpha"] > j["initial"]["fit_percent"]["alpha"]
    improved = Parameters.load(tmp_path / "out" / "model.toml")
    assert "joint_coulomb" in improved.effects
    assert (tmp_path / "out" / "history.png").stat().st_size > 0
    out = capsys.readouterr().out
    assert "Horizon: simulation" in out and "Verdict" in out
    # the nominal values are candidates by default
    assert j["settings"]["parameters"] is True
    assert "plant.a" in [c["effect"] for c in j["ranking"]]


def test_cli_diagnose_no_parameters_ranks_the_effects_only(tmp_path, capsys):
    csv, pf = _cli_case(tmp_path)
    rc = main(["diagnose", str(csv), "--params", str(pf), "--no-parameters",
               "--json", str(tmp_path / "d.json"), "--no-progress",
               "--candidates", "joint_coulomb", "angle_offset"])
    assert rc == 0
    j = json.loads((tmp_path / "d.json").read_text())
    assert j["settings"]["parameters"] is False
    assert sorted(c["effect"] for c in j["ranking"]) == ["angle_offset", "joint_coulomb"]
    with pytest.raises(SystemExit, match="2"):
        main(["diagnose", str(csv), "--params", str(pf), "--parameters"])
    assert "unrecognized arguments: --parameters" in capsys.readouterr().err


def test_closed_loop_tracking_run_uses_prediction_and_finds_dry_friction():
    experiment = pytest.importorskip("workbench.sim.runs")
    from workbench.ident.data.measurements import from_arrays

    prm = Parameters.default().replace(quant_alpha=1.57e-4, noise_std_alpha=5e-5,
                                       quant_x=1e-5, noise_std_x=1e-5)
    run = experiment.track(prm, compensation="none", seed=3)
    meas = from_arrays(run.time, run.inputs, run.measurements[:, 1], run.measurements[:, 0],
                       source="closed-loop tracking (workbench.sim)")
    cands = ["joint_coulomb", "angle_offset", "rod_inertia", "input_delay"]
    r = rank_effects(meas, prm.without_effect("joint_coulomb"), candidates=cands)
    assert "step-ahead prediction" in r.horizon
    assert r.best.effect == "joint_coulomb" and r.significant
    assert not rank_effects(meas, prm, candidates=cands[1:]).significant


def test_collinear_parameters_reported():
    # a slower velocity loop is the same as a larger T1: the fit must say so
    meas, model, truth = hidden_case(["actuator_lag"], 0, duration=4.0, seed=8)
    r = rank_effects(meas, model, candidates=["actuator_lag"], refit=["T1"])
    c = next(c for c in r.candidates if c.effect == "actuator_lag")
    assert any("T1" in s and "actuator_lag.r" in s for s in c.parameter_correlations), \
        c.parameter_correlations


def test_refit_keeps_the_start_when_the_refit_is_worse():
    meas, model, truth = hidden_case(["joint_coulomb"], 0, duration=4.0, seed=4)
    from workbench.ident.fitting.problem import FitProblem

    prob = FitProblem(meas, model)
    before = prob.fit(prob.x0_names(), max_nfev=40)
    # a far-off start and a single evaluation: the refit cannot converge and is worse
    rr = refit(meas, model, add=["joint_coulomb"], before=before, max_nfev=1,
               start={"joint_coulomb.m_R0": 0.3})
    assert not rr.success and not rr.attempt.success
    assert rr.kept == "start" and rr.cost_attempt > rr.cost_before
    assert any("kept the start" in n for n in rr.notes)
    # the kept model is the start (the added effect at its null value, moved off the
    # bound by the fit's nudge)
    assert rr.params.effects["joint_coulomb"]["m_R0"] < 1e-4
    assert rr.after.fit_percent["alpha"] >= before.fit_percent["alpha"] - 1e-6
    good = refit(meas, model, add=["joint_coulomb"], before=before)
    assert good.kept == "refit" and good.success and good.after is good.attempt


def test_cli_diagnose_never_overwrites_the_model_or_the_params_input(tmp_path, capsys):
    from workbench.commands.ident import model_path

    meas, model, truth = hidden_case(["joint_coulomb"], 0, duration=2.0, seed=6)
    csv = tmp_path / "run.csv"
    np.savetxt(csv, np.column_stack([meas.time, meas.u, meas.x, meas.alpha]), delimiter=",",
               header="t,u,x,alpha", comments="", fmt="%.10g")
    out = tmp_path / "out"
    out.mkdir()
    pf = model.save(out / "model.toml")  # the input lives where the result would go
    before = pf.read_bytes()
    rc = main(["diagnose", str(csv), "--params", str(pf), "--add", "joint_coulomb",
               "--out", str(out), "--no-progress", "--candidates", "joint_coulomb"])
    assert rc == 0
    assert pf.read_bytes() == before
    assert "joint_coulomb" in Parameters.load(out / "model-1.toml").effects
    assert f"wrote {out / 'model-1.toml'}" in capsys.readouterr().out
    assert model_path(out) == out / "model-2.toml"
    assert model_path(tmp_path / "empty", avoid=tmp_path / "empty" / "model.toml") == \
        tmp_path / "empty" / "model-1.toml"


def test_ranking_in_threads_is_the_ranking_in_one():
    meas, model, _ = hidden_case(["joint_coulomb"], 0, duration=4.0, dt=2e-3, seed=1)
    cands = ["joint_coulomb", "joint_quadratic_drag", "input_delay", "velocity_saturation"]
    one = rank_effects(meas, model, candidates=cands, n_jobs=1)
    two = rank_effects(meas, model, candidates=cands, n_jobs=2)
    assert [c.effect for c in two.candidates] == [c.effect for c in one.candidates]
    assert [c.effect for c in two.skipped] == [c.effect for c in one.skipped]
    np.testing.assert_allclose([c.score for c in two.candidates],
                               [c.score for c in one.candidates], rtol=1e-12)
    assert two.best.effect == "joint_coulomb" and two.reason == one.reason
    with pytest.raises(OptionError, match="n_jobs = 0; expected None"):
        rank_effects(meas, model, candidates=cands, n_jobs=0)


def test_threads_follow_the_cores_and_the_memory_budget():
    from workbench.ident.fitting.fitpool import cores, fit_threads, in_threads
    from workbench.ident.data.size import BASE_BYTES, BYTES_PER_SAMPLE

    assert fit_threads(3, 10 ** 6) == 3
    # a 10-minute log at 1 kHz: two fits at once would not fit in 2 GiB
    assert fit_threads(None, 600_000, budget=2 * 2 ** 30) == 1
    # a 30 s log at 1 kHz: every core of this machine (2 GiB hold 22 such fits)
    assert fit_threads(None, 30_000, budget=2 * 2 ** 30) == min(cores(), 22)
    assert fit_threads(None, 30_000, budget=BASE_BYTES + 2 * 30_000 * BYTES_PER_SAMPLE) == min(
        cores(), 2)
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(OptionError, match="n_jobs = .*; expected None"):
            fit_threads(bad, 100)
    assert in_threads([(lambda v: v * v, k) for k in range(7)], 3) == [k * k for k in range(7)]

    def fail(v):
        raise ValueError(f"job {v} failed")

    with pytest.raises(ValueError, match="job 1 failed"):
        in_threads([(abs, -1), (fail, 1), (abs, 2)], 2)


def test_refit_on_a_simulated_run_has_no_resolution_check():
    # the check of a requested refit against the encoders' cells belongs to k-step
    # prediction (closed loop); a hanging run's simulation has nothing to warn of
    meas, model, _ = hidden_case(["joint_coulomb"], 0, duration=4.0, seed=6)
    d = diagnose(meas, model, refit=["T1"], candidates=["joint_coulomb"], max_steps=1)
    assert d.horizon["kind"] == "simulation"
    it = d.iterations[1]
    assert it["refit"] == ["T1"] and it["beyond_resolution"] is None
    assert it["warning"] is None and d.verdict["refit_warning"] is None
    assert not d.verdict["reason"].startswith("the refit of")
