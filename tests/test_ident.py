"""Measurements, model and compare of the model-versus-measurement loop (issue 5)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io as sio

from workbench.errors import DataError, OptionError, ParameterError
from workbench.ident import (compare, fit_percent, from_arrays, load_measurement, nrmse,
                             pendulum_model, point_mass_equivalent)
from workbench.ident.fitting.simulate import (
    Simulator, hidden_case, integration_error, multisine, shifted_input,
    synthetic_run,
)
from workbench.model.effects import JointCoulomb
from workbench.model.params import Parameters
from workbench.model.symbolic import effect_vector


def _write_csv(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(f"{v:.10g}" for v in r)
                                                        for r in rows) + "\n")
    return path


@pytest.fixture
def good_rows():
    t = np.arange(200) * 1e-3
    return np.column_stack([t, 0.1 * np.sin(t), 0.01 * t, np.pi - 0.1 * np.cos(3 * t)])


# -- loader -------------------------------------------------------------------------------
def test_csv_roundtrip_and_extra_columns(tmp_path, good_rows):
    rows = np.column_stack([good_rows, np.ones(len(good_rows))])
    p = _write_csv(tmp_path / "run.csv", ["t", "u", "x", "alpha", "temperature"], rows)
    before = p.read_bytes()
    m = load_measurement(p)
    np.testing.assert_allclose(m.alpha, good_rows[:, 3], rtol=1e-9)
    np.testing.assert_allclose(m.dt, 1e-3, rtol=1e-9)
    assert m.outputs.shape == (200, 2) and m.inputs.shape == (200, 1)
    assert p.read_bytes() == before  # never modified on disk


def test_missing_column(tmp_path, good_rows):
    p = _write_csv(tmp_path / "run.csv", ["t", "u", "x", "angle"], good_rows)
    with pytest.raises(DataError, match=r"missing column\(s\) \['alpha'\]"):
        load_measurement(p)


def test_duplicated_column(tmp_path, good_rows):
    p = _write_csv(tmp_path / "run.csv", ["t", "u", "alpha", "alpha"], good_rows)
    with pytest.raises(DataError, match="duplicated column"):
        load_measurement(p)
    with pytest.raises(OptionError, match="twice"):
        load_measurement(p, columns="t=t,alpha=alpha,alpha=u")


def test_nan_and_time_checks(tmp_path, good_rows):
    bad = good_rows.copy()
    bad[17, 3] = np.nan
    with pytest.raises(DataError, match="NaN/inf.*sample 17"):
        load_measurement(_write_csv(tmp_path / "a.csv", ["t", "u", "x", "alpha"], bad))
    bad = good_rows.copy()
    bad[50, 0] = bad[49, 0]
    with pytest.raises(DataError, match="not strictly increasing at sample 50"):
        load_measurement(_write_csv(tmp_path / "b.csv", ["t", "u", "x", "alpha"], bad))
    bad = good_rows.copy()
    bad[100:, 0] += 0.0004  # one long interval
    with pytest.raises(DataError, match="non-uniform sampling.*0.0014"):
        load_measurement(_write_csv(tmp_path / "c.csv", ["t", "u", "x", "alpha"], bad))
    m = load_measurement(tmp_path / "c.csv", resample=1e-3)
    assert any("resampled" in n for n in m.notes)
    np.testing.assert_allclose(np.diff(m.time), 1e-3, rtol=1e-6)


def test_degrees_detected_and_converted(tmp_path, good_rows):
    deg = good_rows.copy()
    deg[:, 3] = np.rad2deg(deg[:, 3])
    p = _write_csv(tmp_path / "d.csv", ["t", "u", "x", "alpha"], deg)
    with pytest.raises(DataError, match="looks like degrees"):
        load_measurement(p)
    m = load_measurement(p, columns="t=t,u=u,x=x,alpha=alpha:deg")
    np.testing.assert_allclose(m.alpha, good_rows[:, 3], rtol=1e-9)


def test_mat_simulink_struct_and_free_swing(tmp_path):
    t = 60 + np.arange(300) * 1e-4
    th = np.pi + 0.05 * np.cos(8 * (t - 60))
    sio.savemat(tmp_path / "r.mat", {"Theta1": {"time": t, "signals": {"values": th}}})
    with pytest.raises(DataError, match="needs a column map"):
        load_measurement(tmp_path / "r.mat")
    with pytest.raises(DataError, match="no field 'value'"):
        load_measurement(tmp_path / "r.mat", columns="t=Theta1.time,alpha=Theta1.signals.value")
    m = load_measurement(tmp_path / "r.mat", columns="t=Theta1.time,alpha=Theta1.signals.values",
                         time_range="60.01:60.02")
    assert m.excited() == {"alpha": True, "x": False, "u": False}
    assert not m.measured["x"] and any("free swing" in n for n in m.notes)
    assert m.time[0] >= 60.01 - 1e-12 and m.time[-1] <= 60.02 + 1e-12


def test_metrics_match_matlab_definition():
    y = np.array([1.0, 2.0, 4.0, 3.0])
    yh = np.array([1.5, 2.0, 3.0, 3.0])
    e = np.linalg.norm(y - yh) / np.linalg.norm(y - y.mean())
    np.testing.assert_allclose(fit_percent(y, yh), 100 * (1 - e))
    np.testing.assert_allclose(nrmse(y, yh), e)


# -- model --------------------------------------------------------------------------------
def test_point_mass_equivalent_keeps_inertia_and_gravity_torque():
    pm = point_mass_equivalent(0.14758, 0.14775, 1.0912e-4)
    np.testing.assert_allclose(pm["m"] * pm["a"] ** 2, 0.14758 * 0.14775 ** 2 + 1.0912e-4)
    np.testing.assert_allclose(pm["m"] * pm["a"], 0.14758 * 0.14775)


def test_effects_at_null_values_leave_the_model_unchanged(params):
    t, u = multisine(2.0, 1e-3, seed=3)
    base = pendulum_model(list(params.effects))
    x0 = [np.pi - 0.2, 0.1, 0.0, 0.0]
    ref = Simulator(base, 1e-3).run(x0, u, params.vector(), effect_vector(params)).outputs
    from workbench.model.effects import DEFAULT_LIBRARY
    for name in ("joint_stribeck", "joint_quadratic_drag", "input_delay", "actuator_lag",
                 "velocity_saturation", "acceleration_limit", "rod_inertia", "angle_offset",
                 "angle_scale", "position_offset"):
        pr = params.copy()
        pr.set_effect(name, DEFAULT_LIBRARY.get(name).null)
        mdl = pendulum_model(list(pr.effects))
        out = Simulator(mdl, 1e-3).run(x0 + [0.0] * (mdl.nx - 4), u, pr.vector(),
                                       effect_vector(pr)).outputs
        np.testing.assert_allclose(out, ref, atol=1e-12, err_msg=name)


def test_sensitivities_match_finite_differences(params):
    t, u = multisine(1.0, 1e-3, seed=1)
    pr = params.copy()
    pr.set_effect("input_delay", {"d": 0.0137})
    mdl = pendulum_model(list(pr.effects))
    sim = Simulator(mdl, 1e-3)
    th = np.array(effect_vector(pr))
    x0 = [np.pi - 0.3, 0.2, 0.0, 0.1]
    free = (("x0", 1), ("p", 3), ("theta", 1), ("theta", 3))
    res = sim.run(x0, u, pr.vector(), th, free=free)
    for j, (kind, i) in enumerate(free):
        h = 1e-6
        xx, pp, tt = np.array(x0, float), pr.vector(), th.copy()
        {"x0": xx, "p": pp, "theta": tt}[kind][i] += h
        fd = (sim.run(xx, u, pp, tt).outputs - sim.run(x0, u, pr.vector(), th).outputs) / h
        np.testing.assert_allclose(res.sensitivities[:, :, j], fd, atol=1e-4 * (
            1 + np.abs(fd).max()), err_msg=str((kind, i)))


def test_fitted_dead_time_switches_the_input_where_the_rig_does(params):
    # a fractional dead time: the identification model splits each interval at the
    # switching instant, as the rig does, so the two agree to the integration error;
    # the input averaged over the interval (the former scheme) differs by far more
    from workbench.sim.rig import plant_step, rig_state_names

    pr = params.copy()
    pr.set_effect("input_delay", {"d": 0.00237})
    names = tuple(pr.effects)
    rng = np.random.default_rng(5)
    u = np.concatenate([[0.0], rng.uniform(-0.3, 0.3, 399)])   # rig: commands < t=0 are 0
    p, th = pr.vector(), np.array(effect_vector(pr))
    step = plant_step(names, 4)
    X = np.zeros(len(rig_state_names(names)))
    X[:4] = [np.pi - 0.3, 0.1, 0.0, 0.0]
    rig = []
    for uk in u:
        rig.append(X[:4].copy())
        X = step(X, uk, 1e-3, p, th).full().ravel()
    rig = np.array(rig)
    got = Simulator(pendulum_model(names), 1e-3, n_sub=4).run(rig[0], u, p, th).states
    np.testing.assert_allclose(got, rig, atol=1e-10)
    base = params.copy()
    ud = shifted_input(u, 1e-3, 0.00237)
    avg = Simulator(pendulum_model(tuple(base.effects)), 1e-3, n_sub=4).run(
        rig[0], ud, base.vector(), np.array(effect_vector(base))).states
    assert np.abs(avg - rig).max() > 1e3 * np.abs(got - rig).max()


def _acceleration_limit_run():
    # calibration seed 9000: a hanging multisine at 200 Hz, the drive's acceleration
    # limit of 0.8 m/s^2 active, x measured to 1e-5 m
    from workbench.studies.truth import truth_pair

    meas, clean, model, truth, s = truth_pair("hanging", 9000, "acceleration_limit", 0,
                                              rates=(200.0, 500.0), min_s=10.0, max_s=30.0,
                                              max_samples=5000)
    return meas, model, truth, s


def test_kinked_effect_is_integrated_finely():
    meas, _, truth, s = _acceleration_limit_run()
    m = pendulum_model(tuple(truth.effects))
    assert pendulum_model(()).substeps(meas.dt) == 1 and m.substeps(meas.dt) == 10
    assert m.substeps(1e-3) == 2 and m.substeps(0.5e-3) == 1
    x0 = np.zeros(m.nx)
    x0[0] = np.pi - 0.1
    p, th = truth.vector(), np.array(effect_vector(truth))

    noise = np.hypot(s["noise_x"], s["quant_x"] / np.sqrt(12))
    rms = dict(zip((1, 10), integration_error(m, meas.dt, x0, meas.u, p, th, (1, 10))[:, 1]
                   / noise))
    # one step per sample: the clip's kinks leave x above its noise; the model's own
    # sub-steps (0.5 ms) well below it, where no fit can mistake it for an effect
    assert rms[1] > 1.0 and rms[10] < 0.03
    assert Simulator(m, meas.dt).n_sub == 10 and Simulator(pendulum_model(()), 5e-3).n_sub == 1


@pytest.mark.slow
def test_acceleration_limit_alone_is_named():
    # with one RK4 step per sample the loop also added velocity_saturation (v_sat just
    # below the command's peak) and proposed plant.T1 off by -0.0 %
    from workbench.ident.search.diagnose import diagnose

    meas, model, _, _ = _acceleration_limit_run()
    d = diagnose(meas, model, auto=True, max_steps=2)
    assert d.verdict["missing"] == ["acceleration_limit"]


def test_negative_dead_time_is_refused(params):
    pr = params.copy()
    pr.set_effect("input_delay", {"d": 0.01})
    th = np.array(effect_vector(pr))
    th[pendulum_model(tuple(pr.effects)).shift_index] = -1e-3
    with pytest.raises(ParameterError, match="dead time d = -0.001 s"):
        Simulator(pendulum_model(tuple(pr.effects)), 1e-3).run(
            [np.pi, 0, 0, 0], np.zeros(10), pr.vector(), th)


def test_shifted_input_interpolates_the_held_samples():
    u = np.array([0.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(shifted_input(u, 0.1, 0.15), [0.0, 0.0, 0.5, 1.5])
    np.testing.assert_allclose(shifted_input(u, 0.1, 0.0), u)


# -- compare ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def hanging_run():
    prm = Parameters.default()
    t, u = multisine(12.0, 1e-3, seed=7)
    return prm, synthetic_run(prm, t, u, [np.pi - 0.2, 0, 0, 0], seed=7)


def test_compare_true_model_fits_and_reports_horizon(hanging_run):
    prm, meas = hanging_run
    c = compare(meas, prm)
    assert c.horizon.kind == "simulation"
    assert c.fit_percent["alpha"] > 99 and c.fit_percent["x"] > 99
    assert "simulation" in c.horizon.describe()
    bad = compare(meas, prm.without_effect("joint_coulomb"))
    assert bad.fit_percent["alpha"] < c.fit_percent["alpha"] - 5


def test_compare_prediction_horizon_override(hanging_run):
    prm, meas = hanging_run
    c = compare(meas, prm, horizon=50)
    assert c.horizon.kind == "prediction" and c.horizon.k == 50
    assert "50-step-ahead" in c.horizon.describe()
    assert c.fit_percent["alpha"] > 95
    with pytest.raises(OptionError, match="horizon"):
        compare(meas, prm, horizon="forever")


def test_from_arrays_checks_lengths():
    with pytest.raises(DataError, match="has 9 samples"):
        from_arrays(np.arange(10.0), np.zeros(9), np.zeros(10), np.zeros(10))


def test_compare_with_problem_rejects_conflicting_arguments(hanging_run):
    from workbench.ident.fitting.problem import FitProblem

    prm, meas = hanging_run
    prob = FitProblem(meas, prm, horizon="simulation")
    c = compare(meas, problem=prob)
    assert c.horizon.kind == "simulation" and c.fit_percent["alpha"] > 99
    compare(meas, prm, horizon="simulation", effects=list(prm.effects), problem=prob)
    with pytest.raises(OptionError, match="horizon 20"):
        compare(meas, prm, horizon=20, problem=prob)
    with pytest.raises(OptionError, match="params differ"):
        compare(meas, prm.without_effect("joint_coulomb"), problem=prob)
    with pytest.raises(OptionError, match=r"effects \['joint_viscous'\] differ"):
        compare(meas, effects=["joint_viscous"], problem=prob)
    other = from_arrays(meas.time, meas.u, meas.x, meas.alpha, source="other")
    with pytest.raises(OptionError, match="not the problem's measurement"):
        compare(other, problem=prob)
    with pytest.raises(OptionError, match="needs params"):
        compare(meas)


def test_fit_problem_checks_start_and_weights_keys(hanging_run):
    from workbench.ident.fitting.problem import FitProblem

    prm, meas = hanging_run
    prob = FitProblem(meas, prm, horizon="simulation")
    with pytest.raises(OptionError, match=r"start values for \['T1'\].*estimated quantities"):
        prob.fit(["x0.alpha"], start={"T1": 0.1}, max_nfev=0)
    with pytest.raises(OptionError, match=r"missing \['x'\].*fitted channels \['alpha', 'x'\]"):
        FitProblem(meas, prm, weights={"alpha": 1e-3})
    with pytest.raises(OptionError, match=r"unexpected \['beta'\]"):
        FitProblem(meas, prm, weights={"alpha": 1e-3, "x": 1e-3, "beta": 1.0})
    with pytest.raises(OptionError, match=r"weights\['x'\] = -1"):
        FitProblem(meas, prm, weights={"alpha": 1e-3, "x": -1.0})
    ok = FitProblem(meas, prm, weights={"alpha": 2e-3, "x": 1e-3})
    np.testing.assert_allclose(ok._w, [2e-3, 1e-3])


def test_prbs_is_drift_free_and_keeps_the_carriage_on_the_rail(params):
    from workbench.ident.fitting.simulate import prbs

    dt, amp, hold = 1e-2, 0.3, 0.15
    t, u = prbs(100.0, dt, amplitude=amp, hold=hold, seed=3)
    assert t.size == u.size == 10000
    np.testing.assert_allclose(np.abs(u), amp)
    assert np.mean(u[:-1] != u[1:]) > 0.2 * dt / hold   # still switches randomly
    disp = np.cumsum(u) * dt
    assert np.max(np.abs(disp)) <= amp * hold * (1 + 1e-9)
    meas = synthetic_run(params, t, u, [np.pi - 0.2, 0, 0, 0], seed=3, n_sub=2)
    assert np.max(np.abs(meas.x)) < 0.5 * params.plant["rail_length"]
    t2, u2 = prbs(100.0, dt, seed=4)
    assert not np.array_equal(u, u2)


def test_hidden_case_checks_its_inputs():
    from workbench.errors import InputTypeError, ParameterError
    from workbench.ident.fitting.simulate import hidden_case

    with pytest.raises(ParameterError, match=r"'joint_magic'.*expected one of \[.*"
                                             r"'joint_coulomb'"):
        hidden_case(["joint_magic"], 0, duration=0.2)
    for bad in (2, -1, True, "0"):
        with pytest.raises(OptionError, match=rf"magnitude = {bad!r}; expected 0"):
            hidden_case(["joint_coulomb"], bad, duration=0.2)
    with pytest.raises(InputTypeError, match="sequence of effect names"):
        hidden_case("joint_coulomb", 0, duration=0.2)
    with pytest.raises(ParameterError, match="only once"):
        hidden_case(["joint_coulomb", "joint_coulomb"], 0, duration=0.2)
    with pytest.raises(OptionError, match="u_kind"):
        hidden_case(["joint_coulomb"], 0, duration=0.2, u_kind="step")
    meas, model, truth = hidden_case(["joint_coulomb"], 1, duration=0.2)
    assert "joint_coulomb" not in model.effects
    assert truth.effects["joint_coulomb"]["m_R0"] == JointCoulomb.magnitudes[1]["m_R0"] == 0.003


def test_fit_result_reports_bic_with_effective_sample_size(hanging_run):
    from workbench.ident.fitting.problem import FitProblem

    prm, meas = hanging_run
    prob = FitProblem(meas, prm.without_effect("joint_coulomb"), horizon="simulation")
    fr = prob.fit(prob.x0_names(), max_nfev=20)
    assert fr.tau > 1.5  # a wrong model: correlated residual, N_eff well below N
    np.testing.assert_allclose(fr.n_eff, fr.n_samples / fr.tau)
    np.testing.assert_allclose(fr.bic_eff, fr.V / fr.tau + fr.n_params * np.log(fr.n_eff))
    np.testing.assert_allclose(fr.bic, fr.V + fr.n_params * np.log(fr.n_samples))
    assert fr.bic_eff != fr.bic


def test_simulation_through_buffers_is_the_call_exactly(monkeypatch):
    # the mapped step reads and writes NumPy memory (Function.buffer); the call of the
    # same function, which converts every output, must give the same bits, with and
    # without sensitivities, restarts and a dead time, over several chunks
    import workbench.ident.fitting.simulate as simulate

    meas, model, _ = hidden_case(["joint_coulomb", "input_delay"], 0, duration=10.0,
                                 dt=1e-3, seed=0)
    sim = simulate.Simulator(pendulum_model(list(model.effects)), meas.dt)
    assert meas.n > 2 * simulate.CHUNK
    p, th = model.vector(), np.array(effect_vector(model))
    xhat = np.column_stack([meas.alpha, 0 * meas.u, meas.x, meas.u])
    cases = [dict(free=(("x0", 0), ("p", 2), ("theta", 0))),
             dict(free=(("xr", 1),), resets=np.arange(meas.n) % 300 == 0, xhat=xhat), {}]
    for kw in cases:
        # the fast path is the one taken (else the comparison would be of one path)
        assert simulate._dense(sim._mapped(tuple(kw.get("free", ())), simulate.CHUNK))
        fast = sim.run([np.pi - 0.2, 0, 0, 0], meas.u, p, th, **kw)
        with monkeypatch.context() as m:
            m.setattr(simulate, "_dense", lambda F: False)
            slow = sim.run([np.pi - 0.2, 0, 0, 0], meas.u, p, th, **kw)
        for name in ("states", "outputs", "sensitivities"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)


def test_compiled_step_gives_the_vm_results_bit_for_bit(monkeypatch):
    # a step function is compiled once the VM has simulated JIT_AFTER_SAMPLES with it;
    # the compiled twin must give the same bits (so where the switch falls changes no
    # decision), and WORKBENCH_JIT=0 keeps the VM
    import shutil

    import workbench.ident.fitting.simulate as simulate

    if shutil.which("gcc") is None:
        pytest.skip("no gcc on the PATH: the simulator stays on CasADi's VM")
    meas, model, _ = hidden_case(["joint_coulomb", "input_delay"], 0, duration=2.0,
                                 dt=1e-3, seed=3)
    model.set_effect("joint_coulomb")
    gm = pendulum_model(list(model.effects), model.library)
    p, th = model.vector(), np.array(effect_vector(model))
    free = (("x0", 0), ("x0", 1), ("p", 0), ("theta", 0), ("theta", 1))
    monkeypatch.setattr(simulate, "JIT_AFTER_SAMPLES", 3 * meas.n)
    # a dt no other test uses, so this step function starts its count at 0 here
    sim = simulate.Simulator(gm, meas.dt * (1 + 1e-12))
    step = simulate._step_function(gm, sim.dt, sim.n_sub, free)
    runs = []
    for _ in range(5):
        runs.append(sim.run([0.3, 0, 0, 0], meas.u, p, th, free=free))
    assert step.fast is not None and step.fast is not step.vm
    assert step.fast.is_a("External", True)
    for r in runs[1:]:
        for name in ("states", "outputs", "sensitivities"):
            np.testing.assert_array_equal(getattr(r, name), getattr(runs[0], name))
    monkeypatch.setenv("WORKBENCH_JIT", "0")
    sim2 = simulate.Simulator(gm, meas.dt * (1 + 2e-12))
    for _ in range(4):
        sim2.run([0.3, 0, 0, 0], meas.u, p, th, free=free)
    step2 = simulate._step_function(gm, sim2.dt, sim2.n_sub, free)
    assert step2.fast is step2.vm
