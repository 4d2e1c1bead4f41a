"""GP learning of the friction term: recovery, CasADi export, extrapolation, bad input."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from workbench.errors import DataError, InputTypeError, OptionError, WorkbenchError
from workbench.gp import (
    DEFAULT_LOOP_FORM, ExtrapolationWarning, FrictionGP, chebyshev_vector, loop_function,
    loop_mean, loop_vector, observer_delay, train_gp, training_data, true_friction,
)
from workbench.model.params import Parameters


@pytest.fixture(scope="module")
def prm():
    return Parameters.default()


@pytest.fixture(scope="module")
def noisy_samples(prm):
    rng = np.random.default_rng(0)
    x = rng.uniform(-8, 8, 2000)
    return x, true_friction(prm, x) + 0.01 * rng.standard_normal(x.size)


@pytest.fixture(scope="module")
def fitted(noisy_samples):
    x, y = noisy_samples
    return {k: FrictionGP(kernel=k, n_train=200, subsample="stratified").fit(x, y)
            for k in ("se", "se+linear")}


def test_true_friction_is_the_paper_formula(prm):
    ad = np.array([-2.0, -0.01, 0.0, 0.3, 5.0])
    b = prm.effects["joint_viscous"]["b"]
    m0, eps = prm.effects["joint_coulomb"]["m_R0"], prm.effects["joint_coulomb"]["epsilon"]
    tau = b * ad + m0 * np.tanh(ad / eps)          # (2), printed
    np.testing.assert_allclose(true_friction(prm, ad),
                               -tau / (prm.plant["m"] * prm.plant["a"] ** 2), rtol=1e-13)


def test_gp_recovers_known_friction_curve(prm, fitted):
    # stated tolerance: RMS error below 5 % of the curve's RMS (noise std 0.01 rad/s^2,
    # a steep tanh step at 0 of width epsilon = 0.05 rad/s that a stationary SE kernel
    # can only round off)
    for gp in fitted.values():
        e = gp.error_vs_true(prm)
        assert e["rmse"] < 0.05 * e["true_rms"], (gp, e)
    # away from the step the fit is close to the noise level
    e = fitted["se"].error_vs_true(prm, lo=1.0, hi=7.5)
    assert e["rmse"] < 0.01


def test_gp_smooth_curve_recovered_to_noise_level(prm):
    smooth = prm.copy()
    smooth.set_effect("joint_coulomb", {"m_R0": 0.01, "epsilon": 0.5})
    rng = np.random.default_rng(1)
    x = rng.uniform(-8, 8, 1000)
    y = true_friction(smooth, x) + 0.01 * rng.standard_normal(x.size)
    gp = FrictionGP(n_train=200).fit(x, y)
    e = gp.error_vs_true(smooth)
    assert e["rmse"] < 0.006 and e["coverage_2sigma"] > 0.95
    assert gp.hyperparameters_["noise_std"] == pytest.approx(0.01, rel=0.3)


def test_casadi_export_matches_sklearn(fitted):
    z = np.linspace(-12, 12, 97)
    for gp in fitted.values():
        mean_fn, var_fn = gp.casadi_functions()
        mu, sd = gp.predict(z, return_std=True, warn=False)
        mu_ca = np.array([float(mean_fn(v)) for v in z])
        sd_ca = np.sqrt(np.array([float(var_fn(v)) for v in z]))
        np.testing.assert_allclose(mu_ca, mu, atol=1e-6, rtol=0)
        np.testing.assert_allclose(sd_ca, sd, atol=1e-6, rtol=0)


def test_loop_form_matches_sklearn_with_padding(fitted):
    z = np.linspace(-10, 10, 51)
    for gp in fitted.values():
        for n in (gp.n_train_, gp.n_train_ + 17):
            f = loop_mean(n)
            vec = gp.loop_vector(n)
            got = np.array([float(f(v, vec)) for v in z])
            np.testing.assert_allclose(got, gp.predict(z, warn=False), atol=1e-9, rtol=0)
    with pytest.raises(OptionError, match="fewer than"):
        fitted["se"].loop_vector(5)


def test_chebyshev_loop_form_matches_sklearn(fitted):
    z = np.linspace(-40, 40, 4001)
    for gp in fitted.values():
        form, vec = gp.loop_data()
        assert form == DEFAULT_LOOP_FORM
        f = loop_function(form).map(z.size)
        got = np.asarray(f(z[None, :], np.tile(vec[:, None], (1, z.size)))).ravel()
        np.testing.assert_allclose(got, gp.predict(z, warn=False), atol=1e-8, rtol=0)


def test_chebyshev_form_refuses_what_it_cannot_represent(noisy_samples):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    x, y = noisy_samples
    m = GaussianProcessRegressor(kernel=ConstantKernel(0.1) * RBF(0.002), optimizer=None,
                                 alpha=1e-4).fit(x[:300, None], y[:300])
    assert chebyshev_vector(m) is None          # the kernel-sum form is used instead
    z = np.linspace(-8, 8, 101)
    v = loop_vector(m)
    got = np.array([float(loop_mean(300)(q, v)) for q in z])
    np.testing.assert_allclose(got, m.predict(z[:, None]), atol=1e-9)


def test_far_extrapolation_warns_and_variance_rises(fitted):
    gp = fitted["se"]
    with pytest.warns(ExtrapolationWarning, match="length scales from the training"):
        mu, sd = gp.predict([0.0, 40.0], return_std=True)
    h = gp.hyperparameters_
    prior = np.sqrt(h["signal_std"] ** 2 + h["noise_std"] ** 2)
    assert sd[1] == pytest.approx(prior, rel=1e-3)     # back to the prior
    assert sd[0] < 0.5 * prior
    assert abs(mu[1]) < 1e-6                           # prior mean 0: no compensation
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gp.predict([0.5, 3.0])                          # inside: no warning


def test_training_data_from_swingup_and_delay(prm):
    from workbench.sim import simulate_swingup

    sw = simulate_swingup(prm, seed=0, duration=6.0)
    X, y = training_data(sw)
    n = int((sw.phase < 0.5).sum())
    assert X.shape == (n,) and y.shape == (n,)
    np.testing.assert_array_equal(X, sw.estimates[:n, 1])
    Xd, yd = training_data(sw, delay=observer_delay(prm))
    d = int(round(observer_delay(prm) / prm.design["sample_time"]))
    np.testing.assert_array_equal(Xd, sw.estimates[:n - d, 1])
    np.testing.assert_array_equal(yd, sw.estimates[d:n, 4])
    gp = train_gp(sw, n_train=150)
    assert gp.n_train_ == 150
    # learning from the observer's lagged estimates: a looser tolerance (15 % of the
    # curve's RMS) than from direct samples; the lag shows as hysteresis in the data
    e = gp.error_vs_true(prm)
    assert e["rmse"] < 0.15 * e["true_rms"]


def test_bad_input_raises_clearly(prm, noisy_samples):
    x, y = noisy_samples
    with pytest.raises(OptionError, match="unknown kernel 'matern'"):
        FrictionGP(kernel="matern").fit(x, y)
    with pytest.raises(OptionError, match="n_train = 2"):
        FrictionGP(n_train=2).fit(x, y)
    with pytest.raises(OptionError, match="unknown subsample"):
        FrictionGP(subsample="random").fit(x, y)
    with pytest.raises(DataError, match="NaN"):
        FrictionGP().fit(np.array([0.0, np.nan, 1.0, 2.0]), np.zeros(4))
    with pytest.raises(DataError, match="shape"):
        FrictionGP().fit(np.zeros((5, 2)), np.zeros(5))
    with pytest.raises(WorkbenchError, match="not fitted"):
        FrictionGP().predict([0.0])
    with pytest.raises(InputTypeError, match="SimResult"):
        train_gp({"alpha_dot": x})
    with pytest.raises(InputTypeError, match="Parameters"):
        true_friction({"m": 1}, [0.0])


def test_export_refuses_unknown_kernel(noisy_samples):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import Matern

    from workbench.gp import exact_functions, loop_vector

    x, y = noisy_samples
    m = GaussianProcessRegressor(kernel=Matern(), optimizer=None).fit(x[:50, None], y[:50])
    with pytest.raises(OptionError, match="cannot export kernel"):
        exact_functions(m)
    with pytest.raises(OptionError, match="outside the loop family"):
        loop_vector(m)
    assert isinstance(ca.Function, type)


def test_hyperparameters_at_a_bound_are_recorded(fitted):
    x = np.linspace(-3, 3, 60)
    gp = FrictionGP(n_restarts=0).fit(x, 0.1 * np.sin(x))      # noiseless: noise -> 0
    assert gp.at_bounds_ == ["noise_std"]
    assert gp.at_bounds_detail_["noise_std"]["side"] == "lower"
    assert "noise_std" in gp.bound_warning() and "lower bound" in gp.bound_warning()
    assert any("close to the specified lower bound" in w for w in gp.fit_warnings_)
    assert fitted["se"].at_bounds_ == [] and fitted["se"].bound_warning() is None


def test_gp_settings_are_checked(noisy_samples, prm):
    from workbench.errors import DomainError
    from workbench.sim import simulate_swingup

    x, y = noisy_samples
    with pytest.raises(InputTypeError, match="random_state = None"):
        FrictionGP(random_state=None).fit(x, y)
    with pytest.raises(InputTypeError, match="n_restarts = 1.5"):
        FrictionGP(n_restarts=1.5).fit(x, y)
    with pytest.raises(OptionError, match="n_restarts = -1"):
        FrictionGP(n_restarts=-1).fit(x, y)
    with pytest.raises(InputTypeError, match="extrapolation_margin = 'far'"):
        FrictionGP(extrapolation_margin="far").fit(x, y)
    with pytest.raises(DomainError, match="extrapolation_margin = -1"):
        FrictionGP(extrapolation_margin=-1).fit(x, y)
    sw = simulate_swingup(prm, seed=0, duration=1.0)
    with pytest.raises(InputTypeError, match="delay = 'observer'"):
        training_data(sw, delay="observer")
    with pytest.raises(InputTypeError, match="delay = None"):
        train_gp(sw, delay=None)


# ------------------------------------------------ smoother and explicit-basis GP
def _short_model(prm, N=40, seed=0):
    from workbench.sim.smoother import discretise

    rng = np.random.default_rng(seed)
    alpha_m = np.linspace(-3.0, -2.6, N)           # a swing-up-like stretch of angles
    q = {"q_tau": 1e4, "q_rate_alpha": 1e2, "q_rate_x": 1e2}
    Ad, Bd, Qd = discretise(prm, alpha_m, prm.design["sample_time"], q)
    u = 0.3 * rng.standard_normal(N)
    Y = np.column_stack([alpha_m, 0.01 * rng.standard_normal(N)])
    R = np.diag([1e-6, 1e-6])
    m0 = np.array([alpha_m[0], 0.0, 0.0, 0.0, 0.0])
    P0 = np.diag([1e-4, 1.0, 1e-4, 1.0, 1.0])
    return Ad, Bd, Qd, u, Y, R, m0, P0


def test_rts_smoother_equals_the_batch_least_squares_solution(prm):
    from workbench.sim.smoother import batch_solution, rts_smooth

    args = _short_model(prm)
    ms, Ps, mf, _ll = rts_smooth(*args)
    ref = batch_solution(*args)
    scale = np.abs(ref).max(axis=0) + 1e-12
    np.testing.assert_allclose(ms / scale, ref / scale, atol=1e-7)
    # the filter is causal: it differs from the smoother before the last sample
    assert np.abs(mf[:-1, 4] - ms[:-1, 4]).max() > 1e-6
    np.testing.assert_allclose(mf[-1], ms[-1])


def test_discretisation_is_exact_zoh(prm):
    from scipy.linalg import expm

    from workbench.design.derive import functions
    from workbench.sim.smoother import discretise

    Ts = prm.design["sample_time"]
    Ad, Bd, _Qd = discretise(prm, np.array([-2.0, 0.4]), Ts, {"q_tau": 1.0, "q_rate_alpha": 1.0,
                                                              "q_rate_x": 1.0})
    f = functions()
    A = np.asarray(f.A_O(0.4, prm.vector()))
    b = np.asarray(f.b_O(0.4, prm.vector())).ravel()
    M = np.zeros((6, 6))
    M[:5, :5], M[:5, 5] = A * Ts, b * Ts
    E = expm(M)
    np.testing.assert_allclose(Ad[1], E[:5, :5], atol=1e-13)
    np.testing.assert_allclose(Bd[1], E[:5, 5], atol=1e-13)


def test_smoother_bad_input(prm):
    from workbench.errors import DomainError
    from workbench.sim.smoother import smooth_swingup

    with pytest.raises(InputTypeError, match="expected a SimResult"):
        smooth_swingup([1, 2, 3], prm)
    from workbench.sim import simulate_swingup

    sw = simulate_swingup(prm, seed=0, duration=0.05)
    with pytest.raises(DomainError, match="q_tau = -1"):
        smooth_swingup(sw, prm, q={"q_tau": -1})
    with pytest.raises(DomainError, match="unknown process-noise intensity 'q_x'"):
        smooth_swingup(sw, prm, q={"q_x": 1.0})


@pytest.fixture(scope="module")
def basis_gp(prm, noisy_samples):
    x, y = noisy_samples
    return FrictionGP(kernel="se+basis", n_train=200, subsample="stratified").fit(x, y)


def test_basis_gp_recovers_viscous_and_coulomb_parts(prm, basis_gp):
    # tau_R = -(b z + m_R0 tanh(z/eps)) / (m a^2): the basis coefficients are these
    h = basis_gp.hyperparameters_
    ma2 = prm.plant["m"] * prm.plant["a"] ** 2
    np.testing.assert_allclose(h["viscous_coef"], -prm.effects["joint_viscous"]["b"] / ma2,
                               rtol=0.05)
    np.testing.assert_allclose(h["coulomb_coef"], -prm.effects["joint_coulomb"]["m_R0"] / ma2,
                               rtol=0.05)
    assert h["coulomb_eps"] < 0.2       # a step: only ~2 of 200 points lie on it
    # the SE kernel (40) alone, on the same data, is worse against the truth
    se = FrictionGP(kernel="se", n_train=200, subsample="stratified").fit(*_samples(prm))
    assert basis_gp.error_vs_true(prm)["rmse"] < se.error_vs_true(prm)["rmse"]


def _samples(prm):
    rng = np.random.default_rng(0)
    x = rng.uniform(-8, 8, 2000)
    return x, true_friction(prm, x) + 0.01 * rng.standard_normal(x.size)


def test_basis_gp_exports_exactly_to_casadi_and_the_loop(basis_gp):
    z = np.linspace(-9, 9, 61)
    mu, sd = basis_gp.predict(z, return_std=True, warn=False)
    fm, fv = basis_gp.casadi_functions()
    np.testing.assert_allclose(np.asarray(fm.map(len(z))(z[None, :])).ravel(), mu, atol=1e-9)
    np.testing.assert_allclose(np.sqrt(np.asarray(fv.map(len(z))(z[None, :])).ravel()), sd,
                               rtol=1e-6, atol=1e-9)
    form, vec = basis_gp.loop_data()
    assert form == DEFAULT_LOOP_FORM
    loop = np.asarray(loop_function(form).map(len(z))(z[None, :], np.tile(vec[:, None], (1, len(z)))))
    np.testing.assert_allclose(loop.ravel(), mu, atol=basis_gp.loop_tolerance_ * 10)


def test_basis_gp_flags_hyperparameters_at_bounds(prm):
    # an exact line: no residual is left for the SE part, whose signal std runs to its bound
    x = np.linspace(-5, 5, 100)
    gp = FrictionGP(kernel="se+basis", n_train=100).fit(x, -0.05 * x)
    assert "signal_std" in gp.at_bounds_
    assert "signal_std" in gp.bound_warning()


def test_loop_blends_toward_the_observer_by_the_gp_variance(fitted):
    from workbench.errors import DomainError
    from workbench.gp.export import loop_compensation

    gp = fitted["se"]
    form, plain = gp.loop_data()
    f = loop_compensation(form)
    z = np.array([-7.0, 0.3, 6.5, 30.0])                       # the last far outside the data
    mu = gp.predict(z, warn=False)
    tau_obs = mu + 1.0
    # no blending by default: the GP mean, whatever the observer says
    np.testing.assert_allclose([float(f(zi, ti, plain)) for zi, ti in zip(z, tau_obs)], mu,
                               atol=1e-8)
    gp.blend_std = 0.05
    try:
        _form, vec = gp.loop_data()
        w = gp.blend_weight(z)
        got = np.array([float(f(zi, ti, vec)) for zi, ti in zip(z, tau_obs)])
        np.testing.assert_allclose(got[:3], mu[:3] + w[:3], atol=5e-3)
        assert w[:3].max() < 0.2 < 0.9 < got[3] - mu[3] <= 1.0     # far out: the observer
    finally:
        gp.blend_std = None
    with pytest.raises(DomainError, match="blend_std = -1"):
        FrictionGP(blend_std=-1).fit(np.linspace(0, 1, 10), np.zeros(10))


# ------------------------------------------- grey-box friction law and a GP on its residual
def test_midpoint_schedule_removes_the_smoothers_speed_bias(prm):
    from workbench.sim import simulate_swingup
    from workbench.sim.smoother import schedule_midpoints, smooth_swingup

    np.testing.assert_allclose(schedule_midpoints([0.0, 1.0, 3.0]), [0.5, 2.0, 3.0])
    sw = simulate_swingup(prm, seed=0, duration=4.0)
    sm = smooth_swingup(sw, prm)
    n = len(sm.time)
    fast = np.abs(sw.states[:n, 1]) > 3.0
    err = sm.states[fast, 4] - sw.record["tau_true"][:n][fast]
    # frozen at alpha_m[k] the error was (g/a) cos(alpha) alpha_dot Ts/2: 0.046 rad/s^2 RMS
    # on this run's fast samples
    assert np.sqrt(np.mean(err ** 2)) < 0.01


@pytest.fixture(scope="module")
def short_swing(prm):
    from workbench.sim import simulate_swingup

    return simulate_swingup(prm, seed=2, duration=2.0)


def test_grey_box_likelihood_is_the_augmented_smoothers(prm, short_swing):
    from workbench.sim.greybox import augmented_smooth, grid_likelihood
    from workbench.sim.smoother import smooth_record

    rec = short_swing.record
    al, xm, u = rec["alpha_m"], rec["x_m"], rec["u"]
    ad = smooth_record(al, xm, u, prm)[0][:, 1]
    grid = grid_likelihood(prm, al, xm, u, ad, eps_grid=(0.02, 0.05), q_grid=(1e-4, 1e-2))
    assert len(grid) == 4 and grid[0]["log_likelihood"] >= grid[-1]["log_likelihood"]
    for g in (grid[0], grid[-1]):
        ms, Ps, ll = augmented_smooth(prm, al, xm, u, ad, g["epsilon"], g["q_r"])
        # the two-stage filter's likelihood and theta posterior are the augmented model's
        np.testing.assert_allclose(ll, g["log_likelihood"], rtol=1e-10)
        np.testing.assert_allclose(ms[0, 5:], [g["viscous"], g["coulomb"]], rtol=1e-6,
                                   atol=1e-9)
        np.testing.assert_allclose(Ps[0, 5:, 5:], g["cov"], rtol=1e-5, atol=1e-14)


def test_grey_box_fit_recovers_the_law_with_a_quantised_encoder(prm):
    from workbench.sim import simulate_swingup
    from workbench.studies.experiment import realistic_sensors
    from workbench.sim.greybox import fit_friction_swingup
    from workbench.sim.smoother import smooth_swingup

    real = realistic_sensors(prm)
    sw = simulate_swingup(real, seed=0)
    fit = fit_friction_swingup(sw, real)
    ma2 = prm.plant["m"] * prm.plant["a"] ** 2
    np.testing.assert_allclose(fit.viscous, -prm.effects["joint_viscous"]["b"] / ma2, rtol=0.03)
    np.testing.assert_allclose(fit.coulomb, -prm.effects["joint_coulomb"]["m_R0"] / ma2,
                               rtol=0.03)
    # the step's width is what the encoder cannot resolve: the likelihood is flat below
    # ~0.05 rad/s and falls beyond
    assert fit.epsilon <= 0.07
    # at low speed the law's reconstruction beats the random-walk smoother's by far
    sm = smooth_swingup(sw, real)
    n = len(sm.time)
    slow = np.abs(sw.states[:n, 1]) < 0.3
    plain = np.sqrt(np.mean((sm.states[slow, 4] - sw.record["tau_true"][:n][slow]) ** 2))
    assert fit.info["tau_rmse_slow"] < 0.4 * plain
    assert fit.info["tau_coverage_2sigma"] > 0.9
    post = fit.posterior()
    assert abs(sum(w for w, *_ in post) - 1) < 1e-12 and fit.epsilon in [p[3] for p in post]


def test_gp_with_a_mean_law_learns_the_residual_and_exports_exactly(prm):
    from workbench.gp.export import loop_compensation

    rng = np.random.default_rng(1)
    x = rng.uniform(-6, 6, 800)
    law = (-0.03, -0.15, 0.04)
    resid = 0.02 * np.sin(x)
    y = law[0] * x + law[1] * np.tanh(x / law[2]) + resid + 0.002 * rng.standard_normal(x.size)
    cov = np.array([[1e-8, 0.0], [0.0, 4e-8]])
    post = [(0.7, *law, cov), (0.3, -0.03, -0.15, 0.01, cov)]
    gp = FrictionGP(n_train=200, subsample="stratified", mean_law=law, law_posterior=post)
    gp.fit(x, y, y_var=np.full(x.size, 0.002 ** 2))
    z = np.linspace(-5, 5, 41)
    mu, sd = gp.predict(z, return_std=True, warn=False)
    truth = law[0] * z + law[1] * np.tanh(z / law[2]) + 0.02 * np.sin(z)
    assert np.abs(mu - truth).max() < 0.01
    # the law's posterior widens the std where the alternatives differ (|z| ~ eps)
    plain = FrictionGP(n_train=200, subsample="stratified", mean_law=law).fit(
        x, y, y_var=np.full(x.size, 0.002 ** 2))
    _m, sd0 = plain.predict(np.array([0.02, 3.0]), return_std=True, warn=False)
    _m, sd1 = gp.predict(np.array([0.02, 3.0]), return_std=True, warn=False)
    assert sd1[0] > 3 * sd0[0] and sd1[1] < 1.5 * sd0[1]
    fm, fv = gp.casadi_functions()
    np.testing.assert_allclose(np.asarray(fm.map(len(z))(z[None, :])).ravel(), mu, atol=1e-9)
    np.testing.assert_allclose(np.sqrt(np.asarray(fv.map(len(z))(z[None, :])).ravel()), sd,
                               rtol=1e-6, atol=1e-9)
    form, vec = gp.loop_data()
    loop = np.asarray(loop_function(form).map(len(z))(z[None, :], np.tile(vec[:, None], (1, 41))))
    np.testing.assert_allclose(loop.ravel(), mu, atol=1e-8)
    # blending: the weight's sharp features at |z| ~ eps are resolved by the warped series
    gp.blend_std = 0.05
    _form, bvec = gp.loop_data()
    f = loop_compensation(form)
    zz = np.array([-0.03, -0.01, 0.0, 0.004, 0.02, 1.0])
    m = gp.predict(zz, warn=False)
    w = gp.blend_weight(zz)
    got = np.array([float(f(zi, mi + 1.0, bvec)) for zi, mi in zip(zz, m)])
    np.testing.assert_allclose(got, m + w, atol=5e-3)
    assert w.max() > 0.1 and w[-1] < 0.01


def test_mean_law_and_target_variances_are_checked(prm):
    x, y = np.linspace(-1, 1, 20), np.zeros(20)
    with pytest.raises(OptionError, match="mean_law is for the 'se' and 'se\\+linear'"):
        FrictionGP(kernel="se+basis", mean_law=(0.0, 0.1, 0.05)).fit(x, y)
    from workbench.errors import DomainError

    with pytest.raises(DomainError, match="mean_law = \\(0.0, 0.1, -1.0\\)"):
        FrictionGP(mean_law=(0.0, 0.1, -1.0)).fit(x, y)
    with pytest.raises(OptionError, match="law_posterior needs mean_law"):
        FrictionGP(law_posterior=[(1.0, 0.0, 0.1, 0.05, np.eye(2))]).fit(x, y)
    with pytest.raises(DomainError, match="weights >= 0 summing to 1"):
        FrictionGP(mean_law=(0.0, 0.1, 0.05),
                   law_posterior=[(0.5, 0.0, 0.1, 0.05, np.eye(2))]).fit(x, y)
    with pytest.raises(DataError, match="y_var must have shape \\(20,\\)"):
        FrictionGP().fit(x, y, y_var=np.ones(3))
    with pytest.raises(DataError, match="got -1.0 at index 4"):
        FrictionGP().fit(x, y, y_var=np.where(np.arange(20) == 4, -1.0, 0.0))
    with pytest.raises(OptionError, match="y_var .* not available for the se\\+basis"):
        FrictionGP(kernel="se+basis").fit(x, y, y_var=np.zeros(20))
    gp = FrictionGP(mean_law=(0.0, 0.1, 0.05)).fit(x, y)
    with pytest.raises(OptionError, match="only the Chebyshev loop form"):
        gp.loop_data(("kernel", 20))
