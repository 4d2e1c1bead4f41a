"""Closed-loop simulation: rig, observer runtime, swing-up, tracking, compensation modes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.design.derive import functions
from workbench.design.swingup import pumping_factor, swingup_rail
from workbench.errors import DomainError, InputTypeError, OptionError
from workbench.files import save_figure
from workbench.model.params import Parameters
from workbench.sim import (
    MODES, Move, SimResult, loop_for, paper_trajectory, plan, simulate_swingup, track,
)
from workbench.sim.loop import SETTINGS_LAYOUT, ClosedLoop, settings_vector
from workbench.sim.observer import observer_ode, observer_step
from workbench.sim.planner import smoothstep
from workbench.sim.rig import step_error


@pytest.fixture(scope="module")
def prm():
    return Parameters.default()


@pytest.fixture(scope="module")
def swing(prm):
    return simulate_swingup(prm, seed=0)


def _no_friction(prm):
    return prm.without_effect("joint_viscous").without_effect("joint_coulomb")


# ------------------------------------------------------------------ observer
def test_observer_matrices_finite_for_all_angles_and_error_poles_at_s_O(prm):
    f = functions()
    p = prm.vector()
    C = np.zeros((2, 5))
    C[0, 0] = C[1, 2] = 1
    for al in np.linspace(-2 * math.pi, 2 * math.pi, 161):
        H = f.H_O(al, p).full()
        A = f.A_O(al, p).full()
        assert np.all(np.isfinite(H)) and np.all(np.isfinite(A))
        ev = np.linalg.eigvals(A - H @ C)
        # five-fold eigenvalue s_O: a defective matrix's eigenvalues scatter ~ eps^(1/3)
        np.testing.assert_allclose(ev.real, prm.design["s_O"], atol=0.05)


def test_observer_step_is_the_exact_zoh_solution_of_the_observer_ode(prm):
    from scipy.linalg import expm

    p = prm.vector()
    h = prm.design["sample_time"]
    ode = observer_ode()
    step = observer_step()
    rng = np.random.default_rng(3)
    for _ in range(5):
        xh = rng.normal(size=5)
        u, al, xm = rng.normal(), rng.uniform(-3, 3), rng.normal()
        f = lambda z: ode(z, u, al, xm, p).full().ravel()  # noqa: E731
        got = step(xh, u, al, xm, h, p).full().ravel()
        # exact solution of the affine ODE xhat' = M xhat + d over the sample
        d = f(np.zeros(5))
        M = np.column_stack([f(e) - d for e in np.eye(5)])
        aug = np.zeros((6, 6))
        aug[:5, :5], aug[:5, 5] = M, d
        exact = (expm(aug * h) @ np.append(xh, 1.0))[:5]
        np.testing.assert_allclose(got, exact, rtol=1e-12, atol=1e-12 * np.abs(exact).max())


# ------------------------------------------------------------------ swing-up
def test_energy_law_is_zero_at_rest_so_a_kick_is_needed(prm):
    q = np.array([prm.plant["v_max"], 0.8, 1.0, 0.0, 0.3, 0.0])
    v, u, v_E, v_rail, v_kick = swingup_rail()([-math.pi, 0, 0, 0], 1.0, prm.vector(), q)
    assert float(v) == 0.0 and float(v_E) == 0.0
    res = simulate_swingup(prm, seed=0, duration=4.0, kick_accel=0.0)
    assert res.status == "no_handover"
    assert np.abs(res.states[:, 0] + math.pi).max() < 1e-4   # never left the bottom


def test_without_energy_margin_friction_leaves_a_deficit(prm):
    # the claim behind design.swingup_energy_margin: aimed at E_up exactly, the friction
    # stops the pumping a few per cent short and the pendulum never enters the band
    res = simulate_swingup(prm, seed=0, duration=12.0, energy_margin=0.0)
    assert res.status == "no_handover"
    late = res.record["E_tilde_rel"][res.time > 8.0]
    assert -0.12 < late.mean() < -0.03
    wrapped = res.states[:, 0] - 2 * math.pi * np.round(res.states[:, 0] / (2 * math.pi))
    assert np.abs(wrapped[res.time > 8.0]).min() > prm.design["swingup_band"]


def test_swingup_rail_reduces_to_derived_law(prm):
    # delta = 0, carriage at the centre at rest, after the kick: the derived law
    q = np.array([prm.plant["v_max"], 0.8, 1.0, 3.0, 0.3, 0.0])
    rng = np.random.default_rng(0)
    for _ in range(10):
        X = [rng.uniform(-4, 0), rng.uniform(-6, 6), 0.0, 0.0]
        mine = swingup_rail()(X, 2.0, prm.vector(), q)
        ref = functions().swingup(X, prm.vector(), prm.plant["v_max"])
        np.testing.assert_allclose(float(mine[0]), float(ref[0]), rtol=1e-12, atol=1e-12)


def test_pumping_factor_positive_above_rail_frequency():
    for w in (0.9, 2.0, 4.43, 10.0):
        assert pumping_factor(w, 0.8, 1.0) > 0
    assert pumping_factor(0.5, 0.8, 1.0) < 0
    assert pumping_factor(4.43, 0.8, 1.0) > 0.85


def test_swingup_reaches_band_and_stays_on_rail(prm, swing):
    assert swing.status == "ok", swing.message
    ts = swing.info["t_switch"]
    assert ts is not None and 0 < ts < 10
    assert swing.info["max_abs_x"] < prm.plant["rail_length"] / 2
    k = int(round(ts / prm.design["sample_time"]))
    wrapped = swing.states[:, 0] - 2 * math.pi * np.round(swing.states[:, 0] / (2 * math.pi))
    assert abs(wrapped[k]) < prm.design["swingup_band"]
    # caught: it stays up (far inside the band) and returns to the centre
    assert np.abs(wrapped[k:]).max() < prm.design["swingup_band"] + 0.05
    assert abs(wrapped[-1]) < 0.05 and abs(swing.states[-1, 2]) < 0.05
    # the energy law did the pumping; the rail term took out a little, the kick ~ nothing
    e = swing.info["energy_input_J"]
    assert e["v_E"] > 2 * abs(e["v_rail"]) and e["v_E"] > swing.info["E_up_J"]


def test_handover_is_smooth(prm, swing):
    assert not swing.info["handover_saturated"]
    assert swing.info["handover_max_abs_u"] < prm.plant["u_max"]
    # no jump: per-sample change at the hand-over of the order of the swing-up's own
    assert swing.info["handover_max_du"] < 0.05
    assert swing.info["handover_max_du"] < 10 * swing.info["swingup_max_du"]


def test_rail_too_short_diverges_with_when_and_why(prm):
    short = prm.replace(rail_length=0.3)
    res = simulate_swingup(short, seed=0, duration=6.0)
    assert res.status == "diverged"
    assert "carriage left the rail" in res.message and "t = " in res.message
    assert res.t_fail is not None and res.t_fail < 6.0
    assert len(res.time) == int(round(res.t_fail / prm.design["sample_time"])) + 1
    assert abs(res.states[-1, 2]) > 0.15 and np.abs(res.states[:-1, 2]).max() <= 0.15
    assert np.all(np.isfinite(res.states))


# ------------------------------------------------------------------ tracking
def test_tracking_runs_and_fall_is_reported(prm):
    res = track(prm, paper_trajectory(prm), "observer", seed=1, initial_state=[1.45, 3.0, 0, 0])
    assert res.status == "diverged"
    assert "pendulum fell" in res.message and "t = " in res.message
    assert res.t_fail == pytest.approx(res.time[-1])
    assert np.abs(res.states[-1, 0]) >= math.pi / 2 > np.abs(res.states[:-1, 0]).max()


def test_nan_is_reported_with_time(prm):
    from workbench.sim import Trajectory

    traj = paper_trajectory(prm, speed=2.0)
    yd = traj.y_d.copy()
    yd[700, 2] = np.nan                      # a broken planner output at t = 0.7 s
    bad = Trajectory(time=traj.time, y_d=yd, sample_time=traj.sample_time)
    res = track(prm, bad, "none", seed=0)
    assert res.status == "diverged" and "non-finite" in res.message
    assert res.t_fail == pytest.approx(0.7) and "t = 0.700 s" in res.message
    assert len(res.time) == 701 and np.all(np.isfinite(res.states[:700]))


def test_oracle_compensation_removes_most_of_the_disturbance_effect(prm):
    traj = paper_trajectory(prm)
    clean = track(_no_friction(prm), traj, "none", seed=1)
    none = track(prm, traj, "none", seed=1)
    oracle = track(prm, traj, "oracle", seed=1)
    effect_none = np.abs(none.outputs - clean.outputs).max()
    effect_oracle = np.abs(oracle.outputs - clean.outputs).max()
    assert effect_none > 5e-3                          # friction matters here (m)
    assert effect_oracle < 0.2 * effect_none           # > 80 % of its effect removed
    obs = track(prm, traj, "observer", seed=1)
    assert obs.info["max_tracking_error"] < none.info["max_tracking_error"]


def test_modes_share_one_code_path(prm, swing):
    from workbench.gp import train_gp

    gp = train_gp(swing, n_train=50)
    form, _vec = gp.loop_data()
    loop = loop_for(tuple(prm.effects), form, 2)
    runs = {m: track(prm, paper_trajectory(prm, speed=2.0), m, gp=gp, seed=2)
            for m in ("none", "observer", "gp")}
    assert loop_for(tuple(prm.effects), form, 2) is loop      # one cached object
    assert loop_for(tuple(prm.effects)) is loop               # the loop without a GP, too
    assert {r.info["loop_id"] for r in runs.values()} == {id(loop.fn)}
    # the settings differ only in the mode selector
    qs = {m: settings_vector(prm, m) for m in MODES}
    i = SETTINGS_LAYOUT.index("mode")
    for m in MODES:
        np.testing.assert_array_equal(np.delete(qs[m], i), np.delete(qs["none"], i))
    # with the same noise the runs differ only through the compensation
    assert np.array_equal(runs["none"].measurements[0], runs["gp"].measurements[0])
    assert np.abs(runs["none"].record["u_dc"]).max() == 0.0
    assert np.abs(runs["observer"].record["u_dc"]).max() > 0
    np.testing.assert_allclose(runs["gp"].record["tau_used"], runs["gp"].record["tau_gp"])
    np.testing.assert_allclose(runs["observer"].record["tau_used"], runs["observer"].estimates[:, 4])


def test_chunking_and_noise_seed(prm):
    traj = paper_trajectory(prm, speed=2.0)
    a = track(prm, traj, "observer", seed=5)
    b = track(prm, traj, "observer", seed=5)
    c = track(prm, traj, "observer", seed=6)
    assert a.status == "ok", a.message
    np.testing.assert_array_equal(a.outputs, b.outputs)
    assert not np.array_equal(a.measurements, c.measurements)
    # a different chunk length gives the same run
    loop = ClosedLoop(tuple(prm.effects), n_sub=2, chunk=137)
    from workbench.gp.export import DEFAULT_LOOP_FORM, zero_loop_vector
    from workbench.sim.loop import RECORD_LAYOUT
    from workbench.sim.setup import tracking_setup

    su = tracking_setup(prm, traj, 5, "observer", zero_loop_vector(DEFAULT_LOOP_FORM))
    _S, R, k, _m = loop.run(su.s0, su.W, su.p, su.theta, su.q, su.gp, prm.plant["rail_length"] / 2)
    assert k is None
    np.testing.assert_allclose(R[RECORD_LAYOUT.index("u")], a.inputs, rtol=0, atol=1e-12)


def test_quantisation_of_measurements(prm):
    q = prm.replace(quant_alpha=1e-3, quant_x=1e-4)
    res = track(q, paper_trajectory(q, speed=2.0), "observer", seed=0)
    assert res.status == "ok"
    np.testing.assert_allclose(res.measurements[:, 0] / 1e-3, np.round(res.measurements[:, 0] / 1e-3),
                               atol=1e-6)
    np.testing.assert_allclose(res.measurements[:, 1] / 1e-4, np.round(res.measurements[:, 1] / 1e-4),
                               atol=1e-6)


def test_plant_integration_converges(prm, swing):
    se = step_error(prm, swing.states, swing.inputs, 2, n_check=60)
    assert max(se["max_abs_error"].values()) < 1e-9
    traj = paper_trajectory(prm, speed=2.0)
    coarse = track(prm, traj, "observer", seed=0, n_sub=2)
    fine = track(prm, traj, "observer", seed=0, n_sub=8)
    assert np.abs(coarse.states - fine.states).max() < 1e-9


# ------------------------------------------------------------------ planner
def test_smoothstep_derivatives_and_ends():
    tau = np.linspace(0, 1, 2001)
    s = smoothstep(tau)
    h = tau[1] - tau[0]
    for j in range(3):
        np.testing.assert_allclose(np.gradient(s[j], h)[5:-5], s[j + 1][5:-5], atol=2e-4 * 10 ** j)
    for j in range(1, 4):
        assert abs(s[j][0]) < 1e-12 and abs(s[j][-1]) < 1e-12
    assert s[0][0] == 0 and abs(s[0][-1] - 1) < 1e-12


def test_planner_rejects_bad_moves(prm):
    with pytest.raises(DomainError, match="starts at"):
        plan([Move(0.0, 1.0, 0.0, 0.1), Move(0.5, 1.0, 0.1, 0.0)], 3.0, 1e-3)
    with pytest.raises(DomainError, match="amplitude"):
        paper_trajectory(prm, amplitude=0.59)
    with pytest.raises(DomainError, match="speed"):
        paper_trajectory(prm, speed=0.0)


# ------------------------------------------------------------------ bad input
def test_bad_input_raises_clearly(prm, swing):
    with pytest.raises(OptionError, match="unknown compensation mode 'kalman'"):
        track(prm, compensation="kalman")
    with pytest.raises(OptionError, match="needs a trained GP"):
        track(prm, compensation="gp")
    with pytest.raises(OptionError, match="seed = -1"):
        track(prm, seed=-1)
    with pytest.raises(InputTypeError, match="seed must be a non-negative integer"):
        simulate_swingup(prm, seed=1.5)
    with pytest.raises(InputTypeError, match="seed must be"):
        track(prm, seed=True)
    with pytest.raises(InputTypeError, match="trajectory must be a Trajectory"):
        track(prm, trajectory=[0, 1, 2])
    with pytest.raises(InputTypeError, match="gp must be a fitted FrictionGP"):
        track(prm, compensation="gp", gp="my gp")
    with pytest.raises(InputTypeError, match="params must be"):
        track({"a": 1})
    with pytest.raises(DomainError, match="initial_state"):
        track(prm, initial_state=[0, 0])
    with pytest.raises(OptionError, match="unknown loop setting"):
        track(prm, kick_strength=1.0)


def test_simresult_fields(swing):
    assert isinstance(swing, SimResult)
    n = len(swing.time)
    assert swing.states.shape == (n, 4) and swing.inputs.shape == (n,)
    assert swing.outputs.shape == (n,) and swing.estimates.shape == (n, 5)
    assert swing.ok and "SimResult(" in repr(swing)


def test_gp_extrapolation_warns_in_tracking(prm, swing):
    from workbench.gp import ExtrapolationWarning, train_gp

    # trained on the first 0.8 s only (tiny swings): a tracking run leaves that range
    short = simulate_swingup(prm, seed=0, duration=0.8)
    gp = train_gp(short, n_train=50)
    with pytest.warns(ExtrapolationWarning, match="length scales outside"):
        r = track(prm, paper_trajectory(prm, speed=2.0), "gp", gp=gp, seed=0)
    assert r.info["gp_max_std"] > 0


# ------------------------------------------------------------------ CLI, sweep
def test_cli_reproduce_writes_json_and_figures(tmp_path, capsys):
    import json

    from workbench.commands import main

    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out), "--seed", "3", "--no-integration-check"]) == 0
    d = json.loads((out / "reproduce.json").read_text())
    for key in ("max_tracking_error", "rms_tracking_error"):
        assert set(d[key]) >= {"none", "observer", "gp"}
        assert all(v > 0 for v in d[key].values())
    assert isinstance(d["reduction_percent"], float)
    assert set(d["swingup"]) >= {"time_s", "max_abs_x", "rail_half_length"}
    assert set(d["gp"]) >= {"n_train", "hyperparameters", "rmse_vs_true"}
    assert d["seed"] == 3 and d["runtime_s"] > 0
    assert d["swingup"]["max_abs_x"] < d["swingup"]["rail_half_length"]
    for name in ("fig3_swingup", "fig4_gp", "fig5_disturbance", "fig6_tracking", "fig7_errors"):
        assert (out / f"{name}.png").stat().st_size > 10_000
    assert "GP vs observer" in capsys.readouterr().out
    # the ablation (one seed by default): every row, in metres and rad/s^2
    from workbench.studies.experiment import ABLATION_ROWS, PIPELINES

    assert set(d["ablation"]) == set(ABLATION_ROWS)
    for row, v in d["ablation"].items():
        assert set(v) == {"max_tracking_error", "rms_tracking_error", "gp_rmse_vs_true",
                          "gp_rmse_slow_vs_true", "gp_coverage_2sigma"}
        assert 0 < v["rms_tracking_error"] < v["max_tracking_error"] < 0.05
        for m in ("gp_rmse_vs_true", "gp_rmse_slow_vs_true", "gp_coverage_2sigma"):
            assert (v[m] is None) == (row in ("oracle", "observer", "none"))
    assert d["best_pipeline"] in PIPELINES
    assert d["reduction_percent_best"] > d["reduction_percent"]
    assert d["ablation_detail"]["seeds"] == [3]
    # the grey-box law of the greybox pipelines, against the truth's
    law = d["ablation_detail"]["law_fit"]
    assert [s["seed"] for s in law["per_seed"]] == [3]
    np.testing.assert_allclose(law["coulomb"], law["true_law"]["coulomb"], rtol=0.05)


def test_cli_bad_input(tmp_path, capsys):
    from workbench.commands import main

    assert main(["sweep", "--dims", "gravity", "--out", str(tmp_path)]) == 2
    assert "unknown sweep dimension" in capsys.readouterr().err
    assert main(["reproduce", "--seed", "-4", "--out", str(tmp_path)]) == 2
    assert "seed = -4" in capsys.readouterr().err


def test_small_sweep(prm):
    from workbench.studies.sweep import sweep

    res = sweep(prm, n_seeds=1, dims={"speed": (1.0, 2.0), "noise_std": (1e-6,)},
                progress=False)
    assert len(res.rows) == 3 and res.n_runs == 1 + 3 * 3
    assert all(r["status"] == "ok" for r in res.rows)
    r1 = [r for r in res.rows if r["dimension"] == "speed" and r["value"] == 1.0][0]
    r0 = [r for r in res.rows if r["dimension"] == "noise_std"][0]
    assert r1["max_gp"] == pytest.approx(r0["max_gp"])          # same nominal point
    # the batched runs equal a single track() run
    from workbench.gp import FrictionGP, training_data

    sw = simulate_swingup(prm, seed=0, duration=10.0)
    X, y = training_data(sw)
    gp = FrictionGP(n_train=300, n_restarts=0, random_state=0).fit(X, y)
    single = track(prm, paper_trajectory(prm), "gp", gp=gp, seed=1)
    assert r1["max_gp"] == pytest.approx(single.info["max_tracking_error"], rel=1e-9)
    assert "GP vs obs" in res.table()


# ------------------------------------------------------------ review findings
@pytest.mark.parametrize("bad", [0, -1, 2.5, True, "2"])
def test_n_sub_and_chunk_must_be_integers_at_least_one(prm, bad):
    from workbench.sim.rig import plant_step

    with pytest.raises(OptionError, match=rf"n_sub = {bad!r} must be an integer >= 1"):
        plant_step(tuple(prm.effects), bad)
    with pytest.raises(OptionError, match=r"n_sub = .* must be an integer >= 1"):
        ClosedLoop(tuple(prm.effects), n_sub=bad, compile_=False)
    with pytest.raises(OptionError, match=r"chunk = .* must be an integer >= 1"):
        ClosedLoop(tuple(prm.effects), chunk=bad, compile_=False)
    with pytest.raises(OptionError, match=r"n_sub = .* must be an integer >= 1"):
        track(prm, paper_trajectory(prm), "none", n_sub=bad)
    with pytest.raises(OptionError, match=r"n_sub = .* must be an integer >= 1"):
        simulate_swingup(prm, duration=1.0, n_sub=bad)


def test_loop_setting_overrides_are_checked(prm):
    with pytest.raises(OptionError, match="Ts = 0.01 cannot be overridden"):
        settings_vector(prm, "none", Ts=0.01)
    with pytest.raises(OptionError, match="mode = 2 cannot be overridden"):
        settings_vector(prm, "none", mode=2)
    with pytest.raises(OptionError, match="mode = 2 cannot be overridden"):
        track(prm, paper_trajectory(prm), "none", mode=2)
    with pytest.raises(OptionError, match="unknown loop setting 'gain'"):
        settings_vector(prm, "none", gain=1.0)
    for key, val in (("return_time", 0), ("blend_time", -1), ("E_tol", -5), ("band", 2.0),
                     ("u_max", float("nan")), ("alpha_clip", 1.6)):
        with pytest.raises(DomainError, match=rf"loop setting {key} = {val!r} must be"):
            settings_vector(prm, "none", **{key: val})
    with pytest.raises(InputTypeError, match="E_tol = 'big'"):
        settings_vector(prm, "none", E_tol="big")
    with pytest.raises(DomainError, match="return_time = 0"):
        track(prm, paper_trajectory(prm), "none", return_time=0)
    q = settings_vector(prm, "none", blend_time=0.0, E_tol=0.2)
    assert q[SETTINGS_LAYOUT.index("E_tol")] == 0.2
    assert q[SETTINGS_LAYOUT.index("blend_time")] == 0.0


def test_very_short_swingup_is_refused_by_duration(prm):
    Ts = prm.design["sample_time"]
    for dur in (Ts / 4, Ts):
        with pytest.raises(DomainError, match=rf"duration = {dur!r} s gives [01] sample"):
            simulate_swingup(prm, duration=dur)
    with pytest.raises(InputTypeError, match="duration = '1'"):
        simulate_swingup(prm, duration="1")
    res = simulate_swingup(prm, duration=2 * Ts)
    assert len(res.time) == 2 and res.info["t_switch"] is None


def _diverging_track(monkeypatch, which):
    """Make the tracking runs selected by ``which(compensation, gp)`` report a divergence."""
    from workbench.studies import experiment

    orig = experiment.track

    def fake(*args, **kw):
        res = orig(*args, **kw)
        comp = kw.get("compensation", args[2] if len(args) > 2 else "none")
        if which(comp, kw.get("gp")):
            res.status, res.message, res.t_fail = "diverged", "diverged at t = 1.000 s: test", 1.0
        return res

    monkeypatch.setattr(experiment, "track", fake)


def test_headline_comparison_is_withheld_when_a_tracking_run_failed(monkeypatch):
    from workbench.studies import reproduce

    _diverging_track(monkeypatch, lambda comp, gp: comp == "observer")
    sm = reproduce(seed=0, n_train=100, alt_kernel=None, check_integration=False).summary
    assert sm.reduction_percent is None and sm.reduction_percent_rms is None
    assert sm.reduction_percent_vs_none is None
    assert any("observer diverged" in w and "reduction_percent = None" in w
               for w in sm.warnings)
    d = sm.to_dict()      # the JSON keeps the per-mode outcome beside the error tables
    assert d["status_by_mode"]["observer"]["status"] == "diverged"
    assert d["status_by_mode"]["gp"]["status"] == "ok"
    assert d["status_by_mode"]["none"]["max_tracking_error"] == d["max_tracking_error"]["none"]
    assert sm.modes["observer"].status == "diverged"


def test_cli_prints_the_alternative_gp_status(monkeypatch, tmp_path, capsys):
    import json

    from workbench.commands import main

    _diverging_track(monkeypatch, lambda comp, gp: comp == "gp" and gp.kernel == "se+linear")
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out), "--n-train", "100", "--no-figures",
                 "--no-integration-check"]) == 0
    d = json.loads((out / "reproduce.json").read_text())
    assert d["gp_alternative"]["status"] == "diverged"
    assert d["gp_alternative"]["reduction_percent"] is None
    assert isinstance(d["reduction_percent"], float)       # the paper's comparison stands
    row = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("gp (se+linear")]
    assert len(row) == 1 and row[0].rstrip().endswith("diverged")


def test_sweep_values_are_checked(prm):
    from workbench.studies.sweep import sweep

    with pytest.raises(OptionError, match="value 'fast' is not a finite number"):
        sweep(prm, n_seeds=1, dims={"speed": (1.0, "fast")}, progress=False)
    with pytest.raises(OptionError, match="'n_train': value 25.5 must be an integer"):
        sweep(prm, n_seeds=1, dims={"n_train": (25.5,)}, progress=False)
    with pytest.raises(OptionError, match="needs a sequence of numbers, got 2.0"):
        sweep(prm, n_seeds=1, dims={"speed": 2.0}, progress=False)
    with pytest.raises(OptionError, match="n_train = 10.5"):
        sweep(prm, n_seeds=1, dims={"speed": (1.0,)}, n_train=10.5, progress=False)


def test_sweep_skips_the_gp_after_a_failed_swingup(prm):
    from workbench.studies.sweep import sweep

    # 1 s is far too short to swing up: no hand-over, so no GP may be learned from it
    res = sweep(prm, n_seeds=1, dims={"speed": (1.0,)}, swingup_duration=1.0, progress=False)
    (row,) = res.rows
    assert row["swingup_status"] == "no_handover"
    assert row["status"].startswith("swing-up no_handover")
    assert "gp: not run (swing-up no_handover)" in row["status"]
    assert np.isnan(row["max_gp"]) and np.isnan(row["gp_rmse"])
    assert np.isnan(row["reduction_percent"]) and np.isfinite(row["max_observer"])
    assert res.n_runs == 1 + 2


def test_tracking_batch_reports_seed_and_friction_factors(prm):
    from workbench.studies.sweep import tracking_batch

    a = tracking_batch(prm, 2, seed=4, modes=("none",), vary=0.2, batch=2)
    b = tracking_batch(prm, 2, seed=4, modes=("none",), vary=0.2, batch=2)
    assert a["seed"] == 4 and a["modes"] == ["none", "none"]
    assert a["friction_factors"].shape == (2,)
    assert np.all(np.abs(a["friction_factors"] - 1) <= 0.2)
    np.testing.assert_array_equal(a["friction_factors"], b["friction_factors"])
    np.testing.assert_allclose(a["max_errors"], b["max_errors"], rtol=0, atol=0)


def test_best_pipeline_beats_the_papers_on_a_seeded_run(prm):
    from workbench.studies.experiment import ablation

    ab = ablation(prm, seeds=[1])
    t = ab.table
    best = ab.best_pipeline
    assert best not in ("paper", "true_curve", "oracle")
    assert t[best]["max_tracking_error"] < t["paper"]["max_tracking_error"]
    assert t[best]["max_tracking_error"] < t["observer"]["max_tracking_error"]
    # smoothed targets: smaller error and no lag against the true tau_R than the observer's
    sm = ab.smoother
    assert sm.tau_rmse < 0.5 * sm.observer_tau_rmse
    assert abs(sm.tau_lag_s) < 0.25 * abs(sm.observer_tau_lag_s)
    assert ab.targets.best_below_observer_percent == pytest.approx(
        100 * (1 - t[best]["max_tracking_error"] / t["observer"]["max_tracking_error"]))


def test_ablation_and_pipeline_bad_input(prm, swing):
    from workbench.studies import reproduce
    from workbench.studies.experiment import ablation, train_pipeline

    with pytest.raises(OptionError, match="unknown training pipeline 'magic'"):
        train_pipeline(swing, prm, "magic")
    with pytest.raises(OptionError, match="ablation_seeds = -1"):
        reproduce(prm, ablation_seeds=-1)
    with pytest.raises(InputTypeError, match="seeds must be a sequence"):
        ablation(prm, seeds=3)
    with pytest.raises(OptionError, match="n_jobs = 0"):
        ablation(prm, seeds=[0], n_jobs=0)


def test_ablation_workers_give_the_serial_result(prm):
    from workbench.studies.experiment import ablation

    a = ablation(prm, seeds=[0, 1], n_train=30, n_jobs=2)
    b = ablation(prm, seeds=[0, 1], n_train=30, n_jobs=1)
    assert a.table == b.table and a.per_seed == b.per_seed
    assert a.seeds == [0, 1] and a.spread["paper"]["max_tracking_error"]["n"] == 2
    assert a.failed == b.failed        # a GP without a loop form is reported, not fatal


def test_sweep_with_the_training_pipeline_as_a_dimension(prm, tmp_path):
    from workbench.studies.plots import plot_sweep
    from workbench.studies.sweep import sweep

    res = sweep(prm, n_seeds=1, dims={"speed": (1.0,)}, progress=False,
                pipelines=("paper", "smoothed+basis"))
    (row,) = res.rows
    assert row["max_gp"] == row["max_gp:paper"]
    assert row["reduction_percent"] == row["reduction_percent:paper"]
    assert row["max_gp:smoothed+basis"] < row["max_gp:paper"]
    assert row["gp_rmse:smoothed+basis"] > 0
    assert res.n_runs == 1 + 2 + 2
    assert "smoothed+basis vs obs [%]" in res.summary_rows()[0]
    assert save_figure(plot_sweep(res), tmp_path / "s.png").stat().st_size > 10_000
    with pytest.raises(OptionError, match="pipelines must be a non-empty sequence"):
        sweep(prm, n_seeds=1, dims={"speed": (1.0,)}, progress=False, pipelines=("magic",))


# ------------------------------------------------------- one plant (every entry point)
def _with(prm, **effects):
    out = prm.copy()
    for name, vals in effects.items():
        out.set_effect(name, vals)
    return out


def _open_loop(names, u, h, p, theta, n_sub=4):
    from workbench.sim.rig import plant_step, rig_state_names

    step = plant_step(tuple(names), n_sub)
    X = np.zeros(len(rig_state_names(tuple(names))))
    X[0] = 0.3
    out = []
    for uk in u:
        X = step(X, uk, h, p, theta).full().ravel()
        out.append(X[:4].copy())
    return np.array(out)


def test_rig_and_identification_share_one_plant_declaration():
    from workbench.ident.fitting.model import pendulum_model
    from workbench.model.plant import plant

    names = ("joint_viscous", "actuator_second_order", "input_delay", "angle_offset")
    assert pendulum_model(names).f is plant(names).f
    assert pendulum_model(names).h is plant(names).h
    assert pendulum_model(names).shift_index == plant(names).shift_index
    assert plant(names).state_names[-1] == "actuator_second_order.z0"


def test_rig_dead_time_is_the_exactly_shifted_zoh_input(prm):
    # an integer dead time of 3 samples = the undelayed plant fed the input 3 samples late;
    # 2.5 samples = the undelayed plant at half the sample time fed it 5 half-samples late
    Ts = 1e-3
    rng = np.random.default_rng(3)
    u = rng.uniform(-0.3, 0.3, 60)
    p = prm.vector()
    ref_int = _open_loop((), np.concatenate([np.zeros(3), u[:-3]]), Ts, p, np.zeros(0))
    got_int = _open_loop(("input_delay",), u, Ts, p, np.array([3 * Ts]))
    np.testing.assert_allclose(got_int, ref_int, atol=1e-12)
    u2 = np.repeat(u, 2)
    ref_frac = _open_loop((), np.concatenate([np.zeros(5), u2[:-5]]), Ts / 2, p, np.zeros(0),
                          n_sub=2)[1::2]
    got_frac = _open_loop(("input_delay",), u, Ts, p, np.array([2.5 * Ts]))
    np.testing.assert_allclose(got_frac, ref_frac, atol=1e-9)


def test_rig_second_order_loop_lags_the_first_order_one(prm):
    # a step command: the second-order loop starts from zero acceleration, so its
    # carriage velocity trails (3)'s at first; both settle at the command
    u = np.full(400, 0.2)
    p = prm.vector()
    first = _open_loop((), u, 1e-3, p, np.zeros(0))
    second = _open_loop(("actuator_second_order",), u, 1e-3, p, np.array([0.02]))
    assert np.all(second[:40, 3] < first[:40, 3])
    np.testing.assert_allclose([first[-1, 3], second[-1, 3]], 0.2, atol=0.01)


def test_closed_loop_truth_with_dead_time_second_order_and_sensor_effects(prm):
    nominal = track(prm, compensation="none", seed=1)
    truth = _with(prm, input_delay={"d": 0.003}, actuator_second_order={"T2": 0.003},
                  angle_offset={"d_alpha": 0.01})
    run = track(prm, compensation="none", seed=1, truth=truth)
    assert run.ok and nominal.ok
    # the sensors of the truth: the measured angle carries the encoder offset
    np.testing.assert_allclose(np.median(run.measurements[:, 0] - run.states[:, 0]), 0.01,
                               atol=1e-5)
    # the controller still uses the nominal model, so the truth costs tracking accuracy
    assert run.info["max_tracking_error"] > nominal.info["max_tracking_error"]
    assert len(loop_for(tuple(truth.effects)).state_names) == 14 + 1 + 128


def test_rig_refuses_a_dead_time_longer_than_its_buffer(prm):
    truth = _with(prm, input_delay={"d": 0.2})
    with pytest.raises(DomainError, match=r"effects.input_delay.d = 0.2 s.*below 0.128 s"):
        track(prm, truth=truth)


def test_reproduce_cli_accepts_dead_time_and_second_order_loop(tmp_path, prm):
    from workbench.commands import main

    f = tmp_path / "rig.toml"
    f.write_text("[effects.joint_viscous]\nb = 2e-3\n[effects.input_delay]\nd = 0.002\n"
                 "[effects.actuator_second_order]\nT2 = 0.002\n")
    rc = main(["reproduce", "--params", str(f), "--out", str(tmp_path / "o"), "--no-figures",
               "--no-integration-check", "--n-train", "100"])
    assert rc == 0
    import json

    sm = json.loads((tmp_path / "o" / "reproduce.json").read_text())
    assert set(sm["status"]) == {"none", "observer", "gp"} and sm["status"]["none"] == "ok"


@pytest.mark.slow      # ~15 s (cluster start); test_montecarlo covers map_tasks on Dask by default
def test_sweep_on_a_local_dask_cluster_equals_the_single_process_run(prm):
    from workbench.studies import sweep

    kw = dict(n_seeds=1, dims={"speed": (1.0,)}, n_train=30, swingup_duration=6.0,
              progress=False)
    one = sweep(prm, **kw)
    two = sweep(prm, workers=2, **kw)
    assert repr(one.rows) == repr(two.rows)           # repr: NaN cells compare equal


def test_reproduce_with_20ms_dead_time_says_what_failed_and_where_to_look(tmp_path, capsys):
    from workbench.commands import main

    f = tmp_path / "rig.toml"
    f.write_text("[effects.joint_viscous]\nb = 2e-3\n[effects.input_delay]\nd = 0.02\n")
    assert main(["reproduce", "--params", str(f), "--out", str(tmp_path / "o"),
                 "--no-figures"]) == 1       # a negative result, not bad input
    out = capsys.readouterr().out
    assert "the swing-up run failed: diverged" in out and "workbench robustness" in out


def test_rig_parameter_effect_equals_the_changed_truth_parameter(prm):
    # actuator_lag (entry "parameters", T1 -> r T1) in the truth = a truth with T1 r; the
    # controller keeps the nominal T1 in both
    lag = _with(prm, actuator_lag={"r": 1.05})
    slow = prm.replace(T1=1.05 * prm.plant["T1"])
    a = track(prm, compensation="observer", seed=2, truth=lag)
    b = track(prm, compensation="observer", seed=2, truth=slow)
    c = track(prm, compensation="observer", seed=2)
    np.testing.assert_allclose(a.states, b.states, atol=1e-9)
    assert np.abs(a.states - c.states).max() > 1e-4


def test_sweep_encoder_counts_dimension(prm):
    from workbench.studies.sweep import _check_values, _variant, encoder_step

    p, speed, n = _variant(prm, "encoder_counts", 4096)
    assert p.sim["quant_alpha"] == pytest.approx(2 * math.pi / 4096) == encoder_step(4096)
    assert (speed, n) == (1.0, None) and prm.sim["quant_alpha"] == 0.0
    with pytest.raises(OptionError, match="'encoder_counts': value 100.5 must be an integer"):
        _check_values("encoder_counts", [100.5])


@pytest.mark.slow
def test_greybox_meets_the_claim_with_realistic_sensors(prm):
    # the issue-31 claim on three seeds (the 10-seed table: docs/gp.md)
    from workbench.studies.experiment import ablation, realistic_sensors

    ab = ablation(realistic_sensors(prm), seeds=[0, 1, 2])
    t = ab.targets
    assert ab.best_pipeline.startswith("greybox")
    assert t.met_below_observer and t.met_near_oracle
    g, sb = ab.table["greybox"], ab.table["smoothed+basis"]
    assert g["max_tracking_error"] < sb["max_tracking_error"]
    assert g["gp_rmse_slow_vs_true"] < sb["gp_rmse_slow_vs_true"]


def test_encoder_study_verdicts_and_resolution():
    import importlib.util
    from pathlib import Path

    from workbench.studies.experiment import ABLATION_ROWS

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("encoder_sweep",
                                                  root / "analyses" / "encoder_sweep.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)

    def point(name, dim, value, greybox, smoothed):
        t = {r: {"max_tracking_error": 0.005} for r in ABLATION_ROWS}
        t["observer"]["max_tracking_error"], t["oracle"]["max_tracking_error"] = 0.007, 0.003
        t["greybox"]["max_tracking_error"] = greybox
        t["smoothed"]["max_tracking_error"] = smoothed
        noise = 1e-5 if dim != "noise_std" else value
        return {"name": name, "dimension": dim, "value": value, "table": t,
                "verdicts": mod.verdicts(t),
                "sensors": {} if dim == "ideal" else {"noise_std_alpha": noise},
                "law_fit": {}}

    pts = [point("ideal", "ideal", None, 0.0031, 0.0030),
           point("counts=1024", "encoder_counts", 1024, 0.0050, 0.009),
           point("counts=4096", "encoder_counts", 4096, 0.0033, 0.0036),   # 52.9 %, 10 %
           point("counts=40000", "encoder_counts", 40000, 0.0031, 0.0041),  # smoothed +37 %
           point("noise=0", "noise_std", 0.0, 0.0031, 0.0041)]
    v = pts[2]["verdicts"]["greybox"]
    assert v["below_observer_percent"] == pytest.approx(100 * 3.7 / 7) and v["meets_claim"]
    assert not pts[3]["verdicts"]["smoothed"]["meets_claim"]        # 36.7 % above the oracle
    res = {"seeds": [0, 1], "commit": "abc1234", "points": pts}
    res["from_resolution"] = mod.from_resolution(res)
    assert res["from_resolution"]["greybox"] == 4096
    assert res["from_resolution"]["smoothed"] is None
    # the tables of docs/gp.md are generated from the committed study: tests/test_docs.py


def test_cli_sweep_realistic_sensors_sweeps_around_them(tmp_path, monkeypatch):
    # `sweep --realistic-sensors` hands the sweep the quantised encoder and its noise
    import importlib

    from workbench.commands import main
    from workbench.studies.experiment import REALISTIC_SENSORS

    sw = importlib.import_module("workbench.studies.sweep")
    seen = {}

    class Stop(Exception):
        pass

    def fake_sweep(prm, **kw):
        seen["sim"], seen["dims"] = dict(prm.sim), kw["dims"]
        raise Stop

    monkeypatch.setattr(sw, "sweep", fake_sweep)
    # the stand-in stops the command after the sweep was called (an internal error's exit)
    assert main(["sweep", "--realistic-sensors", "--dims", "encoder_counts", "--out",
                 str(tmp_path / "s"), "--no-progress"]) != 0
    assert {k: seen["sim"][k] for k in REALISTIC_SENSORS} == REALISTIC_SENSORS
    assert list(seen["dims"]) == ["encoder_counts"]
    assert main(["sweep", "--dims", "speed", "--out", str(tmp_path / "t"),
                 "--no-progress"]) != 0
    assert seen["sim"]["quant_alpha"] == 0.0 and list(seen["dims"]) == ["speed"]
