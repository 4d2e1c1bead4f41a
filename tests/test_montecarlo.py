"""Monte Carlo under parameter uncertainty: the [uncertainty] table, seeding, Dask."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from workbench.errors import OptionError, ParameterError
from workbench.model.params import Parameters

UNC = """
[uncertainty]
a = {normal = 0.01}
T1 = {uniform = [0.045, 0.055]}
[uncertainty.joint_coulomb]
m_R0 = {normal = 0.002}
"""


@pytest.fixture(scope="module")
def prm():
    return Parameters.from_mapping(tomllib.loads(UNC))


def test_uncertainty_table_is_read_validated_and_written_back(prm):
    assert prm.uncertainty["a"] == {"dist": "normal", "std": 0.01}
    assert prm.uncertainty["joint_coulomb.m_R0"]["std"] == 0.002
    again = Parameters.from_mapping(tomllib.loads(prm.to_toml()))
    assert again.uncertainty == prm.uncertainty and again.digest() == prm.digest()
    assert Parameters.default().digest() == Parameters.from_mapping({}).digest()


@pytest.mark.parametrize("table, match", [
    ("a = {normal = -0.01}", r"uncertainty.a: normal spread -0.01 is negative"),
    ("T1 = {uniform = [0.06, 0.04]}", r"uniform = \[0.06, 0.04\] has a negative spread"),
    ("wind = {normal = 0.1}", r"unknown uncertain parameter 'wind'"),
    ("a = {gamma = 1.0}", r"unknown distribution 'gamma'"),
    ("[uncertainty.joint_coulomb]\nmu = {normal = 0.1}", r"joint_coulomb has no parameter 'mu'"),
    ("T1 = {uniform = [-0.01, 0.06]}", r"leaves the admissible range of T1"),
])
def test_bad_uncertainty_gives_a_clear_error(table, match):
    with pytest.raises(ParameterError, match=match):
        Parameters.from_mapping(tomllib.loads("[uncertainty]\n" + table))


def test_draws_stay_in_range_and_are_seeded_per_run(prm):
    from workbench.model.uncertainty import sample
    from workbench.robust.montecarlo import run_seeds

    vals = [sample(prm, prm.uncertainty, run_seeds(0, i)[0])[1] for i in range(300)]
    T1 = np.array([v["T1"] for v in vals])
    assert T1.min() >= 0.045 and T1.max() <= 0.055
    m = np.array([v["joint_coulomb.m_R0"] for v in vals])
    assert m.min() >= 0.0                     # truncated normal: no negative friction
    from workbench.robust.montecarlo import _drawn_spread

    sp = _drawn_spread(prm, [{"params": v} for v in vals])
    assert sp["joint_coulomb.m_R0"]["truncated_to"][0] == 0.0
    assert "truncated to the admissible range" in sp["joint_coulomb.m_R0"]["note"]
    np.testing.assert_allclose(sp["T1"]["std_drawn"], np.std(T1))
    np.testing.assert_allclose(np.std([v["a"] for v in vals]), 0.01, rtol=0.15)
    assert sample(prm, prm.uncertainty, run_seeds(0, 7)[0])[1] == vals[7]


def test_results_do_not_depend_on_chunks_and_a_run_can_be_rerun(prm):
    from workbench.robust.montecarlo import montecarlo, rerun

    a = montecarlo(prm, runs=6, seed=2, chunk=6, batch=6)
    b = montecarlo(prm, runs=6, seed=2, chunk=4, batch=3)
    assert a.runs == b.runs
    sm = a.summary
    assert 0 <= sm.swingup_success.ci[0] <= sm.swingup_success.rate \
        <= sm.swingup_success.ci[1] <= 1
    # a run that completed, so the comparison of its error always happens
    w = next(r for r in a.runs if r["tracking_status"] == "ok")
    _truth, sw, tr = rerun(prm, 2, w["run"])
    assert tr.ok
    np.testing.assert_allclose(tr.info["max_tracking_error"], w["max_tracking_error"],
                               rtol=1e-12)
    assert sw.info["t_switch"] == w["handover_time_s"]


def test_montecarlo_refuses_a_set_without_uncertainty_and_bad_options(prm):
    from workbench.robust.montecarlo import montecarlo

    with pytest.raises(ParameterError, match=r"no \[uncertainty\] table"):
        montecarlo(Parameters.default(), runs=2)
    with pytest.raises(OptionError, match="mode 'gp'"):
        montecarlo(prm, runs=2, mode="gp")
    with pytest.raises(OptionError, match="runs = 0"):
        montecarlo(prm, runs=0)


def test_unreachable_scheduler_is_one_clear_error(prm):
    from workbench.parallel import SchedulerError, map_tasks

    with pytest.raises(SchedulerError, match=r"cannot reach the Dask scheduler at "
                                             r"'tcp://127.0.0.1:9' within 1 s"):
        map_tasks(abs, [1], scheduler="tcp://127.0.0.1:9", timeout=1)
    with pytest.raises(OptionError, match="scheduler = 'localhost'"):
        map_tasks(abs, [1], scheduler="localhost")
    with pytest.raises(OptionError, match="workers = 0"):
        map_tasks(abs, [1], workers=0)


def test_local_dask_cluster_gives_the_single_process_results(prm):
    from workbench.robust.montecarlo import montecarlo

    one = montecarlo(prm, runs=6, seed=5, chunk=2, swingup=False)
    two = montecarlo(prm, runs=6, seed=5, chunk=3, swingup=False, workers=2)
    assert two.summary.where == "local cluster, 2 workers"
    assert one.runs == two.runs


def test_montecarlo_cli_writes_json_csv_and_figure(tmp_path, capsys):
    from workbench.commands import main

    f = tmp_path / "unc.toml"
    f.write_text(UNC)
    assert main(["montecarlo", "--params", str(f), "--runs", "3", "--out", str(tmp_path / "m"),
                 "--no-progress"]) == 0
    sm = json.loads((tmp_path / "m" / "montecarlo.json").read_text())
    assert sm["runs_completed"] == 3 and len(sm["worst"]) == 3
    assert (tmp_path / "m" / "runs.tsv").read_text().count("\n") == 4
    printed = capsys.readouterr().out
    assert "swing-up success" in printed and "a normal std 0.01 (truncated)" in printed
    assert "truncated to the admissible range" in sm["uncertainty_drawn"]["a"]["note"]
    bad = tmp_path / "bad.toml"
    bad.write_text("[uncertainty]\na = {normal = -1.0}\n")
    assert main(["montecarlo", "--params", str(bad), "--runs", "2"]) == 2
    assert "negative" in capsys.readouterr().err


def test_the_monte_carlo_gp_form_changes_the_step_not_the_runs():
    from workbench.robust.montecarlo import NO_GP_FORM
    from workbench.studies.sweep import tracking_batch

    prm = Parameters.default()
    small = tracking_batch(prm, 2, modes=("none", "observer"), gp_form=NO_GP_FORM)
    full = tracking_batch(prm, 2, modes=("none", "observer"))
    assert small["gp_form"] == NO_GP_FORM and full["gp_form"] != NO_GP_FORM
    np.testing.assert_array_equal(small["max_errors"], full["max_errors"])


def test_runs_outside_the_tolerance_are_counted_and_listed_as_failed(prm):
    from workbench.robust.montecarlo import TOLERANCE_FACTOR, montecarlo

    res = montecarlo(prm, runs=8, seed=3, swingup=False)
    sm = res.summary
    nom = sm.tolerance["nominal_max_tracking_error"]
    assert nom > 0 and sm.tolerance["max_tracking_error"] == pytest.approx(TOLERANCE_FACTOR * nom)
    # a tolerance at the median error: about half the runs are outliers, each one listed
    errs = sorted(r["max_tracking_error"] for r in res.runs)
    tight = montecarlo(prm, runs=8, seed=3, swingup=False, tolerance=errs[4])
    out = [r for r in tight.runs if r["max_tracking_error"] > errs[4]]
    assert out and all(r["outcome"] == "failed" and "> tolerance" in r["failed_because"]
                       for r in out)
    assert [f["run"] for f in tight.summary.failed_runs] == sorted(r["run"] for r in out)
    assert tight.summary.passed.successes == 8 - len(out)
    assert all(r["outcome"] == "ok" for r in tight.runs if r not in out)
    with pytest.raises(OptionError, match="tolerance = -1"):
        montecarlo(prm, runs=2, tolerance=-1)
    with pytest.raises(OptionError, match="tolerance_factor = 0"):
        montecarlo(prm, runs=2, tolerance_factor=0)


def test_judge_fails_an_outlier_a_divergence_and_a_missing_hand_over():
    from workbench.robust.montecarlo import judge

    ok = {"tracking_status": "ok", "tracking_message": "completed", "max_tracking_error": 0.007}
    assert judge(dict(ok), 0.02)["outcome"] == "ok"
    big = judge(dict(ok, max_tracking_error=0.156), 0.0205)
    assert big["outcome"] == "failed"
    assert big["failed_because"] == "max |e| = 156.000 mm > tolerance 20.500 mm"
    div = judge(dict(ok, tracking_status="diverged", tracking_message="the pendulum fell",
                     max_tracking_error=None), 0.02)
    assert div["outcome"] == "failed" and "pendulum fell" in div["failed_because"]
    sw = judge(dict(ok, swingup_success=False, swingup_message="no hand-over"), 0.02)
    assert sw["failed_because"] == "swing-up: no hand-over"


def test_rerun_of_one_run_writes_its_trajectory_and_figures(tmp_path, capsys):
    from workbench.commands import main

    f = tmp_path / "unc.toml"
    f.write_text(UNC)
    out = tmp_path / "m"
    assert main(["montecarlo", "--params", str(f), "--runs", "4", "--run", "2",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "outcome: " in printed and "tolerance" in printed
    d = out / "run-2"
    for name in ("trajectory.tsv", "run.json", "swingup.png", "tracking.png", "errors.png"):
        assert (d / name).stat().st_size > 0, name
    rows = (d / "trajectory.tsv").read_text().splitlines()
    assert rows[0].startswith("run\tt_s\talpha_rad")
    assert {r.split("\t")[0] for r in rows[1:]} == {"swingup", "tracking"}
    js = json.loads((d / "run.json").read_text())
    assert js["run"] == 2 and js["outcome"] in ("ok", "failed")
    # the files are not replaced without --force
    assert main(["montecarlo", "--params", str(f), "--runs", "4", "--run", "2",
                 "--out", str(out)]) == 2


def test_dashboard_needs_a_cluster_and_bokeh(monkeypatch):
    import sys

    from workbench.parallel import check_dashboard, map_tasks

    with pytest.raises(OptionError, match="dashboard = True needs workers"):
        map_tasks(abs, [1], dashboard=True)
    monkeypatch.setitem(sys.modules, "bokeh", None)        # as if not installed
    with pytest.raises(OptionError, match=r"needs bokeh.*\[dask\]"):
        check_dashboard()


@pytest.mark.slow
def test_local_cluster_prints_its_dashboard(prm, capsys):
    pytest.importorskip("bokeh")
    from workbench.robust.montecarlo import montecarlo

    res = montecarlo(prm, runs=2, seed=1, chunk=1, swingup=False, workers=1, dashboard=True)
    err = capsys.readouterr().err
    assert "Dask dashboard: http://" in err and res.summary.dashboard in err
