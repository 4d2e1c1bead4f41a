"""The energy balance of a free swing's turning points (workbench.ident.evidence.energy)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.errors import OptionError
from workbench.ident.data.measurements import from_arrays
from workbench.ident.data.noise import quantisation_step
from workbench.ident.evidence.energy import MIN_HALF_CYCLES, energy_test, turning_points
from workbench.ident.fitting.problem import FitProblem
from workbench.studies.truth import truth_run


def _at_truth(meas, params):
    """A fit of ``params`` to ``meas`` that estimates only the initial state."""
    prob = FitProblem(meas, params)
    return prob.fit(prob.x0_names(), max_nfev=30)


@pytest.fixture(scope="module")
def hidden_coulomb():
    """A seeded 20 s free swing at 1 kHz whose dry friction the model does not have."""
    meas, model, truth, s = truth_run("freeswing", 600001, hidden="joint_coulomb",
                                      magnitude=1, rates=(1000.0,), min_s=20.0, max_s=20.0,
                                      max_samples=20010)
    return meas, model, truth


def test_turning_points_of_a_sine_are_its_extrema():
    t = np.arange(0, 3.0, 1e-3)
    w = 2 * np.pi * 1.3
    y = 0.4 * np.cos(w * t + 0.3)
    tp = turning_points(t, y, -0.4 * w * np.sin(w * t + 0.3))
    k = np.arange(1, tp.time.size + 1)
    np.testing.assert_allclose(tp.time, (k * np.pi - 0.3) / w, atol=2e-5)
    np.testing.assert_allclose(np.abs(tp.angle), 0.4, rtol=1e-5)


def test_turning_points_drop_a_velocity_chattering_about_zero():
    t = np.arange(0, 2.0, 1e-3)
    w = 2 * np.pi
    om = -np.sin(w * t)
    om[498:503] = [1e-4, -1e-4, 1e-4, -1e-4, 1e-4]     # noise crossing zero near 0.5 s
    tp = turning_points(t, np.cos(w * t) / w, om, hysteresis=1e-3)
    np.testing.assert_allclose(tp.time, [0.5, 1.0, 1.5], atol=2e-3)


def test_hidden_dry_friction_is_found_by_the_energy_balance(hidden_coulomb):
    meas, model, truth = hidden_coulomb
    fit = _at_truth(meas, truth)
    e = energy_test(meas, fit, "joint_coulomb", truth.library, meas.noise_std("alpha"),
                    quantisation_step(meas.alpha))
    assert e["applies"] and e["confirmed"]
    assert e["p_value"] < 1e-6
    # the truth's own laws: the balance agrees with their amplitudes
    np.testing.assert_allclose([e["scale"]["joint_viscous"], e["scale"]["joint_coulomb"]],
                               [1.0, 1.0], rtol=0.15)


def test_a_law_the_swing_does_not_have_is_not_needed(hidden_coulomb):
    meas, model, truth = hidden_coulomb
    with_drag = truth.copy()
    with_drag.set_effect("joint_quadratic_drag", {"c": 1e-3})
    fit = _at_truth(meas, with_drag)
    e = energy_test(meas, fit, "joint_quadratic_drag", truth.library,
                    meas.noise_std("alpha"), quantisation_step(meas.alpha))
    assert e["applies"]
    assert not e["confirmed"]
    assert e["p_value"] > 0.01


def test_a_short_swing_is_not_tested(hidden_coulomb):
    meas, model, truth = hidden_coulomb
    short = meas.window(float(meas.time[0]), float(meas.time[0]) + 1.0)
    fit = _at_truth(short, truth)
    e = energy_test(short, fit, "joint_coulomb", truth.library, short.noise_std("alpha"))
    assert not e["applies"] and not e["confirmed"]
    assert f"needs {MIN_HALF_CYCLES}" in e["why"]


def test_bad_candidate_and_level_are_refused(hidden_coulomb):
    meas, model, truth = hidden_coulomb
    fit = _at_truth(meas.window(0.0, 2.0), model)
    with pytest.raises(OptionError, match="'joint_stribeck' is not a joint-torque effect"):
        energy_test(meas, fit, "joint_stribeck", model.library, 1e-4)
    with pytest.raises(OptionError, match="alpha = 1.5; expected 0 < alpha < 1"):
        energy_test(meas, fit, "joint_viscous", model.library, 1e-4, alpha=1.5)
