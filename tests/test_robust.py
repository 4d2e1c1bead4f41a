"""Robustness: linearised margins (python-control) and margins found in simulation."""

from __future__ import annotations

import json
import math

import control as ct
import numpy as np
import pytest

from workbench.errors import DomainError, OptionError
from workbench.model.params import Parameters
from workbench.status import RunStatus
from workbench.robust.linear import (
    closed_loop_stable, delay_margin, lag_margin, linear_delay_margins, loop_transfer,
)


@pytest.fixture(scope="module")
def prm():
    return Parameters.default()


def test_delay_margin_of_an_integrator_is_quarter_period():
    # L = k/s: crossover at k, phase margin 90 deg, delay margin (pi/2)/k
    d = delay_margin(ct.tf([5.0], [1.0, 0.0]))
    np.testing.assert_allclose(d["delay_margin_s"], math.pi / 2 / 5.0, rtol=1e-6)
    np.testing.assert_allclose(d["crossover_rad_s"], 5.0, rtol=1e-6)


def test_linearised_loops_have_the_designed_poles(prm):
    s_R, s_O = prm.design["s_R"], prm.design["s_O"]
    for alpha in (0.0, 0.5):
        sf = ct.poles(ct.feedback(loop_transfer(alpha, prm, "state_feedback"), 1))
        np.testing.assert_allclose(sf.real, s_R, atol=0.05)
        ob = np.sort(ct.poles(ct.feedback(loop_transfer(alpha, prm, "observer"), 1)).real)
        Tf = prm.design["derivative_filter"]
        # separation: 4 at s_R, 5 at s_O, the derivative filter at -1/T_f
        np.testing.assert_allclose(ob, np.sort([s_R] * 4 + [s_O] * 5 + [-1 / Tf]), atol=0.2)


@pytest.mark.parametrize("loop", ["state_feedback", "none", "observer"])
def test_delay_margin_separates_stable_from_unstable_with_a_pade_delay(prm, loop):
    dm = delay_margin(loop_transfer(0.0, prm, loop))["delay_margin_s"]
    for factor, stable in ((0.9, True), (1.1, False)):
        num, den = ct.pade(factor * dm, 9)
        L = ct.series(ct.tf(num, den), ct.ss2tf(loop_transfer(0.0, prm, loop)))
        poles = ct.poles(ct.feedback(L, 1))
        assert (np.max(poles.real) < 0) == stable, (loop, factor, np.max(poles.real))


def test_lag_margin_is_the_stability_limit(prm):
    lm = lag_margin(prm, "none", angles=(0.0,))
    assert closed_loop_stable(0.0, prm, "none", 0.98 * lm["min"])
    assert not closed_loop_stable(0.0, prm, "none", 1.02 * lm["min"])
    # a compensating observer-based loop tolerates far less lag than state feedback
    assert lag_margin(prm, "observer", angles=(0.0,))["min"] < lm["min"] \
        < lag_margin(prm, "state_feedback", angles=(0.0,))["min"]


def test_linearised_margins_refuse_the_singular_angle(prm):
    with pytest.raises(DomainError, match="alpha = 1.6 rad"):
        linear_delay_margins(prm, angles=(0.0, 1.6))
    with pytest.raises(OptionError, match="'gp'"):
        loop_transfer(0.0, prm, "gp")


def test_simulated_dead_time_margin_agrees_with_the_linearisation(prm):
    from workbench.robust import robustness

    truth = prm.copy()
    truth.set_effect("input_delay", {"d": 0.02})
    sm = robustness(prm, truth, modes=("observer",), margins=("input_delay",),
                    angles=(0.0,), rtol=0.05).summary
    dm = sm.delay_margin_s
    assert set(dm.to_dict()) == {"simulated", "linearised_state_feedback",
                                 "linearised_observer_based"}
    sim = dm.simulated["observer"]
    lin = dm.linearised_observer_based["observer"].value[0]
    # the sampled loop loses about Ts/2 to the zero-order hold
    assert 0.7 * lin < sim < 1.1 * lin
    m = sm.margins["input_delay"]["observer"]
    assert m.truth_inside is False and m.failed_at > m.tolerated
    assert sm.tracking["truth"]["observer"].status is RunStatus.DIVERGED
    assert sm.truth_differs


def test_robustness_cli_writes_json_and_refuses_unknown_options(tmp_path, capsys):
    from workbench.commands import main

    truth = tmp_path / "truth.toml"
    truth.write_text("[effects.joint_viscous]\nb = 2e-3\n[effects.actuator_second_order]\n"
                     "T2 = 0.005\n")
    assert main(["robustness", "--truth", str(truth), "--modes", "none", "--margins",
                 "actuator_second_order", "--angles", "0", "--out", str(tmp_path / "r"),
                 "--no-progress"]) == 0
    sm = json.loads((tmp_path / "r" / "robustness.json").read_text())
    assert "actuator_second_order" in sm["margins"] and "delay_margin_s" in sm
    assert sm["margins"]["actuator_second_order"]["none"]["truth_inside"] is True
    assert main(["robustness", "--modes", "gp", "--out", str(tmp_path / "x")]) == 2
    assert "modes ['gp']" in capsys.readouterr().err
    assert main(["robustness", "--margins", "wind", "--out", str(tmp_path / "x")]) == 2
    assert "unknown margin(s) ['wind']" in capsys.readouterr().err


def test_lag_family_is_the_closed_loop_with_a_second_order_velocity_loop(prm):
    from workbench.robust.augmented import lag_family

    # stable well inside the linearised lag margin (about 87 ms), unstable beyond it
    for T2, stable in ((0.01, True), (0.1, False)):
        fam = lag_family(prm, T2)
        for alpha in (0.0, 0.7):
            A = fam.affine([alpha])[0]
            assert (np.max(np.linalg.eigvals(A).real) < 0) == stable
            assert closed_loop_stable(alpha, prm, "state_feedback", T2) == stable
            np.testing.assert_allclose(A[4, 4], -1 / T2)
            np.testing.assert_allclose(A[1, 4], np.cos(alpha) / prm.plant["a"], rtol=1e-12)
    with pytest.raises(DomainError, match="T2 = -0.1 s"):
        lag_family(prm, -0.1)


@pytest.mark.slow
def test_lag_certificate_range_shrinks_with_the_lag(prm):
    from workbench.robust.augmented import lag_certificate

    c = lag_certificate(prm, 0.003)
    assert c["alpha_max_with_lag"] is not None
    assert c["alpha_max_with_lag"] <= c["alpha_max_nominal"] + 1e-2
    # the verdict follows the two ranges and the statement says it
    assert c["shrinks"] is (c["alpha_max_with_lag"] < c["alpha_max_nominal"] - 1e-2)
    assert ("does not shrink" in c["statement"]) is (not c["shrinks"])


# ------------------------------------------- issue 11, "Done means": a diagnose file end to end
@pytest.fixture()
def diagnosed(tmp_path):
    """A parameter file as `workbench diagnose` writes it (Parameters.save of the found
    model) with a dead time and a second-order velocity loop the design survives: 2 ms
    each (3 ms of both together make the swing-up leave the rail)."""
    p = Parameters.default()
    p.set_effect("input_delay", {"d": 0.002})
    p.set_effect("actuator_second_order", {"T2": 0.002})
    return p.save(tmp_path / "model-1.toml")


def test_diagnose_file_runs_through_reproduce(diagnosed, tmp_path, capsys):
    from workbench.commands import main

    out = tmp_path / "rep"
    assert main(["reproduce", "--params", str(diagnosed), "--out", str(out), "--n-train", "50",
                 "--no-figures", "--no-integration-check", "--ablation-seeds", "0"]) == 0
    sm = json.loads((out / "reproduce.json").read_text())
    assert sm["swingup"]["status"] == "ok" and sm["swingup"]["time_s"] is not None
    assert set(sm["status"]) == {"none", "observer", "gp"}
    assert {"max_tracking_error", "reduction_percent", "gp", "params_digest"} <= set(sm)
    assert sm["params_digest"] == Parameters.load(diagnosed).digest()


def test_diagnose_file_runs_through_robustness(diagnosed, tmp_path, capsys):
    from workbench.commands import main

    out = tmp_path / "rob"
    assert main(["robustness", "--truth", str(diagnosed), "--modes", "none", "--margins",
                 "input_delay,actuator_second_order", "--angles", "0", "--out", str(out),
                 "--no-progress"]) == 0
    sm = json.loads((out / "robustness.json").read_text())
    assert set(sm["delay_margin_s"]) == {"simulated", "linearised_state_feedback",
                                         "linearised_observer_based"}
    assert sm["truth_differs"]
    assert {"input_delay", "actuator_second_order"} <= set(sm["truth_effects"])
    for k, v in (("input_delay", 0.002), ("actuator_second_order", 0.002)):
        m = sm["margins"][k]["none"]
        assert m["truth_value"] == v and m["truth_inside"] is True and m["method"]
    assert sm["swingup"]["truth"]["success"] is True


def test_diagnose_file_runs_through_montecarlo(diagnosed, tmp_path, capsys):
    from workbench.commands import main

    # diagnose writes no [uncertainty] table: montecarlo says so and how to add one ...
    assert main(["montecarlo", "--params", str(diagnosed), "--runs", "2",
                 "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "no [uncertainty] table" in capsys.readouterr().err
    # ... and runs once the user appends one
    unc = tmp_path / "model-1-unc.toml"
    unc.write_text(diagnosed.read_text() + "\n[uncertainty]\na = {normal = 0.01}\n")
    out = tmp_path / "mc"
    assert main(["montecarlo", "--params", str(unc), "--runs", "2", "--chunk", "2",
                 "--out", str(out), "--no-progress"]) == 0
    sm = json.loads((out / "montecarlo.json").read_text())
    assert sm["runs_completed"] == 2 and sm["failed_tasks"] == {}
    assert {"swingup_success", "tracking_success", "max_tracking_error", "handover_time_s",
            "worst", "seed"} <= set(sm)


@pytest.mark.slow      # the whole design review (minutes)
def test_diagnose_file_runs_through_report(diagnosed, tmp_path, capsys):
    from workbench.commands import main

    pdf, js = tmp_path / "review.pdf", tmp_path / "review.json"
    rc = main(["report", "--params", str(diagnosed), "--out", str(pdf), "--json", str(js)])
    assert rc == 0, capsys.readouterr().out
    rep = json.loads(js.read_text())
    assert pdf.read_bytes()[:4] == b"%PDF"
    assert "Robustness to the truth model" in json.dumps(rep)


def test_find_margin_tests_the_start_value_first(prm):
    from workbench.robust.robustness import MarginSpec, _run_metrics, find_margin
    from workbench.sim.planner import paper_trajectory

    traj = paper_trajectory(prm)
    ref = _run_metrics(prm, prm, traj, "observer", 0).max_tracking_error
    # 80 ms of dead time is far beyond the loop's margin: no margin, not "0.08 tolerated"
    spec = MarginSpec("input_delay", "d", "effect", 0.08, 0.12, "s", "dead time")
    r = find_margin(prm, spec, "observer", traj, 0, ref)
    assert r.tolerated is None and r.failed_at == 0.08 and r.evaluations == 1
    assert r.failure.startswith("not tolerated even at d = 0.08 s (the search's start)")
    # the file's key order of a search that failed at its start
    assert list(r.to_dict()) == ["unit", "meaning", "mode", "method", "tolerated",
                                 "failed_at", "bounded", "failure", "evaluations"]


def test_agreement_is_computed_from_the_numbers_and_names_the_angle():
    from workbench.robust.results import LinearMargins, MarginsCompared
    from workbench.robust.robustness import _agreement

    def sm(sim, lin, alpha):
        tab = LinearMargins(alpha=alpha, value=lin, min=min(lin))
        return (MarginsCompared({"none": sim}, tab, {"none": tab}),
                MarginsCompared({"none": None}, tab, {"none": tab}))

    Ts = 1e-3
    (ok,) = _agreement(*sm(0.0125, [0.0128, 0.011], [0.2, 0.4]), ["none"], Ts)
    assert "at alpha = 0.2 rad minus Ts/2 = 0.0005 s" in ok and "expected 0.0123 s" in ok
    assert "agree within the band of +-0.001845 s" in ok
    (more,) = _agreement(*sm(0.0200, [0.0128], [0.0]), ["none"], Ts)
    assert "DISAGREE: simulation tolerates 0.0077 s more" in more
    (less,) = _agreement(*sm(0.0050, [0.0128], [0.0]), ["none"], Ts)
    assert "DISAGREE: simulation tolerates 0.0073 s less" in less


def test_options_that_would_be_ignored_are_refused(prm, tmp_path, capsys):
    from workbench.commands import main
    from workbench.robust import robustness

    with pytest.raises(OptionError, match="certify_lag needs a truth with the "
                                          "actuator_second_order effect"):
        robustness(prm, prm, certify_lag=True)
    f = tmp_path / "unc.toml"
    f.write_text("[uncertainty]\na = {normal = 0.01}\n")
    assert main(["montecarlo", "--params", str(f), "--run", "1", "--no-swingup"]) == 2
    assert "--no-swingup does not apply" in capsys.readouterr().err
    assert main(["montecarlo", "--params", str(f), "--runs", "2", "--workers", "2",
                 "--scheduler", "tcp://h:1", "--out", str(tmp_path / "m")]) == 2
    assert "give one" in capsys.readouterr().err


def test_frozen_matrices_are_the_declared_plant_and_the_quasi_linear_model(prm):
    from workbench.model.symbolic import observer_measurement_matrix
    from workbench.robust.linear import frozen_matrices, plant_matrices

    for alpha in (0.0, 0.3, -1.2):
        A, b, C = frozen_matrices(alpha, prm)
        A_q, b_q = plant_matrices(alpha, prm)
        np.testing.assert_allclose(A, A_q, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b, b_q, rtol=1e-12)
        np.testing.assert_allclose(C, observer_measurement_matrix()[:, :4])
    # with the second-order velocity loop: T1 T2 x''' + T1 x'' + x' = u
    T2, T1 = 0.01, prm.plant["T1"]
    A, b, C = frozen_matrices(0.5, prm, ("actuator_second_order",), (T2,))
    np.testing.assert_allclose(A[4, 3:], [-1 / (T1 * T2), -1 / T2], rtol=1e-12)
    np.testing.assert_allclose(b, [0, 0, 0, 0, 1 / (T1 * T2)], atol=1e-12)
    np.testing.assert_allclose(A[1, 4], np.cos(0.5) / prm.plant["a"], rtol=1e-12)
    np.testing.assert_allclose(A[1, 0], plant_matrices(0.5, prm)[0][1, 0], rtol=1e-12)
    with pytest.raises(DomainError, match="alpha = 1.6 rad"):
        frozen_matrices(1.6, prm)
